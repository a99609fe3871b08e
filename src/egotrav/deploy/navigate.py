"""`egotrav map` and `egotrav navigate`: RGB-D folders to a saved grid map, and a saved map to a path."""

from __future__ import annotations

import functools
import math
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from egotrav.config import MapConfig, PlanConfig, dump_config
from egotrav.deploy.gridmap import LAYERS, GridMap, level_camera_pose
from egotrav.deploy.gridmap import ground_up as ground_up_of
from egotrav.deploy.mapfile import MapFile
from egotrav.deploy.planner import goal_ahead, plan_path
from egotrav.errors import InputError
from egotrav.geometry import invert_pose
from egotrav.io.depth import read_depth
from egotrav.io.imu import write_csv
from egotrav.io.posed import RGBDPoses
from egotrav.io.recording import Recording
from egotrav.io.rosbag import is_bag
from egotrav.io.video import IMAGE_SUFFIXES
from egotrav.logs import tracked
from egotrav.results import StageReport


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
        depth = next(
            (p for p in (depth_dir / f"{rgb.stem}{s}" for s in (".png", ".tiff", ".tif", ".npy")) if p.is_file()), None
        )
        if depth is None:
            raise InputError(f"{rgb.name} has no depth image {rgb.stem}.png in {depth_dir}")
        pairs.append((rgb.stem, rgb, depth))
    return pairs


def _folder_frames(rgbd: Recording, depth_scale: float):
    """Frames of an RGB-D folder, read as they are asked for: (stem, stamp, BGR image, depth, world_from_camera
    or None), stamped one second apart (a folder has no clock), the poses from the recording's trajectory
    (one per frame, in name order); the depth camera; and how many frames there are."""
    pairs = rgbd_pairs(rgbd.path)
    opened = RGBDPoses.open(rgbd, len(pairs))
    poses: Sequence[np.ndarray | None] = opened.poses if opened.poses else [None] * len(pairs)

    def frames():
        for index, ((stem, rgb_path, depth_path), pose) in enumerate(zip(pairs, poses, strict=True)):
            image = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
            if image is None:
                raise InputError(f"{rgb_path} is not a readable image")
            yield stem, float(index), image, read_depth(depth_path, depth_scale), pose

    return frames(), opened.camera, len(pairs)


def _bag_frames(rgbd: Recording, config: MapConfig):
    """Frames of a ROS bag's colour and depth topics, the same items as _folder_frames, posed by the bag's
    pose or odometry topic where given; frames outside its time span are left out and counted, like those
    without depth. Returns the frames, the camera's frame id and a function counting what was left out."""
    from egotrav.io.rosbag import BagRGBD, read_bag_trajectory

    if rgbd.image_topic is None or rgbd.depth_topic is None:
        raise InputError(f"{rgbd.path} is a ROS bag: pass --rgb-topic and --depth-topic to say which images to map")
    source = BagRGBD(rgbd.path, rgbd.image_topic, rgbd.depth_topic, config.depth_scale, config.sync_tolerance)
    trajectory = None if rgbd.pose_topic is None else read_bag_trajectory(rgbd.path, rgbd.pose_topic, source.frame_id)
    unposed = [0]

    def frames():
        for index, (stamp, image, depth) in enumerate(source):
            if trajectory is not None and not trajectory.covers([stamp])[0]:
                unposed[0] += 1
                continue
            yield f"{index:06d}", stamp, image, depth, None if trajectory is None else trajectory.interpolate(stamp)[0]

    return frames(), source.frame_id, lambda: {"without depth": source.skipped, "outside the poses": unposed[0]}


def _ahead(items, function, threaded: bool):
    """function(item) for each item, in order. Threaded, the next one is computed in a worker thread while
    the caller works on the current one (ONNX Runtime, OpenVINO, OpenCV and the bag's decoding release the
    GIL); errors reach the caller at the item that raised them."""
    if not threaded:
        yield from map(function, items)
        return
    items, end = iter(items), object()

    def step():
        item = next(items, end)
        return end if item is end else function(item)

    with ThreadPoolExecutor(1) as pool:
        pending = pool.submit(step)
        while (result := pending.result()) is not end:
            pending = pool.submit(step)
            yield result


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


#: Topics of the ROS 2 bag `egotrav map --bag-out` writes.
IMAGE_TOPIC = "/egotrav/traversability"
GRID_TOPIC = "/egotrav/map/{}"
MAP_FRAME = "map"


def _write_grids(bag, saved: MapFile, config: MapConfig, plan: PlanConfig, stamp: float) -> None:
    """The map's geometric, semantic and combined traversability as OccupancyGrids. A cell is unknown where no
    depth (geometric) or no traversability value (semantic) reached its footprint; combined is what the
    planner weighs, 1 - (w_geometric (1 - geometric) + w_semantic (1 - semantic)) / (w_geometric + w_semantic),
    0 on its obstacles, and known where both are."""
    from egotrav.deploy.gridmap import footprint
    from egotrav.deploy.planner import CostField

    box, _ = footprint(saved.grid.resolution, config)
    known = {"geometric": np.isfinite(saved["slope"]), "semantic": box(saved["semantic_count"]) > 0}
    known["combined"] = known["geometric"] & known["semantic"]
    costs, weights = CostField(saved, plan), plan.w_geometric + plan.w_semantic
    layers = {
        "geometric": saved["geometric"],
        "semantic": saved["semantic"],
        "combined": np.where(costs.valid, 1 - costs.per_metre / weights if weights else 1.0, 0.0),
    }
    corner = saved.grid.bounds[0]
    for name, values in layers.items():  # rows along x here, along y in an OccupancyGrid: transposed
        bag.occupancy(GRID_TOPIC.format(name), stamp, MAP_FRAME, values.T, known[name].T, saved.grid.resolution, corner)


class MapReport(StageReport):
    """map.json: the frames mapped, the depth points integrated, the map's cells (those observed), the first
    camera's up, the ground's median elevation (NaN, null in JSON, when no cell has one), the rates (see
    run_map; `estimator_hz` only where something was estimated), whether the loop was pipelined, the layers,
    whether their pictures were drawn (not without matplotlib), the bag written (only with one), what gave the
    semantic layer, and the frames a bag's run left out."""

    frames: int
    points: int
    cells: int
    resolution: float
    observed_cells: int
    up_in_first_camera: list[float]
    median_ground_elevation: float | None
    integrate_ms_mean: float
    estimator_hz: float | None = None
    loop_hz: float
    pipeline: bool
    layers: list[str]
    pictures: bool = True  # False: matplotlib was not there to draw them (a robot's install)
    bag: str | None = None
    semantic: str
    left_out_frames: dict[str, int] | None = None


def run_map(
    rgbd: Recording,
    out: Path,
    config: MapConfig,
    *,
    model: Path | None = None,
    traversability: Path | None = None,
    up=None,
    backend: str = "auto",
    precision: str = "auto",
    bag_out: Path | None = None,
    plan: PlanConfig | None = None,
) -> MapReport:
    """Integrate every RGB-D frame of `rgbd` (a folder of rgb/ and depth/ with, for several frames, its
    trajectory or poses folder; or a ROS bag's colour, depth and pose topics) into one robot-centric map;
    write map.npz, pictures, map.json, and with `bag_out` a ROS 2 bag of the run (see MapBagWriter; `plan`
    weighs its combined layer).

    `up` is the up direction in the first camera's frame (None: a level camera), or "ground" for the
    ground plane in the first depth image. `backend` and `precision` choose the estimator's runtime (see
    deploy/runtime.py). With `config.pipeline` the next frame is read and estimated while the current one
    updates the map. The summary's `estimator_hz` is the estimator's rate (median), `loop_hz` the robot's
    loop rate: frames through the whole loop per second (the median time between two map updates; for a
    single frame its estimator plus map update).
    """
    if model is not None and traversability is not None:
        raise InputError("give a model or a folder of traversability images, not both")
    frames, camera, count, frame_id, left_out = _frames(rgbd, config)
    runtime = None
    if model is not None:
        from egotrav.deploy.runtime import TraversabilityRuntime

        runtime = TraversabilityRuntime(model, backend, precision)
    estimate = functools.partial(
        _estimate, camera=camera, calibration=rgbd.calibration, runtime=runtime, traversability=traversability
    )
    bag = None
    if bag_out is not None:
        from egotrav.io.rosbag import MapBagWriter

        bag = MapBagWriter(bag_out)
    try:
        summary = _integrate(frames, count, estimate, rgbd, out, config, camera, up, bag, frame_id, plan)
    except BaseException:
        if bag is not None:
            bag.discard()
        raise
    if bag is not None:
        summary["bag"] = str(bag.close())
    summary["semantic"] = (
        f"model ({runtime.backend} {runtime.precision})" if runtime else ("images" if traversability else "none")
    )
    if summary["semantic"] == "none":
        del summary["estimator_hz"]  # nothing was estimated
    if left_out is not None:
        summary["left_out_frames"] = left_out()
    report = MapReport(**summary)
    report.write(out / "map.json")
    return report


def _frames(rgbd: Recording, config: MapConfig):
    """The frames to map, the depth camera, how many frames (None for a bag), the camera's frame id, and a
    function counting the frames left out (None for a folder)."""
    if is_bag(rgbd.path):
        if rgbd.trajectory is not None:
            raise InputError(
                "a bag's poses come from its --pose-topic or --odom-topic: --poses and --trajectory are "
                "for an RGB-D folder"
            )
        frames, frame_id, left_out = _bag_frames(rgbd, config)
        return frames, RGBDPoses.open(rgbd, 0).camera, None, frame_id, left_out
    if rgbd.image_topic or rgbd.depth_topic or rgbd.pose_topic:
        raise InputError(f"{rgbd.path} is not a ROS bag: --rgb-topic, --depth-topic and --pose-topic are for one")
    frames, camera, count = _folder_frames(rgbd, config.depth_scale)
    if count > 1 and rgbd.trajectory is None:
        raise InputError(
            f"{count} RGB-D frames need --poses (an egotrav poses folder, or a trajectory file "
            "with one camera pose per frame, in name order)"
        )
    return frames, camera, count, "camera", None


def _estimate(frame, camera, calibration: Path | None, runtime, traversability: Path | None):
    """A frame, its traversability (the model's or the folder's, at the depth's size, or None) and the
    milliseconds it took; images and depth of other sizes than each other or the camera are one sentence."""
    stem, _, image, depth, _ = frame
    if image.shape[:2] != depth.shape:
        raise InputError(
            f"{stem}: the RGB image is {image.shape[1]}x{image.shape[0]} but the depth image is "
            f"{depth.shape[1]}x{depth.shape[0]}; they must be pixel-aligned"
        )
    if camera.width is not None and (camera.width, camera.height) != (image.shape[1], image.shape[0]):
        raise InputError(
            f"{calibration} is for {camera.width}x{camera.height} images, {stem} is {image.shape[1]}x{image.shape[0]}"
        )
    began = time.perf_counter()
    semantic = _traversability(stem, image, runtime, traversability)
    if semantic is not None and semantic.shape != depth.shape:
        semantic = cv2.resize(semantic, (depth.shape[1], depth.shape[0]), interpolation=cv2.INTER_LINEAR)
    return frame, semantic, 1000 * (time.perf_counter() - began)


@dataclass
class _Mapped:
    """What run_map's loop leaves: the map, the first and last camera poses in its frame, the last frame's image
    and stamp, the depth points integrated, and each frame's estimator and update milliseconds and end time."""

    grid: GridMap
    map_from_world: np.ndarray  # the map frame: level, at the first camera
    first: np.ndarray
    last: np.ndarray
    image: np.ndarray
    stamp: float
    points: int = 0
    estimator_ms: list[float] = field(default_factory=list)
    update_ms: list[float] = field(default_factory=list)
    updated: list[float] = field(default_factory=list)


def _integrate(
    frames,
    count: int | None,
    estimate,
    rgbd: Recording,
    out: Path,
    config: MapConfig,
    camera,
    up,
    bag,
    frame_id: str,
    plan: PlanConfig | None,
) -> dict:
    """run_map's loop and its map files: the frames read and estimated `_ahead` of the map update."""
    read = _ahead(frames, lambda frame: frame, config.pipeline)  # the sensor's side, one frame ahead
    mapped = None
    for (_, stamp, image, depth, world), semantic, milliseconds in tracked(
        _ahead(read, estimate, config.pipeline), "map", count
    ):
        if mapped is None:
            if isinstance(up, str) and up == "ground":
                up = ground_up_of(depth, camera, config)
            level = level_camera_pose(None if up is None else np.asarray(up, float))
            map_from_world = level if world is None else level @ invert_pose(world)  # the first camera: level
            first = map_from_world if world is None else map_from_world @ world
            mapped = _Mapped(GridMap(config, center=tuple(level[:2, 3])), map_from_world, first, first, image, stamp)
        elif world is None:
            raise InputError(
                f"{rgbd.path} has several RGB-D frames: they need poses (--pose-topic or --odom-topic for a bag)"
            )
        mapped.last = mapped.map_from_world if world is None else mapped.map_from_world @ world
        mapped.image, mapped.stamp = image, stamp
        began = time.perf_counter()
        mapped.grid.move_to(tuple(mapped.last[:2, 3]))
        mapped.points += mapped.grid.integrate(depth, camera, mapped.last, semantic)
        mapped.update_ms.append(1000 * (time.perf_counter() - began))
        mapped.estimator_ms.append(milliseconds)
        if bag is not None:
            bag.transform(stamp, MAP_FRAME, frame_id, mapped.last)
            if semantic is not None:
                bag.image(IMAGE_TOPIC, stamp, frame_id, semantic)
        mapped.updated.append(time.perf_counter())
    if mapped is None:
        raise InputError(f"{rgbd.path} gave no RGB-D frame to map")
    return _map_files(mapped, out, config, bag, plan)


def _map_files(mapped: _Mapped, out: Path, config: MapConfig, bag, plan: PlanConfig | None) -> dict:
    """The map, its pictures and config (and the bag's grids) in `out`; the summary run_map returns."""
    if mapped.points == 0:
        raise InputError(
            f"no valid depth fell inside the {config.size} m map (check --depth-scale, now "
            f"{config.depth_scale} units per metre, and --size)"
        )
    last = mapped.last
    heading = math.atan2(last[1, 2], last[0, 2])  # the optical axis (camera z) seen from above
    out.mkdir(parents=True, exist_ok=True)
    saved = mapped.grid.save(out / "map.npz", robot=np.array([last[0, 3], last[1, 3], heading]))
    if bag is not None:
        _write_grids(bag, saved, config, plan or PlanConfig(), mapped.stamp)
    from egotrav.viz import NO_PLOTS, can_plot, plot_layer, plot_map

    pictures = can_plot()
    if pictures:
        for name in LAYERS:
            plot_layer(saved, name, out / f"{name}.png")
        plot_map(saved, mapped.image, out / "map.png")
    else:
        print(f"egotrav map: {NO_PLOTS}", file=sys.stderr)
    dump_config(config, out / "config.yaml")
    layers = saved.layers
    observed = layers["observed"] > 0
    estimator_ms, update_ms = mapped.estimator_ms, mapped.update_ms
    loop_ms = 1000 * np.diff(mapped.updated) if len(mapped.updated) > 1 else [estimator_ms[0] + update_ms[0]]
    return {
        "frames": len(mapped.updated),
        "points": mapped.points,
        "cells": int(saved.grid.cells),
        "resolution": saved.grid.resolution,
        "observed_cells": int(observed.sum()),
        "up_in_first_camera": np.round(mapped.first[2, :3], 4).tolist(),
        "median_ground_elevation": round(float(np.nanmedian(layers["elevation_mean"])), 3),
        "integrate_ms_mean": round(float(np.mean(update_ms)), 2),
        "estimator_hz": round(1000 / max(float(np.median(estimator_ms)), 1e-3), 1),
        "loop_hz": round(1000 / max(float(np.median(loop_ms)), 1e-3), 1),
        "pipeline": config.pipeline,
        "layers": list(LAYERS),
        "pictures": pictures,
    }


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


class PlanReport(StageReport):
    """plan.json: start and goal (map frame, metres), the plan's numbers (see Plan; an unsolved plan's cost is
    infinite, null in JSON), the cost's weights and RRT*'s time cap."""

    start: list[float]
    goal: list[float]
    solved: bool
    cost: float | None
    length: float
    geometric_cost: float
    semantic_cost: float
    time_s: float
    planner: str
    iterations: int
    cut_short: bool
    weights: dict[str, float]
    time_budget_s: float | None


def run_navigate(
    map_dir: Path,
    out: Path,
    config: PlanConfig,
    goal: tuple[float, float] | None = None,
    ahead: float | None = None,
    yaw_deg: float = 0.0,
) -> PlanReport:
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
    target = (
        np.asarray(goal, float)
        if goal is not None
        else goal_ahead(start, float(robot[2]), ahead if ahead is not None else config.ahead, math.radians(yaw_deg))
    )
    plan = plan_path(saved, start, target, config)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "path.csv", "x,y", plan.path.reshape(-1, 2), "%.4f")
    result = PlanReport(
        start=np.round(start, 3).tolist(),
        goal=np.round(target, 3).tolist(),
        **plan.summary(),
        weights={"length": config.w_length, "geometric": config.w_geometric, "semantic": config.w_semantic},
        time_budget_s=config.time_budget_s,
    )
    if plan.cut_short:
        print(
            f"the time cap of {config.time_budget_s} s stopped RRT* after {plan.iterations} of its "
            f"{config.iterations} iterations: this plan depends on the machine's speed and load",
            file=sys.stderr,
        )
    result.write(out / "plan.json")  # an unsolved plan's infinite cost becomes null
    from egotrav.viz import NO_PLOTS, can_plot, plot_map

    if can_plot():
        plot_map(saved, None, out / "plan.png", plan.path, target)
    else:
        print(f"egotrav navigate: {NO_PLOTS}", file=sys.stderr)
    dump_config(config, out / "config.yaml")
    if not plan.solved:
        raise InputError(
            f"no path from ({start[0]:.2f}, {start[1]:.2f}) to ({target[0]:.2f}, {target[1]:.2f}) m "
            f"found in {plan.iterations} RRT* iterations (written to {out / 'plan.json'} as unsolved)"
        )
    return result
