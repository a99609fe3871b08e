"""Camera models: pinhole, OpenCV radial-tangential and Kannala-Brandt fisheye.

All three share one shape: a 3D point in the camera frame (OpenCV axes: x right, y down, z forward) is
divided by its depth to normalised coordinates, distorted, then mapped through the intrinsic matrix.
Only the distortion differs, so each model is one `distort` / `undistort` pair on normalised coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from egotrav.errors import InputError

#: Newton iterations for inverting a distortion; converges to machine precision well before this.
_NEWTON_STEPS = 30


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics, distortion and (when known) image size of one camera.

    model: "pinhole" (no distortion), "radtan" (OpenCV k1 k2 p1 p2 [k3]) or "kannala_brandt" (k1..k4,
    ORB-SLAM3's KannalaBrandt8 and OpenCV's fisheye model).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    model: str = "pinhole"
    distortion: tuple[float, ...] = field(default_factory=tuple)
    width: int | None = None
    height: int | None = None

    def __post_init__(self) -> None:
        expected = {"pinhole": (0,), "radtan": (4, 5), "kannala_brandt": (4,)}
        if self.model not in expected:
            raise InputError(f"unknown camera model {self.model!r}; use one of {sorted(expected)}")
        if len(self.distortion) not in expected[self.model]:
            raise InputError(
                f"the {self.model} model takes {' or '.join(map(str, expected[self.model]))} distortion "
                f"coefficients, got {len(self.distortion)}"
            )
        # A zero, negative or infinite focal length projects footsteps into the sky and cannot be inverted.
        if not all(math.isfinite(v) and v > 0 for v in (self.fx, self.fy)):
            raise InputError(f"the focal lengths must be positive numbers of pixels, not fx={self.fx}, fy={self.fy}")
        if not all(math.isfinite(v) for v in (self.cx, self.cy, *self.distortion)):
            raise InputError("the principal point and distortion must be finite numbers")
        for size in (self.width, self.height):
            if size is not None and not (float(size).is_integer() and size > 0):
                raise InputError(f"the image size must be positive whole pixels, not {self.width}x{self.height}")

    @property
    def matrix(self) -> np.ndarray:
        """The 3 x 3 intrinsic matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def size(self) -> tuple[int, int]:
        """The image's width and height in pixels (needs the image size)."""
        if self.width is None or self.height is None:
            raise ValueError("the camera's image size is unknown")
        return self.width, self.height

    def with_size(self, width: int, height: int) -> CameraModel:
        """The same camera with its image size filled in (KITTI calibrations carry none)."""
        return CameraModel(self.fx, self.fy, self.cx, self.cy, self.model, self.distortion, width, height)

    # --- projection -------------------------------------------------------------------------------

    def project(self, points: np.ndarray, min_depth: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """Project N x 3 camera-frame points to N x 2 pixels.

        Returns (pixels, in_front): points with depth below `min_depth` are behind the camera; their
        pixels are NaN and in_front is False, so no caller can use them by accident.
        """
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        depth = points[:, 2]
        in_front = depth > min_depth
        normalised = np.full((len(points), 2), np.nan)
        normalised[in_front] = points[in_front, :2] / depth[in_front, None]
        distorted = self.distort(normalised)
        pixels = np.stack([self.fx * distorted[:, 0] + self.cx, self.fy * distorted[:, 1] + self.cy], axis=1)
        return pixels, in_front

    def unproject(self, pixels: np.ndarray) -> np.ndarray:
        """Rays (N x 3, z = 1) through N x 2 pixels; scale a ray by a depth to get the 3D point."""
        pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
        distorted = np.stack([(pixels[:, 0] - self.cx) / self.fx, (pixels[:, 1] - self.cy) / self.fy], axis=1)
        normalised = self.undistort(distorted)
        return np.concatenate([normalised, np.ones((len(pixels), 1))], axis=1)

    def in_image(self, pixels: np.ndarray) -> np.ndarray:
        """Whether each pixel lies inside the image (needs the image size)."""
        width, height = self.size
        u, v = pixels[:, 0], pixels[:, 1]
        with np.errstate(invalid="ignore"):
            return (u >= 0) & (u <= width - 1) & (v >= 0) & (v <= height - 1)

    # --- distortion on normalised coordinates -------------------------------------------------------

    def distort(self, xy: np.ndarray) -> np.ndarray:
        if self.model == "pinhole":
            return xy.copy()
        if self.model == "radtan":
            return _radtan_distort(xy, self._radtan_coefficients())
        return _kb_distort(xy, np.asarray(self.distortion))

    def undistort(self, xy: np.ndarray) -> np.ndarray:
        if self.model == "pinhole":
            return xy.copy()
        if self.model == "radtan":
            return _radtan_undistort(xy, self._radtan_coefficients())
        return _kb_undistort(xy, np.asarray(self.distortion))

    def _radtan_coefficients(self) -> np.ndarray:
        k = np.zeros(5)
        k[: len(self.distortion)] = self.distortion
        return k


def check_image_size(camera: CameraModel, width: int, height: int, calibration_name: str) -> CameraModel:
    """The camera with the frames' size; a calibration made for another image size is refused."""
    if camera.width is None or camera.height is None:
        return camera.with_size(width, height)
    if (camera.width, camera.height) != (width, height):
        raise InputError(
            f"the calibration {calibration_name} is for {camera.width}x{camera.height} images "
            f"but the frames are {width}x{height}"
        )
    return camera


def _radtan_distort(xy: np.ndarray, k: np.ndarray) -> np.ndarray:
    k1, k2, p1, p2, k3 = k
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return np.stack(
        [x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x), y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y],
        axis=1,
    )


def _radtan_undistort(target: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Invert radial-tangential distortion by Newton's method with the analytic 2 x 2 Jacobian."""
    k1, k2, p1, p2, k3 = k
    xy = target.copy()
    for _ in range(_NEWTON_STEPS):
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        d_radial = k1 + 2 * k2 * r2 + 3 * k3 * r2 * r2  # d radial / d r^2
        j00 = radial + 2 * x * x * d_radial + 2 * p1 * y + 6 * p2 * x
        j01 = 2 * x * y * d_radial + 2 * p1 * x + 2 * p2 * y
        j11 = radial + 2 * y * y * d_radial + 6 * p1 * y + 2 * p2 * x
        residual = _radtan_distort(xy, k) - target
        det = j00 * j11 - j01 * j01
        step = np.stack([j11 * residual[:, 0] - j01 * residual[:, 1], j00 * residual[:, 1] - j01 * residual[:, 0]], 1)
        xy = xy - step / det[:, None]
    return xy


def _kb_distort(xy: np.ndarray, k: np.ndarray) -> np.ndarray:
    r = np.hypot(xy[:, 0], xy[:, 1])
    theta = np.arctan(r)
    t2 = theta * theta
    theta_d = theta * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
    scale = np.where(r > 1e-12, theta_d / np.where(r > 1e-12, r, 1.0), 1.0)
    return xy * scale[:, None]


def _kb_undistort(xy: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Invert Kannala-Brandt: solve theta_d = f(theta) for theta by Newton, then r = tan(theta)."""
    theta_d = np.hypot(xy[:, 0], xy[:, 1])
    theta = theta_d.copy()
    for _ in range(_NEWTON_STEPS):
        t2 = theta * theta
        f = theta * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3])))) - theta_d
        df = 1 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])))
        theta = theta - f / df
    scale = np.where(theta_d > 1e-12, np.tan(theta) / np.where(theta_d > 1e-12, theta_d, 1.0), 1.0)
    return xy * scale[:, None]
