"""What the scene's 3D points (and depth images) say about one frame, so that geometry catches what colour
cannot.

The points are the structure-from-motion points that `egotrav poses` writes (points.ply, read by
egotrav.io.points, in the trajectory's metric, gravity-aligned world), or any point cloud in that world
(--points). Each frame sees them through its pose, with their height above the local ground: the ground
under the walker's next footsteps (the median of the footsteps' own heights), so a slope a few metres away
does not matter.

- Hidden footsteps. A footstep whose pixel has points in front of it (nearer to the camera, and above the
  ground) lies behind something: the walker went round a car or a hedge that now stands between the camera
  and the footstep. Prompting there would segment the obstacle, so such footsteps are not prompts; the
  manifest keeps them as `occluded`. The paper names this as its open problem.
- With a depth image (an RGB-D recording), a footstep is hidden where the depth at its pixel is nearer
  than the footstep by `occlusion_margin_m`: the same test, dense.
- Off-ground pixels. A point above the ground, below the horizon, is always in front of the ground seen at
  its pixel (the line of sight reaches the point before the ground), so the pixel does not show the ground:
  a planter's top, a bench or a low wall that looks like the path is cut out of the label.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import cv2
import numpy as np

from egotrav.camera import CameraModel
from egotrav.config import SceneConfig
from egotrav.geometry import invert_pose, transform_points


@dataclass(frozen=True)
class PointsInView:
    """The points in front of one camera and inside its image."""

    pixels: np.ndarray  # K x 2
    depths: np.ndarray  # K, camera z in metres
    heights: np.ndarray  # K, metres above the local ground


def points_in_view(
    points: np.ndarray,
    world_from_camera: np.ndarray,
    camera: CameraModel,
    up: np.ndarray,
    ground: float,
    config: SceneConfig,
) -> PointsInView:
    """The points the camera at `world_from_camera` sees in its image (nearer than `config.max_depth_m`),
    with their heights above the ground plane {x: x . up = ground}."""
    in_camera = transform_points(invert_pose(world_from_camera), points)
    pixels, in_front = camera.project(in_camera, min_depth=0.1)
    keep = in_front & camera.in_image(pixels) & (in_camera[:, 2] <= config.max_depth_m)
    return PointsInView(pixels[keep], in_camera[keep, 2], points[keep] @ up - ground)


def hidden_footsteps(
    pixels: np.ndarray, depths: np.ndarray, view: PointsInView, width: int, config: SceneConfig
) -> np.ndarray:
    """Which footsteps (K x 2 pixels at K camera depths) have at least `occlusion_min_points` points above
    the ground and `occlusion_margin_m` nearer within `occlusion_radius` of their pixel."""
    hidden = np.zeros(len(pixels), bool)
    standing = view.heights > config.ground_tolerance_m
    if not standing.any() or len(pixels) == 0:
        return hidden
    radius = config.occlusion_radius * width
    near = np.linalg.norm(pixels[:, None, :] - view.pixels[None, standing, :], axis=2) <= radius
    in_front = view.depths[None, standing] < depths[:, None] - config.occlusion_margin_m
    return (near & in_front).sum(axis=1) >= config.occlusion_min_points


def hidden_by_depth(pixels: np.ndarray, depths: np.ndarray, depth: np.ndarray, config: SceneConfig) -> np.ndarray:
    """Which footsteps (K x 2 pixels at K camera depths) the depth image (metres, NaN where unknown) shows
    something in front of: the median depth of the 3 x 3 pixels around each is nearer by the margin."""
    height, width = depth.shape
    u = np.clip(np.round(pixels[:, 0]).astype(int), 1, width - 2)
    v = np.clip(np.round(pixels[:, 1]).astype(int), 1, height - 2)
    windows = np.stack([depth[v + dv, u + du] for dv in (-1, 0, 1) for du in (-1, 0, 1)], axis=1)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a window without any known depth: not hidden
        seen = np.nanmedian(windows, axis=1) if len(windows) else np.zeros(0)
        return seen < depths - config.occlusion_margin_m


def off_ground_mask(view: PointsInView, shape: tuple[int, int], config: SceneConfig) -> np.ndarray:
    """Pixels covered by at least `off_ground_min_points` disks around points `off_ground_height_m` or more
    above the ground."""
    height, width = shape
    counts = np.zeros(shape, np.float32)
    u, v = np.round(view.pixels[view.heights >= config.off_ground_height_m]).astype(int).T
    np.add.at(counts, (np.clip(v, 0, height - 1), np.clip(u, 0, width - 1)), 1)
    radius = max(1, round(config.off_ground_radius * width))
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1)).astype(np.float32)
    # One filter counts, for every pixel, the points within the radius: the disks that cover it.
    return cv2.filter2D(counts, -1, disk, borderType=cv2.BORDER_CONSTANT) >= config.off_ground_min_points - 0.5
