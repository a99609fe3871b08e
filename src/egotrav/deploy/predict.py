"""`egotrav predict`: traversability PNGs (value = round(255 x p)) and colour overlays for images or a video."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from egotrav.logs import tracked

from egotrav.deploy.runtime import TraversabilityRuntime
from egotrav.errors import InputError
from egotrav.io.dataset import label_to_png, write_png
from egotrav.io.recording import Recording
from egotrav.io.video import IMAGE_SUFFIXES, VideoFrames


def run_predict(model: Path, source: Path, out: Path, threshold: float, fps: float = 1.0, backend: str = "auto",
                precision: str = "auto") -> dict:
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
    (out / "overlays").mkdir(parents=True, exist_ok=True)
    count, traversable = 0, []
    total = frames.declared_frames if isinstance(frames, VideoFrames) else None  # a folder has a len()
    for frame in tracked(frames, "predict", total):
        name = names[frame.index] if names else f"frame_{frame.index:06d}"
        prediction = runtime.predict(frame.image)
        write_png(out / f"{name}.png", label_to_png(prediction))
        write_png(out / "overlays" / f"{name}.png", draw_traversability(frame.image, prediction))
        traversable.append(float((prediction >= threshold).mean()))
        count += 1
    return {"frames": count, "mean_traversable_fraction": round(float(np.mean(traversable)), 4) if traversable else 0.0,
            "backend": runtime.backend, "precision": runtime.precision}
