"""What every verb of the `egotrav` command line shares: a stage's config from the profile and the flags, the
recording a verb reads, the printed summary, and the entry point's handling of bad input (one sentence, never
a traceback). The flags themselves are declared in egotrav.cli_options."""

from __future__ import annotations

import sys
from contextlib import contextmanager
from dataclasses import dataclass, fields
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from egotrav.errors import Failed, InputError, Interrupted

console = Console(stderr=True)
#: The flags whose names are not those of the values they give (see InputError.value and flag_named).
FLAGS = {"calibration": "calib", "calibration_format": "calib_format", "time_budget_s": "time_budget"}


def table(title: str, numbers) -> None:
    """A summary (a dict, or a stage's typed result) a person reads: numbers rounded, nested values spelled
    out, printed once (rank 0)."""
    import os

    from egotrav.results import StageReport

    numbers = numbers.to_json() if isinstance(numbers, StageReport) else numbers
    if int(os.environ.get("RANK", "0")) != 0:
        return
    table = Table(title=title, show_header=False)
    for key, value in numbers.items():
        table.add_row(str(key).replace("_", " "), shown(value))
    Console().print(table)


def shown(value) -> str:
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, dict):
        return ", ".join(f"{k}: {shown(v)}" for k, v in value.items()) or "none"
    if isinstance(value, (list, tuple)):
        return ", ".join(shown(v) for v in value)
    return str(value)


def stage_config(profile: str, stage: str, base=None, **flags):
    """A stage's config from the profile (or `base`), with every flag the user gave (not None) taking
    precedence."""
    from egotrav.config import load_profile, with_values

    with flag_named():
        return with_values(base if base is not None else getattr(load_profile(profile), stage), **flags)


def validated(model_type, values: dict):
    """The model, or one sentence naming the flag that is out of range."""
    from egotrav.config import validated

    with flag_named():
        return validated(model_type, values)


@contextmanager
def flag_named():
    """A config value refused inside, named by its flag: --name, or the one FLAGS gives the field."""
    from egotrav.config import InvalidValue

    try:
        yield
    except InvalidValue as error:
        if not error.field:
            raise
        name = error.field.split(".")[0]
        flag = "--" + FLAGS.get(name, name).replace("_", "-")
        raise InputError(f"{flag} {error.problem} (got {error.got!r})") from None


def make_recording(
    path: Path | list[Path],
    times: Path | None = None,
    fps: float | None = None,
    image_topic: str | None = None,
    imu_topic: str | None = None,
    **more,
):
    from egotrav.io.recording import Recording

    return validated(
        Recording,
        {"path": path, "times": times, "fps": fps, "image_topic": image_topic, "imu_topic": imu_topic, **more},
    )


@dataclass(frozen=True)
class PosedFlags:
    """The flags every verb that reads a recording with its poses takes (footsteps, annotate), under the same
    names in each: the recording's clock, and where its poses come from: --poses DIR, or --trajectory with
    --calib. `of` picks them from the verb's parsed flags (none is a list, so click's value of each is the
    one the verb gets)."""

    poses: Path | None
    trajectory: Path | None
    trajectory_format: str
    calib: Path | None
    calib_format: str | None
    camera: int
    times: Path | None
    fps: float | None
    image_topic: str | None
    height: float | None
    accept_failed_checks: bool

    @classmethod
    def of(cls, params: dict) -> PosedFlags:
        """From a verb's parsed flags by name (typer.Context.params)."""
        return cls(**{flag.name: params[flag.name] for flag in fields(cls)})


def posed_recording(
    source: list[Path] | None, flags: PosedFlags, up, points: Path | None = None, depth: Path | None = None
):
    """The PosedRecording of a verb after poses: the recording `source` (default with --poses: the one it was
    made from) with its poses from --poses DIR, or from --trajectory with --calib (which of them, and the
    camera height given against the measured one, PosedRecording decides)."""
    from egotrav.io.posed import PosedRecording

    given = None
    if source is not None:
        given = make_recording(
            source,
            flags.times,
            flags.fps,
            flags.image_topic,
            trajectory=flags.trajectory,
            trajectory_format=flags.trajectory_format,
            calibration=flags.calib,
            calibration_format=flags.calib_format,
            camera=flags.camera,
        )
    return PosedRecording.open(
        given,
        flags.poses,
        height=flags.height,
        up=up,
        accept_failed_checks=flags.accept_failed_checks,
        points=points,
        depth=depth,
    )


def annotate_profile(
    profile: str, up: str | None, prompt_model: str | None, semantic_model: str | None, class_map: str | None
):
    """The profile annotate runs with: its footsteps, prompt and refine stages with the flags given."""
    from egotrav.config import load_profile

    return load_profile(profile).model_copy(
        update={
            "footsteps": stage_config(profile, "footsteps", up=up_vector(up)),
            "prompt": stage_config(profile, "prompt", model=prompt_model),
            "refine": stage_config(profile, "refine", semantic_model=semantic_model, class_map=class_map),
        }
    )


def one_of(name: str, new, old, old_name: str):
    """A flag given under its current name or its older one, not both."""
    if new is not None and old is not None:
        raise InputError(f"give {name} or its older spelling {old_name}, not both")
    return new if new is not None else old


def up_vector(text: str | None):
    from egotrav.io.trajectory import parse_up

    return None if text is None else tuple(parse_up(text))


def overlays_folder(overlays: bool, overlays_dir: Path | None, default: Path) -> Path | None:
    return overlays_dir if overlays_dir is not None else (default if overlays else None)


#: Flags whose older form took a value where the new one is a switch: (verb, flag) -> the new valued flag.
_OLD_VALUED_FLAGS = {("footsteps", "--overlays"): "--overlays-dir"}


def with_old_spellings(argv: list[str]) -> list[str]:
    """`footsteps --overlays DIR` (the older form) becomes `--overlays-dir DIR`; a recording file after the
    switch stays the recording."""
    verb = next((a for a in argv if not a.startswith("-")), "")
    rewritten = list(argv)
    for index, arg in enumerate(argv[:-1]):
        new = _OLD_VALUED_FLAGS.get((verb, arg))
        following = argv[index + 1]
        if new and not following.startswith("-") and not Path(following).is_file():
            rewritten[index] = new
    return rewritten


def run(app: typer.Typer) -> None:
    """The command line's entry point: bad input, usage errors included, ends with one sentence on stderr and
    exit status 2, never a traceback; a result that fails its check (`Failed`) with one sentence and status 1;
    Ctrl-C during training saves a resumable checkpoint and exits with status 130."""
    import os

    from typer._click.exceptions import ClickException, NoArgsIsHelpError, UsageError

    os.environ.setdefault("HF_HUB_DISABLE_PROGRESS_BARS", "1")  # egotrav shows its own progress
    os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")  # egotrav checks every image it reads and says so itself
    if "cv2" in sys.modules:  # imported before main() (a test, a caller): the variable came too late
        sys.modules["cv2"].utils.logging.setLogLevel(0)
    try:
        app(args=with_old_spellings(sys.argv[1:]), prog_name="egotrav", standalone_mode=False)
    except NoArgsIsHelpError:
        sys.exit(0)
    except UsageError as error:
        say(error.format_message())
        sys.exit(2)
    except InputError as error:
        flag = None if error.value is None else f"--{FLAGS.get(error.value, error.value).replace('_', '-')}"
        say(str(error) if flag is None or flag in str(error) else f"{error} ({flag})")
        sys.exit(2)
    except Failed as error:
        say(str(error))
        sys.exit(1)
    except OSError as error:
        say(f"{error.strerror or error}: {error.filename or ''}")
        sys.exit(2)
    except (Interrupted, KeyboardInterrupt) as error:
        say(str(error) or "interrupted")
        sys.exit(130)
    except ClickException as error:
        say(error.format_message())
        sys.exit(2)


def say(sentence: str) -> None:
    """One error sentence on stderr, printed literally (a path like a[/x] is not markup)."""
    from rich.text import Text

    console.print(
        Text.assemble(("egotrav: ", "bold red"), sentence.replace("\n", " ")), highlight=False, soft_wrap=True
    )
