"""`egotrav map` and `egotrav navigate`: RGB-D folders to a saved grid map, and a saved map to a path."""

from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path

import cv2
import numpy as np

from egotrav.config import MapConfig, PlanConfig, dump_config
from egotrav.deploy.gridmap import LAYERS, GridMap, ground_up, level_camera_pose, load_map, read_depth
from egotrav.deploy.planner import goal_ahead, plan_path
from egotrav.errors import InputError
from egotrav.geometry import invert_pose
from egotrav.io.calibration import read_calibration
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
            raise InputError(f"{count} RGB-D frames need --poses (one camera pose per frame, in name order)")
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


def run_map(rgbd: Path, calib: Path, out: Path, config: MapConfig, poses: Path | None = None,
            model: Path | None = None, traversability: Path | None = None, depth_scale: float = 1000.0,
            up: np.ndarray | str | None = None, calib_format: str | None = None, trajectory_format: str = "tum") -> dict:
    """Integrate every RGB-D frame of `rgbd` into one robot-centric map; write map.npz, pictures, map.json.

    `up` is the up direction in the first camera's frame, "ground" to take it from the ground plane in the
    first depth image, or None for a level camera.
    """
    if model is not None and traversability is not None:
        raise InputError("give --model or --traversability, not both")
    pairs = rgbd_pairs(rgbd)
    camera = read_calibration(calib, calib_format).camera
    if isinstance(up, str):
        up = ground_up(read_depth(pairs[0][2], depth_scale), camera)
    camera_poses = _camera_poses(poses, len(pairs), up, trajectory_format)
    runtime = None
    if model is not None:
        from egotrav.deploy.runtime import TraversabilityRuntime

        runtime = TraversabilityRuntime(model)
    out.mkdir(parents=True, exist_ok=True)
    grid = GridMap(config, center=tuple(camera_poses[0][:2, 3]))
    points, update_ms, image = 0, [], None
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
        semantic = _traversability(stem, image, runtime, traversability)
        if semantic is not None and semantic.shape != depth.shape:
            semantic = cv2.resize(semantic, (depth.shape[1], depth.shape[0]), interpolation=cv2.INTER_LINEAR)
        began = time.perf_counter()
        grid.move_to(tuple(pose[:2, 3]))
        points += grid.integrate(depth, camera, pose, semantic)
        update_ms.append(1000 * (time.perf_counter() - began))
    if points == 0:
        raise InputError(f"no valid depth fell inside the {config.size} m map (check --depth-scale, now "
                         f"{depth_scale} units per metre, and --size)")
    last = camera_poses[-1]
    heading = math.atan2(last[1, 2], last[0, 2])  # the optical axis (camera z) seen from above
    layers = grid.save(out / "map.npz", robot=np.array([last[0, 3], last[1, 3], heading]))
    from egotrav.viz import plot_layer, plot_map

    for name in LAYERS:
        plot_layer(layers, name, out / f"{name}.png")
    plot_map(layers, image, out / "map.png")
    dump_config(config, out / "config.yaml")
    observed = layers["observed"] > 0
    summary = {
        "frames": len(pairs), "points": points, "cells": int(grid.cells), "resolution": grid.resolution,
        "observed_cells": int(observed.sum()), "up_in_first_camera": np.round(camera_poses[0][2, :3], 4).tolist(),
        "median_ground_elevation": round(float(np.nanmedian(layers["elevation_mean"])), 3),
        "semantic": "model" if runtime else ("images" if traversability else "none"),
        "integrate_ms_mean": round(float(np.mean(update_ms)), 2), "layers": list(LAYERS),
    }
    (out / "map.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def run_navigate(map_dir: Path, out: Path, config: PlanConfig, goal: tuple[float, float] | None = None,
                 ahead: float | None = None, yaw_deg: float = 0.0) -> dict:
    """Plan from the map's robot pose to `goal` (map frame) or to the point `ahead` metres away at `yaw_deg`;
    write path.csv, plan.json and plan.png. A failed plan is written too, then reported as an error."""
    if goal is not None and ahead is not None:
        raise InputError("give --goal or --ahead, not both")
    layers = load_map(map_dir)
    if "robot" in layers:
        robot = layers["robot"]
    else:  # a map written by other code: the robot at its centre, facing +x
        centre = np.asarray(layers["origin"]) + (layers["geometric"].shape[0] - 1) * float(layers["resolution"]) / 2
        robot = np.array([*centre, 0.0])
    start = robot[:2]
    target = np.asarray(goal, float) if goal is not None else goal_ahead(
        start, float(robot[2]), ahead if ahead is not None else config.ahead, math.radians(yaw_deg))
    plan = plan_path(layers, start, target, config)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "path.csv", "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["x", "y"])
        writer.writerows(np.round(plan.path, 4).tolist())
    result = {"start": np.round(start, 3).tolist(), "goal": np.round(target, 3).tolist(), **plan.summary(),
              "weights": {"length": config.w_length, "geometric": config.w_geometric, "semantic": config.w_semantic},
              "time_budget_s": config.time_budget_s}
    if not plan.solved:
        result["cost"] = None  # JSON has no infinity
    (out / "plan.json").write_text(json.dumps(result, indent=2) + "\n")
    from egotrav.viz import plot_map

    plot_map(layers, None, out / "plan.png", plan.path, target)
    dump_config(config, out / "config.yaml")
    if not plan.solved:
        raise InputError(f"no path from ({start[0]:.2f}, {start[1]:.2f}) to ({target[0]:.2f}, {target[1]:.2f}) m "
                         f"found in {config.time_budget_s} s (written to {out / 'plan.json'} as unsolved)")
    return result
