"""`egotrav map` and `egotrav navigate`: RGB-D folders to a saved grid map, and a saved map to a path."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from egotrav.config import MapConfig, PlanConfig, dump_config
from egotrav.deploy.gridmap import LAYERS, GridMap, level_camera_pose
from egotrav.io.depth import read_depth
from egotrav.deploy.gridmap import ground_up as ground_up_of
from egotrav.deploy.mapfile import MapFile
from egotrav.deploy.planner import goal_ahead, plan_path
from egotrav.errors import InputError
from egotrav.geometry import invert_pose
from egotrav.files import write_json
from egotrav.io.calibration import read_calibration
from egotrav.io.imu import write_csv
from egotrav.io.recording import Recording
from egotrav.io.video import IMAGE_SUFFIXES
from egotrav.logs import tracked


def rgbd_pairs(folder: Path) -> list[tuple[str, Path, Path]]:
    """(stem, rgb, depth) for every image in `folder/rgb` with a depth image of the same stem in `folder/depth`."""
    folder = Path(folder)
    rgb_dir, depth_dir = folder / "rgb", folder / "depth"
    if not rgb_dir.is_dir() or not depth_dir.is_dir():
        raise InputError(f"{folder} must hold rgb/ and depth/ folders of images with the same names")
    rgbs = sorted(p for p in rgb_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not rgbs:
        raise InputError(f"{rgb_dir} holds no images")
    pairs = []
    for rgb in rgbs:
        depth = next((p for p in (depth_dir / f"{rgb.stem}{s}" for s in (".png", ".tiff", ".tif", ".npy")) if p.is_file()), None)
        if depth is None:
            raise InputError(f"{rgb.name} has no depth image {rgb.stem}.png in {depth_dir}")
        pairs.append((rgb.stem, rgb, depth))
    return pairs


def _camera_poses(poses: Path | None, count: int, up: np.ndarray | None, trajectory_format: str) -> list[np.ndarray]:
    """Map-frame camera poses: the first camera at the origin, levelled by `up`; later ones follow `poses`."""
    level = level_camera_pose(up)
    if poses is None:
        if count > 1:
            raise InputError(f"{count} RGB-D frames need --poses (an egotrav poses folder, or a trajectory file "
                             "with one camera pose per frame, in name order)")
        return [level]
    from egotrav.io.trajectory import read_kitti, read_trajectory

    # Poses pair with frames by order, so KITTI's poses.txt needs no times.txt here.
    trajectory = read_kitti(poses, None) if trajectory_format == "kitti" else read_trajectory(poses, trajectory_format)
    world = list(trajectory.poses)
    if len(world) != count:
        raise InputError(f"{poses} holds {len(world)} poses but there are {count} RGB-D frames; give one pose per "
                         "frame, in the frames' name order")
    map_from_world = level @ invert_pose(world[0])
    return [map_from_world @ pose for pose in world]


def _traversability(stem: str, image: np.ndarray, runtime, folder: Path | None) -> np.ndarray | None:
    if runtime is not None:
        return runtime.predict(image)
    if folder is None:
        return None
    path = Path(folder) / f"{stem}.png"
    values = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if values is None:
        raise InputError(f"no traversability image {path} for RGB-D frame {stem}")
    return values.astype(np.float32) / 255.0


def run_map(rgbd: Recording, out: Path, config: MapConfig, *, model: Path | None = None,
            traversability: Path | None = None, up=None, ground_up: bool = False, backend: str = "auto",
            precision: str = "auto") -> dict:
    """Integrate every RGB-D frame of the folder `rgbd.path` (rgb/ and depth/, with its calibration and, for
    several frames, its trajectory) into one robot-centric map; write map.npz, pictures, map.json.

    `up` is the up direction in the first camera's frame (None: a level camera); `ground_up` takes it from
    the ground plane in the first depth image instead. `backend` and `precision` choose the estimator's
    runtime (see deploy/runtime.py). The summary's `loop_hz` is the robot's loop rate: estimator plus map
    update per frame, without reading the files.
    """
    if model is not None and traversability is not None:
        raise InputError("give --model or --traversability, not both")
    pairs = rgbd_pairs(rgbd.path)
    calib, depth_scale = rgbd.calibration, config.depth_scale
    camera = read_calibration(calib, rgbd.calibration_format, rgbd.camera).camera
    if ground_up:
        up = ground_up_of(read_depth(pairs[0][2], depth_scale), camera, config)
    camera_poses = _camera_poses(rgbd.trajectory, len(pairs), None if up is None else np.asarray(up, float),
                                 rgbd.trajectory_format)
    runtime = None
    if model is not None:
        from egotrav.deploy.runtime import TraversabilityRuntime

        runtime = TraversabilityRuntime(model, backend, precision)
    out.mkdir(parents=True, exist_ok=True)
    grid = GridMap(config, center=tuple(camera_poses[0][:2, 3]))
    points, update_ms, loop_ms, image = 0, [], [], None
    for (stem, rgb_path, depth_path), pose in tracked(list(zip(pairs, camera_poses)), "map"):
        image = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
        depth = read_depth(depth_path, depth_scale)
        if image is None:
            raise InputError(f"{rgb_path} is not a readable image")
        if image.shape[:2] != depth.shape:
            raise InputError(f"{stem}: the RGB image is {image.shape[1]}x{image.shape[0]} but the depth image is "
                             f"{depth.shape[1]}x{depth.shape[0]}; they must be pixel-aligned")
        if camera.width is not None and (camera.width, camera.height) != (image.shape[1], image.shape[0]):
            raise InputError(f"{calib} is for {camera.width}x{camera.height} images, {stem} is "
                             f"{image.shape[1]}x{image.shape[0]}")
        began = time.perf_counter()
        semantic = _traversability(stem, image, runtime, traversability)
        if semantic is not None and semantic.shape != depth.shape:
            semantic = cv2.resize(semantic, (depth.shape[1], depth.shape[0]), interpolation=cv2.INTER_LINEAR)
        estimated = time.perf_counter()
        grid.move_to(tuple(pose[:2, 3]))
        points += grid.integrate(depth, camera, pose, semantic)
        done = time.perf_counter()
        update_ms.append(1000 * (done - estimated))
        loop_ms.append(1000 * (done - began))
    if points == 0:
        raise InputError(f"no valid depth fell inside the {config.size} m map (check --depth-scale, now "
                         f"{depth_scale} units per metre, and --size)")
    last = camera_poses[-1]
    heading = math.atan2(last[1, 2], last[0, 2])  # the optical axis (camera z) seen from above
    saved = grid.save(out / "map.npz", robot=np.array([last[0, 3], last[1, 3], heading]))
    from egotrav.viz import plot_layer, plot_map

    for name in LAYERS:
        plot_layer(saved, name, out / f"{name}.png")
    plot_map(saved, image, out / "map.png")
    dump_config(config, out / "config.yaml")
    layers = saved.layers
    observed = layers["observed"] > 0
    summary = {
        "frames": len(pairs), "points": points, "cells": int(saved.grid.cells), "resolution": saved.grid.resolution,
        "observed_cells": int(observed.sum()), "up_in_first_camera": np.round(camera_poses[0][2, :3], 4).tolist(),
        "median_ground_elevation": round(float(np.nanmedian(layers["elevation_mean"])), 3),
        "semantic": (f"model ({runtime.backend} {runtime.precision})" if runtime
                     else ("images" if traversability else "none")),
        "integrate_ms_mean": round(float(np.mean(update_ms)), 2),
        "loop_hz": round(1000 / max(float(np.median(loop_ms)), 1e-3), 1), "layers": list(LAYERS),
    }
    write_json(out / "map.json", summary)
    return summary


def parse_goal(text: str | None) -> tuple[float, float] | None:
    """`--goal x,y` (metres, map frame) as two finite numbers, or one sentence."""
    if text is None:
        return None
    try:
        goal = tuple(float(v) for v in text.split(","))
    except ValueError:
        goal = ()
    if len(goal) != 2 or not all(math.isfinite(v) for v in goal):
        raise InputError(f"--goal takes two finite numbers x,y in metres, got {text!r}")
    return goal


def run_navigate(map_dir: Path, out: Path, config: PlanConfig, goal: tuple[float, float] | None = None,
                 ahead: float | None = None, yaw_deg: float = 0.0) -> dict:
    """Plan from the map's robot pose to `goal` (map frame) or to the point `ahead` metres away at `yaw_deg`;
    write path.csv, plan.json and plan.png. A failed plan is written too, then reported as an error."""
    if goal is not None and ahead is not None:
        raise InputError("give --goal or --ahead, not both")
    for name, value in (("--ahead", ahead), ("--yaw", yaw_deg)):
        if value is not None and not math.isfinite(value):
            raise InputError(f"{name} must be a finite number, not {value}")
    if ahead is not None and ahead <= 0:
        raise InputError(f"--ahead must be a distance above 0 metres, not {ahead}")
    saved = MapFile.read(map_dir)
    robot = saved.robot
    start = robot[:2]
    target = np.asarray(goal, float) if goal is not None else goal_ahead(
        start, float(robot[2]), ahead if ahead is not None else config.ahead, math.radians(yaw_deg))
    plan = plan_path(saved, start, target, config)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "path.csv", "x,y", plan.path.reshape(-1, 2), "%.4f")
    result = {"start": np.round(start, 3).tolist(), "goal": np.round(target, 3).tolist(), **plan.summary(),
              "weights": {"length": config.w_length, "geometric": config.w_geometric, "semantic": config.w_semantic},
              "time_budget_s": config.time_budget_s}
    if plan.cut_short:
        print(f"the time cap of {config.time_budget_s} s stopped RRT* after {plan.iterations} of its "
              f"{config.iterations} iterations: this plan depends on the machine's speed and load", file=sys.stderr)
    write_json(out / "plan.json", result)  # an unsolved plan's infinite cost becomes null
    from egotrav.viz import plot_map

    plot_map(saved, None, out / "plan.png", plan.path, target)
    dump_config(config, out / "config.yaml")
    if not plan.solved:
        raise InputError(f"no path from ({start[0]:.2f}, {start[1]:.2f}) to ({target[0]:.2f}, {target[1]:.2f}) m "
                         f"found in {plan.iterations} RRT* iterations (written to {out / 'plan.json'} as unsolved)")
    return result
