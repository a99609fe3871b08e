"""Keyframes from a video: at most a fixed rate, and only where the camera moved (optical-flow parallax)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from egotrav.files import write_json
from egotrav.logs import Progress

#: Frames are compared at this width: parallax in pixels is measured at this scale.
_FLOW_WIDTH = 424


@dataclass(frozen=True)
class Keyframe:
    index: int  # frame index in the source
    timestamp: float
    name: str  # image file name in the keyframe folder
    flow_px: float | None = None  # median optical flow from the previous keyframe (at the flow width)


def _grey(image: np.ndarray) -> np.ndarray:
    scale = _FLOW_WIDTH / image.shape[1]
    return cv2.resize(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)


def median_flow(previous: np.ndarray, current: np.ndarray) -> float:
    """Median optical-flow length (pixels at the flow width) of corners tracked from previous to current."""
    corners = cv2.goodFeaturesToTrack(previous, 300, 0.01, 8)
    if corners is None:
        return 0.0
    moved, status, _ = cv2.calcOpticalFlowPyrLK(previous, current, corners, None)
    tracked = status[:, 0] == 1
    if not tracked.any():
        return float("inf")  # nothing tracks: the view changed completely
    return float(np.median(np.linalg.norm((moved - corners)[tracked, 0], axis=1)))


def keyframe_rate(timestamps: np.ndarray, per_second: float, min_keyframes: int) -> float:
    """Keyframes per second for a clip: `per_second`, or faster when that would give a short clip fewer than
    `min_keyframes` (a car's 10 Hz frames are far apart already: every one may be needed)."""
    duration = float(timestamps[-1] - timestamps[0]) if len(timestamps) > 1 else 0.0
    return per_second if duration <= 0 else max(per_second, min_keyframes / duration)


def select_keyframes(
    frames, out: Path, per_second: float, min_parallax_px: float, progress: Progress | None = None
) -> list[Keyframe]:
    """Write keyframe images to `out` (PNG, named by frame index) and return them in time order.

    A frame is a candidate once 1 / per_second has passed since the last keyframe; it is kept if the
    camera moved (median flow at least min_parallax_px), so standing still adds no keyframes. The list is
    saved last as keyframes.json, so a finished selection with the same settings is reused, not redone.
    """
    index_file = out / "keyframes.json"
    settings = {
        "source": str(frames.path),
        "per_second": per_second,
        "min_parallax_px": min_parallax_px,
        "frames": int(len(frames.timestamps())),
        "flow": True,
    }
    if index_file.is_file():
        saved = json.loads(index_file.read_text())
        saved_keyframes = [Keyframe(**k) for k in saved["keyframes"]]
        if saved["settings"] == settings and all((out / k.name).is_file() for k in saved_keyframes):
            return saved_keyframes
    out.mkdir(parents=True, exist_ok=True)
    keyframes: list[Keyframe] = []
    last_time, last_grey = -np.inf, None
    for frame in frames:
        if progress is not None:
            progress.advance()
        if frame.timestamp - last_time < 1.0 / per_second - 1e-6:
            continue
        grey = _grey(frame.image)
        flow = None if last_grey is None else median_flow(last_grey, grey)
        if flow is not None and flow < min_parallax_px:
            continue
        name = f"{frame.index:06d}.png"
        cv2.imwrite(str(out / name), frame.image)
        keyframes.append(Keyframe(frame.index, frame.timestamp, name, None if flow is None else round(flow, 3)))
        last_time, last_grey = frame.timestamp, grey
    write_json(index_file, {"settings": settings, "keyframes": [asdict(k) for k in keyframes]})
    return keyframes
