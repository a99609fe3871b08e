"""`egotrav predict`: traversability PNGs (value = round(255 x p)) and colour overlays for images or a video."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from egotrav.deploy.runtime import TraversabilityRuntime
from egotrav.errors import InputError
from egotrav.files import write_json
from egotrav.io.dataset import label_to_png, write_png
from egotrav.io.recording import Recording
from egotrav.io.video import IMAGE_SUFFIXES, VideoFrames
from egotrav.logs import tracked
from egotrav.results import StageReport

#: What marks a folder as predict's own: only there are earlier predictions replaced (never a user's PNGs).
MARKER = "predict.json"


class PredictReport(StageReport):
    """What predict did: the frames predicted, their mean traversable share (at or above the threshold), and
    the backend and precision the runtime chose."""

    frames: int
    mean_traversable_fraction: float
    backend: str
    precision: str


def run_predict(
    model: Path,
    source: Path,
    out: Path,
    threshold: float,
    fps: float = 1.0,
    backend: str = "auto",
    precision: str = "auto",
) -> PredictReport:
    """Predict every image of a folder (named by file stem) or every frame of a video (frame_NNNNNN); the
    summary's traversable share counts predictions at or above `threshold`. `backend` and `precision` are
    TraversabilityRuntime's."""
    from egotrav.viz import draw_traversability

    runtime = TraversabilityRuntime(model, backend, precision)
    source = Path(source)
    if source.is_file() and source.suffix.lower() in IMAGE_SUFFIXES:
        raise InputError(f"{source} is one image: put it in a folder, egotrav predicts folders and videos")
    frames = Recording(path=source, fps=fps if source.is_dir() else None).frames()
    names = [p.stem for p in frames.files] if not isinstance(frames, VideoFrames) else None
    if names is not None and len(set(names)) < len(names):
        twice = sorted({n for n in names if names.count(n) > 1})[0]
        raise InputError(
            f"{source} holds two images named {twice} (with different suffixes), whose predictions "
            f"would both be {twice}.png: rename one"
        )
    if Path(out).resolve() == source.resolve():
        raise InputError(f"--out {out} is the input folder: predictions would overwrite the images")
    earlier = _earlier_predictions(Path(out))
    (out / "overlays").mkdir(parents=True, exist_ok=True)
    total = frames.declared_frames if isinstance(frames, VideoFrames) else None  # a folder has a len()
    planned = names if names is not None else [f"frame_{i:06d}" for i in range(total or 0)]
    # Until this run ends, the marker claims every name an earlier run wrote and every name this one will, so
    # a run killed half way still owns what it wrote.
    write_json(out / MARKER, {"model": str(model), "source": str(source), "files": sorted(set(earlier) | set(planned))})
    count, traversable, written = 0, [], set()
    for frame in tracked(frames, "predict", total):
        name = names[frame.index] if names else f"frame_{frame.index:06d}"
        prediction = runtime.predict(frame.image)
        write_png(out / f"{name}.png", label_to_png(prediction))
        write_png(out / "overlays" / f"{name}.png", draw_traversability(frame.image, prediction))
        traversable.append(float((prediction >= threshold).mean()))
        written.add(name)
        count += 1
    for stale in set(earlier) - written:  # an earlier run's predictions of frames this source does not have
        for path in (out / f"{stale}.png", out / "overlays" / f"{stale}.png"):
            path.unlink(missing_ok=True)
    write_json(out / MARKER, {"model": str(model), "source": str(source), "files": sorted(written)})
    return PredictReport(
        frames=count,
        mean_traversable_fraction=round(float(np.mean(traversable)), 4) if traversable else 0.0,
        backend=runtime.backend,
        precision=runtime.precision,
    )


def _earlier_predictions(out: Path) -> list[str]:
    """The names of the predictions an earlier predict wrote into `out` (its marker lists them). A folder holding
    PNGs but no marker is refused, as mixing them with new predictions would give evaluate the wrong files;
    PNGs a person added beside predict's own are left alone."""
    marker = out / MARKER
    if marker.is_file():
        try:
            files = json.loads(marker.read_text()).get("files")
        except (json.JSONDecodeError, AttributeError, UnicodeDecodeError):
            files = None
        if not isinstance(files, list) or not all(isinstance(name, str) for name in files):
            raise InputError(
                f"{marker} is damaged (it must list the files predict wrote): delete it and the "
                "predictions beside it, or choose another --out folder"
            )
        return [name for name in files if "/" not in name and "\\" not in name and name not in ("", ".", "..")]
    found = [*out.glob("*.png"), *(out / "overlays").glob("*.png")]
    if found:
        raise InputError(
            f"{out} already holds {len(found)} PNG files that egotrav predict did not write: "
            "choose an empty or new --out folder"
        )
    return []
