"""A campaign's PLAN: a folder whose entries are recordings, or a YAML file listing them with per-recording
settings named as the `poses` and `annotate` flags without their dashes (`height`, `fps`, `times`, `calib`,
`image_topic`, `profile`, `accept_failed_checks`, ...), with the same meaning.

```yaml
defaults: {profile: urban}          # optional: settings every recording starts from
recordings:
  - {path: walks/a.mp4, height: 1.45}
  - {path: walks/frames, fps: 15}
```

Relative paths are relative to the YAML file. A misspelt key is one sentence naming it (the models forbid
extra keys). Each recording gets a name, its file stem or folder name made unique, which names its poses
and dataset folders and begins each of its samples' training ids.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from egotrav.config import InvalidValue, read_yaml, validated
from egotrav.errors import InputError

#: The plan keys that are paths, made relative to the YAML file's folder.
PATH_KEYS = ("path", "times", "calib")


class Settings(BaseModel):
    """What a recording is run with: the flags of `egotrav poses` and `egotrav annotate` it may need."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    times: Path | None = Field(None, description="Timestamps file of an image folder (as poses --times).")
    fps: float | None = Field(None, gt=0, description="Frame rate of an image folder without a times file.")
    image_topic: str | None = Field(None, description="Image topic of a ROS bag.")
    imu_topic: str | None = Field(None, description="IMU topic of a ROS bag, for metric scale.")
    calib: Path | None = Field(None, description="Calibration file (held fixed); without it the camera is estimated.")
    calib_format: str | None = Field(None, description="orbslam3 | opencv | kitti | intrinsics | orfd.")
    camera: int = Field(0, ge=0, le=3, description="KITTI camera 0..3 in a KITTI calib.txt.")
    height: float | None = Field(None, gt=0, description="Camera height above the ground, metres (for scale height).")
    scale: Literal["auto", "height", "imu", "gps"] = "auto"
    keyframes_per_second: float | None = Field(None, gt=0)
    mapper: Literal["auto", "incremental", "global"] | None = None
    profile: str = Field("urban", description="Config profile: urban, field, or a YAML file of the same shape.")
    prompt_model: str | None = None
    semantic_model: str | None = None
    class_map: str | None = None
    select: str = Field("keyframes", description="keyframes | all | every:N | list:FILE (as annotate --select).")
    overlays: bool = Field(False, description="A picture per sample in the dataset's overlays/.")
    accept_failed_checks: bool = Field(False, description="Label a recording whose poses failed a self-check.")


class Entry(Settings):
    path: Path
    name: str | None = Field(
        None,
        pattern=r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,99}$",
        description="The recording's name (default: its file stem or folder name).",
    )


class PlanFile(BaseModel):
    model_config = ConfigDict(extra="forbid")

    defaults: dict = {}
    recordings: list[dict] = Field(min_length=1)  # each validated as an Entry, to name it in a sentence


class Planned(BaseModel):
    """One recording of the campaign: its unique name, where it is and what it is run with."""

    model_config = ConfigDict(frozen=True)

    name: str
    path: Path
    settings: Settings


def read_plan(plan: Path) -> list[Planned]:
    """The recordings of a PLAN folder (every entry that is not hidden, in name order, with default settings)
    or YAML file, each with a unique name; one sentence for a plan that cannot be read."""
    plan = Path(plan)
    if plan.is_dir():
        paths = sorted(p for p in plan.iterdir() if not p.name.startswith("."))
        if not paths:
            raise InputError(
                f"{plan} holds no recording: give a folder of videos, image folders or bags, or a YAML plan"
            )
        return _named([(None, path.resolve(), Settings()) for path in paths])
    if not plan.is_file():
        raise InputError(f"plan {plan} does not exist: give a folder of recordings or a YAML plan")
    listed = read_yaml(plan, PlanFile, "campaign plan")
    entries = []
    for index, given in enumerate(listed.recordings):
        values = {**listed.defaults, **given}
        for key in PATH_KEYS:
            if isinstance(values.get(key), str):
                values[key] = str((plan.parent / values[key]).resolve())
        profile = values.get("profile")
        if isinstance(profile, str) and Path(profile).suffix and not Path(profile).is_absolute():
            values["profile"] = str((plan.parent / profile).resolve())
        entry = _validated(plan, index, values)
        entries.append((entry.name, entry.path, Settings(**entry.model_dump(exclude={"path", "name"}))))
    return _named(entries)


def _validated(plan: Path, index: int, values: dict) -> Entry:
    try:
        return validated(Entry, values)
    except InvalidValue as error:
        raise InputError(
            f"{plan}: recordings.{index} ({values.get('path', 'no path')}): {error.field or 'the entry'}: "
            f"{error.problem}"
        ) from None


def _named(entries: list[tuple[str | None, Path, Settings]]) -> list[Planned]:
    """Names from the plan or the paths (file stem, folder name), with -2, -3, ... after a name taken before."""
    taken: set[str] = set()
    planned = []
    for name, path, settings in entries:
        base = name or re.sub(r"[^A-Za-z0-9_.-]", "_", path.name if path.is_dir() else path.stem)
        unique, count = base, 1
        while unique in taken:
            count += 1
            unique = f"{base}-{count}"
        taken.add(unique)
        planned.append(Planned(name=unique, path=path, settings=settings))
    return planned
