"""Depth images: what an RGB-D camera writes beside its colour frames, read as metres."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from egotrav.errors import InputError


def read_depth(path: str | Path, depth_scale: float) -> np.ndarray:
    """Depth in metres (float32, NaN where unknown) from a 16-bit PNG or TIFF (`depth_scale` units per metre)
    or a float image / .npy file already in metres; an 8-bit, boolean or colour image is refused (a depth
    camera writes 16 bits: 8 bits is a picture of the depth, not the depth)."""
    path = Path(path)
    try:
        raw = (
            np.load(path, allow_pickle=False) if path.suffix == ".npy" else cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        )
    except (ValueError, OSError, EOFError):
        raise InputError(f"{path} is not a readable .npy array of depths in metres") from None
    if raw is None or raw.ndim != 2:
        raise InputError(f"{path} is not a single-channel depth image")
    return depth_in_metres(raw, depth_scale, str(path))


def depth_in_metres(raw: np.ndarray, depth_scale: float, what: str) -> np.ndarray:
    """A depth array from a file or a bag's message as metres (float32, NaN where unknown)."""
    if raw.dtype.kind == "b" or raw.dtype == np.uint8 or raw.dtype.kind not in "uif":
        raise InputError(
            f"{what} holds {raw.dtype} values: depth must be 16-bit integers ({depth_scale:g} per "
            "metre, --depth-scale) or floats in metres"
        )
    depth = raw.astype(np.float32)
    if raw.dtype.kind in "ui":
        depth /= depth_scale
    depth[~(depth > 0) | ~np.isfinite(depth)] = np.nan
    return depth
