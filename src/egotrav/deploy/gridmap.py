"""A robot-centric 2.5D grid map: RGB-D frames in, elevation, geometric and semantic traversability out.

The map's world is x forward, y left, z up, on a `Grid` (egotrav.deploy.mapfile: cell [i, j] centred at
`origin + (i, j) * resolution`, rows along x, columns along y). Each frame's valid depths become points through the
camera model; the points are binned into cells with `np.bincount` (sums, counts) and `np.maximum.at`
(highest point), which keeps one 640 x 360 frame at a few milliseconds on a CPU. Geometric
traversability is measured over the robot's footprint with box filters, so it costs the same however
many points a cell holds.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from egotrav.camera import CameraModel
from egotrav.config import MapConfig
from egotrav.deploy.mapfile import Grid, MapFile
from egotrav.errors import InputError
from egotrav.geometry import fit_ground_plane, rotation_between

#: Layers saved in map.npz; the first five are the accumulated ones, the rest are derived from them.
LAYERS = (
    "elevation",
    "elevation_mean",
    "count",
    "semantic",
    "semantic_count",
    "slope",
    "step",
    "roughness",
    "geometric",
    "observed",
)

#: The camera's optical axes (x right, y down, z forward) in the map's axes (x forward, y left, z up).
MAP_FROM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def level_camera_pose(up_in_camera: np.ndarray | None = None) -> np.ndarray:
    """The pose of a camera at the world origin, turned so that `up_in_camera` (default -y) becomes +z.

    The camera's forward direction keeps its heading: a camera looking 10 degrees down puts the ground in
    front of it at negative z, as it is.
    """
    up = np.array([0.0, -1.0, 0.0]) if up_in_camera is None else np.asarray(up_in_camera, float)
    up = up / np.linalg.norm(up)
    tilt = rotation_between(MAP_FROM_OPTICAL @ up, np.array([0.0, 0.0, 1.0]))
    pose = np.eye(4)
    pose[:3, :3] = tilt @ MAP_FROM_OPTICAL
    return pose


@lru_cache(maxsize=4)
def _rays(camera: CameraModel, height: int, width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The x, y and z components (each height * width, float32) of the unit-depth ray through every pixel,
    computed once per camera; separate arrays make the per-frame gathers and products contiguous."""
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    rays = camera.unproject(np.stack([u.ravel(), v.ravel()], axis=1)).astype(np.float32)
    return np.ascontiguousarray(rays[:, 0]), np.ascontiguousarray(rays[:, 1]), np.ascontiguousarray(rays[:, 2])


def ground_up(depth: np.ndarray, camera: CameraModel, config: MapConfig, seed: int = 0) -> np.ndarray:
    """The up direction in the camera frame from the ground plane that most of the lower image's depths lie on
    (RANSAC, planes within `ground_max_tilt_deg` of the camera's -y): what levels a camera pitched down at
    the road."""
    height, width = depth.shape
    lower = np.zeros_like(depth, dtype=bool)
    lower[int(round((1 - config.ground_image_fraction) * height)) :] = True
    flat = np.flatnonzero(lower.ravel() & np.isfinite(depth.ravel()))
    if flat.size < 3:
        raise InputError(
            f"too few valid depths in the lower {config.ground_image_fraction:.0%} of the image to find "
            "the ground plane"
        )
    chosen = np.random.default_rng(seed).choice(flat, min(config.ground_samples, flat.size), replace=False)
    rays = np.stack([component[chosen] for component in _rays(camera, height, width)], axis=1)
    points = rays * depth.ravel()[chosen, None]
    plane = fit_ground_plane(
        points, np.zeros((1, 3)), up=np.array([0.0, -1.0, 0.0]), max_tilt_deg=config.ground_max_tilt_deg, seed=seed
    )
    return plane.normal


class GridMap:
    """Named float32 layers over a square grid that follows the robot."""

    def __init__(self, config: MapConfig, center: tuple[float, float] = (0.0, 0.0)):
        self.config = config
        self.grid = Grid.around(center, config.size, config.resolution)  # checks the size before allocating
        shape = (self.grid.cells, self.grid.cells)
        self.elevation = np.full(shape, -np.inf, np.float32)
        self.elevation_sum = np.zeros(shape, np.float32)
        self.count = np.zeros(shape, np.float32)
        self.semantic_sum = np.zeros(shape, np.float32)
        self.semantic_count = np.zeros(shape, np.float32)

    # --- positions --------------------------------------------------------------------------------

    def move_to(self, center: tuple[float, float]) -> None:
        """Recentre on the robot: shift by whole cells, keep what stays inside, clear what comes in."""
        shift = np.round((np.asarray(center, float) - self.grid.centre) / self.grid.resolution).astype(int)
        if not shift.any():
            return
        self.grid = self.grid.shifted(shift)
        for name, empty in (
            ("elevation", -np.inf),
            ("elevation_sum", 0),
            ("count", 0),
            ("semantic_sum", 0),
            ("semantic_count", 0),
        ):
            setattr(self, name, _shifted(getattr(self, name), shift, empty))

    # --- integration ------------------------------------------------------------------------------

    def integrate(
        self, depth: np.ndarray, camera: CameraModel, world_from_camera: np.ndarray, semantic: np.ndarray | None = None
    ) -> int:
        """Add one depth image (metres, NaN unknown) seen from `world_from_camera`; `semantic` is the
        per-pixel traversability in [0, 1] of the same size. Returns the number of points that fell in."""
        height, width = depth.shape
        if semantic is not None and semantic.shape != depth.shape:
            raise InputError(
                f"the traversability image is {semantic.shape[1]}x{semantic.shape[0]} but the depth "
                f"image is {width}x{height}"
            )
        flat_depth = depth.ravel()
        valid = np.flatnonzero((flat_depth > self.config.min_depth) & (flat_depth < self.config.max_depth))
        d = flat_depth[valid].astype(np.float32)
        camera_xyz = [component[valid] * d for component in _rays(camera, height, width)]
        rotation, translation = world_from_camera[:3, :3], world_from_camera[:3, 3]
        # world = R @ camera + t, one row at a time on contiguous vectors; x and y become cell indices.
        world: list[Any] = [
            sum(np.float32(rotation[row, k]) * camera_xyz[k] for k in range(3)) + np.float32(translation[row])
            for row in range(3)
        ]
        # The cell formula of Grid.cell_of, in float32 on each axis's contiguous vector (several times faster).
        cells, origin, scale = self.grid.cells, self.grid.origin, np.float32(1 / self.grid.resolution)
        i = np.floor((world[0] - np.float32(origin[0])) * scale + np.float32(0.5)).astype(np.int64)
        j = np.floor((world[1] - np.float32(origin[1])) * scale + np.float32(0.5)).astype(np.int64)
        inside = (i >= 0) & (i < cells) & (j >= 0) & (j < cells)
        index = i[inside] * cells + j[inside]
        z = world[2][inside]
        size = cells * cells
        self.count += np.bincount(index, minlength=size).reshape(self.count.shape).astype(np.float32)
        self.elevation_sum += np.bincount(index, weights=z, minlength=size).reshape(self.count.shape).astype(np.float32)
        np.maximum.at(self.elevation.reshape(-1), index, z)
        if semantic is not None:
            values = semantic.ravel()[valid[inside]]
            known = np.isfinite(values)
            self.semantic_sum += (
                np.bincount(index[known], weights=values[known], minlength=size)
                .reshape(self.count.shape)
                .astype(np.float32)
            )
            self.semantic_count += (
                np.bincount(index[known], minlength=size).reshape(self.count.shape).astype(np.float32)
            )
        return int(index.size)

    # --- layers -----------------------------------------------------------------------------------

    def layers(self) -> dict[str, np.ndarray]:
        """Every layer of LAYERS as a float32 array; NaN marks unobserved elevation, slope, step, roughness."""
        observed = self.count > 0
        with np.errstate(invalid="ignore", divide="ignore"):
            elevation = np.where(observed, self.elevation, np.nan).astype(np.float32)
            mean = np.where(observed, self.elevation_sum / self.count, np.nan).astype(np.float32)
        semantic = footprint_mean(self.semantic_sum, self.semantic_count, self.grid.resolution, self.config)
        geometry = geometric_traversability(mean, self.grid.resolution, self.config)
        return {
            "elevation": elevation,
            "elevation_mean": mean,
            "count": self.count.copy(),
            "semantic": semantic,
            "semantic_count": self.semantic_count.copy(),
            **geometry,
            "observed": observed.astype(np.float32),
        }

    def save(self, path: str | Path, robot: np.ndarray | None = None) -> MapFile:
        """Write map.npz (see MapFile): every layer, the grid and `robot` (x, y, heading in radians of the last
        camera pose; what `egotrav navigate` starts from; default the map's centre, facing +x)."""
        robot = np.array([*self.grid.centre, 0.0]) if robot is None else np.asarray(robot, float)
        saved = MapFile(self.grid, self.layers(), robot)
        saved.write(path)
        return saved


def footprint(resolution: float, config: MapConfig):
    """The robot's footprint as a square of 2 r + 1 cells a side: a function summing a layer over each cell's
    footprint (an OpenCV box filter), and the matching structuring element for dilate / erode."""
    side = 2 * max(1, int(round(config.footprint_radius / resolution))) + 1

    def box(values: np.ndarray) -> np.ndarray:
        return cv2.boxFilter(values, -1, (side, side), normalize=False, borderType=cv2.BORDER_CONSTANT)

    return box, np.ones((side, side), np.uint8)


def footprint_mean(total: np.ndarray, count: np.ndarray, resolution: float, config: MapConfig) -> np.ndarray:
    """Semantic traversability per cell: the mean of the values that fell within the footprint around it.

    Averaging over the footprint, not the cell alone, fills the gaps that sparse depth leaves between
    observed cells, the same way the geometric layer does; cells with nothing near keep the unobserved value.
    """
    box, _ = footprint(resolution, config)
    near_total, near_count = box(total), box(count)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(near_count > 0, near_total / near_count, config.unobserved_semantic).astype(np.float32)


def geometric_traversability(elevation: np.ndarray, resolution: float, config: MapConfig) -> dict[str, np.ndarray]:
    """Slope, step and roughness over the footprint (a square of 2 r + 1 cells a side), each scaled by its
    limit; a cell is as traversable as its worst criterion allows:
    geometric = 1 - max(slope / max_slope, step / max_step, roughness / max_roughness).

    A cell whose footprint holds any observed cell is judged from those: sparse depth (a LiDAR's scan lines)
    leaves most cells of a fine grid empty, yet the ground between two lines is known well enough. Every
    array stays float32 and every neighbourhood sum is an OpenCV box filter: about 5 ms for 400 x 400.
    """
    observed = np.isfinite(elevation)
    box, square = footprint(resolution, config)
    nan = np.float32(np.nan)
    z = np.where(observed, elevation, np.float32(0))
    weight = box(observed.astype(np.float32))
    known = weight > 0
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        local_mean = box(z) / weight  # NaN where nothing is near, so no slope is measured across that edge
        grad_x, grad_y = _gradient(local_mean, resolution)
        tangent = np.sqrt(grad_x * grad_x + grad_y * grad_y)
        slope = np.where(np.isfinite(tangent), np.degrees(np.arctan(tangent)), np.float32(0))
        residual = np.where(observed, z - local_mean, np.float32(0))
        roughness = np.sqrt(box(residual * residual) / weight)
        step = cv2.dilate(np.where(observed, elevation, np.float32(-np.inf)), square) - cv2.erode(
            np.where(observed, elevation, np.float32(np.inf)), square
        )
        score = np.maximum(
            np.maximum(slope / np.float32(config.max_slope_deg), step / np.float32(config.max_step)),
            roughness / np.float32(config.max_roughness),
        )
    geometric = np.where(known, np.clip(1 - score, 0, 1), np.float32(config.unobserved_geometric))
    return {
        "slope": np.where(known, slope, nan),
        "step": np.where(known, step, nan),
        "roughness": np.where(known, roughness, nan),
        "geometric": geometric.astype(np.float32),
    }


def _gradient(values: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """np.gradient's central differences (one-sided at the borders), in float32 and several times faster."""
    scale = np.float32(1 / spacing)
    along_rows, along_columns = np.empty_like(values), np.empty_like(values)
    along_rows[1:-1] = (values[2:] - values[:-2]) * (scale / 2)
    along_rows[0], along_rows[-1] = (values[1] - values[0]) * scale, (values[-1] - values[-2]) * scale
    along_columns[:, 1:-1] = (values[:, 2:] - values[:, :-2]) * (scale / 2)
    along_columns[:, 0] = (values[:, 1] - values[:, 0]) * scale
    along_columns[:, -1] = (values[:, -1] - values[:, -2]) * scale
    return along_rows, along_columns


def _shifted(layer: np.ndarray, shift: np.ndarray, empty: float) -> np.ndarray:
    """`layer` moved by -shift cells (the map moved by +shift), new cells set to `empty`."""
    out = np.full_like(layer, empty)
    n = layer.shape[0]
    (di, dj) = shift
    if abs(di) >= n or abs(dj) >= n:
        return out
    src_i, dst_i = (slice(di, n), slice(0, n - di)) if di >= 0 else (slice(0, n + di), slice(-di, n))
    src_j, dst_j = (slice(dj, n), slice(0, n - dj)) if dj >= 0 else (slice(0, n + dj), slice(-dj, n))
    out[dst_i, dst_j] = layer[src_i, src_j]
    return out
