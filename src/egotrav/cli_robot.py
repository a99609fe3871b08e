"""The verbs a robot runs (predict, export, map, navigate): the exported estimator, the map and the planner.
They are registered on the `egotrav` app by egotrav.cli; kept apart so that what a robot needs reads on its own."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from egotrav.cli_shared import (
    Backend,
    Calib,
    CalibFormat,
    Precision,
    Profile,
    Trajectory,
    TrajectoryFormat,
    described,
    make_recording,
    one_of,
    recording_help,
    stage_config,
    table,
    up_vector,
)
from egotrav.errors import InputError
from egotrav.io.lock import claimed


def predict(
    model: Annotated[Path, typer.Argument(metavar="RUN_OR_ONNX", help="Training run, model folder or ONNX file.")],
    recording: Annotated[Path, typer.Argument(metavar="RECORDING", help="Image folder or video file.")],
    out: Annotated[Path, typer.Option(help="Folder for traversability PNGs (255 x p) and overlays/.")],
    backend: Backend = "auto",
    precision: Precision = "auto",
    profile: Profile = "urban",
) -> None:
    """Per-pixel traversability for every image or frame, as PNGs and colour overlays."""
    from egotrav.deploy.predict import run_predict

    config = stage_config(profile, "evaluate")
    with claimed(out, "these predictions"):
        summary = run_predict(model, recording, out, threshold=config.threshold, backend=backend, precision=precision)
    table(f"predict -> {out}", summary)


def export(
    run: Annotated[Path, typer.Argument(help="Training run or model folder.")],
    out: Annotated[Path, typer.Option(help="Output .onnx file.")],
    int8: Annotated[bool, typer.Option(help="Static int8 quantisation of the whole network (NNCF), calibrated on --calibration.")] = False,
    calibration: Annotated[Optional[Path], typer.Option(metavar="DATASET", help="Dataset (or image folder) of the run's kind of frames, for --int8 (at most a few hundred are used).")] = None,
    format: Annotated[str, typer.Option("--format", help="onnx | openvino (the .onnx file plus OpenVINO IR beside it: .xml and .bin).")] = "onnx",
) -> None:
    """Export the estimator to ONNX with dynamic height and width (and OpenVINO IR with --format openvino)."""
    from egotrav.deploy.export import run_export

    with claimed(out, f"export {out.name}", file=True):
        written = run_export(run, out, int8=int8, calibration=calibration, format=format)
    Console().print(f"onnx: {written}" + (f"\nopenvino: {written.with_suffix('.xml')}" if format == "openvino" else ""))



def map_command(
    out: Annotated[Path, typer.Option(help="Map folder: map.npz, one PNG per layer, map.png, map.json.")],
    recording: Annotated[Optional[Path], typer.Argument(metavar="RGBD", help="Folder with rgb/ and depth/ images of the same names, or a ROS bag (with --rgb-topic and --depth-topic).")] = None,
    calib: Calib = None,
    poses: Annotated[Optional[Path], typer.Option(help="Camera poses, one per frame in name order: an `egotrav poses` folder or a trajectory file (needed for several frames).")] = None,
    trajectory: Trajectory = None,
    trajectory_format: TrajectoryFormat = "tum",
    model: Annotated[Optional[Path], typer.Option(help="Estimator (training run, model folder or ONNX) for the semantic layer.")] = None,
    traversability: Annotated[Optional[Path], typer.Option(help="Folder of per-pixel traversability PNGs (255 x p), same names.")] = None,
    backend: Backend = "auto",
    precision: Precision = "auto",
    depth_scale: Annotated[Optional[float], typer.Option(help=described("MapConfig", "depth_scale", "map"))] = None,
    size: Annotated[Optional[float], typer.Option(help=described("MapConfig", "size", "map"))] = None,
    resolution: Annotated[Optional[float], typer.Option(help=described("MapConfig", "resolution", "map"))] = None,
    up: Annotated[Optional[str], typer.Option(help="Up in the first camera's frame: x,y,z, or 'ground' for the ground plane in its depth (default 0,-1,0: level).")] = None,
    calib_format: CalibFormat = None,
    rgb_topic: Annotated[Optional[str], typer.Option("--rgb-topic", "--image-topic", help="Colour image topic of a ROS bag.")] = None,
    depth_topic: Annotated[Optional[str], typer.Option(help=recording_help("depth_topic"))] = None,
    pose_topic: Annotated[Optional[str], typer.Option("--pose-topic", "--odom-topic", help=recording_help("pose_topic"))] = None,
    bag_out: Annotated[Optional[Path], typer.Option(help="Also write the run as a ROS 2 bag (MCAP) in this new folder: each frame's traversability (sensor_msgs/Image) and the geometric, semantic and combined layers (nav_msgs/OccupancyGrid).")] = None,
    profile: Profile = "urban",
    rgbd: Annotated[Optional[Path], typer.Option("--rgbd", hidden=True)] = None,
    poses_format: Annotated[Optional[str], typer.Option("--poses-format", hidden=True)] = None,
) -> None:
    """Integrate RGB-D frames into a 2.5D grid map with geometric and semantic traversability layers."""
    from egotrav.deploy.navigate import run_map

    folder = one_of("RGBD", recording, rgbd, "--rgbd")
    if folder is None:
        raise InputError("give the RGB-D folder (rgb/ and depth/) or a ROS bag as the first argument")
    track = one_of("--trajectory", trajectory, poses, "--poses FILE")
    fmt = poses_format or trajectory_format
    config = stage_config(profile, "map", size=size, resolution=resolution, depth_scale=depth_scale)
    rgbd_input = make_recording(folder, image_topic=rgb_topic, trajectory=track, trajectory_format=fmt, calibration=calib,
                            calibration_format=calib_format, depth_topic=depth_topic, pose_topic=pose_topic)
    with claimed(out, "this map"):
        summary = run_map(rgbd_input, out, config, model=model, traversability=traversability,
                          up=up if up == "ground" else up_vector(up), backend=backend, precision=precision,
                          bag_out=bag_out, plan=stage_config(profile, "plan") if bag_out else None)
    table(f"map -> {out}", {k: v for k, v in summary.items() if k != "layers"})


def navigate(
    map_dir: Annotated[Path, typer.Option("--map", help="Map folder written by egotrav map.")],
    out: Annotated[Path, typer.Option(help="Folder for path.csv, plan.json, plan.png.")],
    goal: Annotated[Optional[str], typer.Option(help="Goal x,y in metres, map frame.")] = None,
    ahead: Annotated[Optional[float], typer.Option(help=described("PlanConfig", "ahead", "plan"))] = None,
    yaw: Annotated[float, typer.Option(help="Direction of the --ahead goal, degrees left of the robot's heading.")] = 0.0,
    iterations: Annotated[Optional[int], typer.Option(help=described("PlanConfig", "iterations", "plan"))] = None,
    time_budget: Annotated[Optional[float], typer.Option(help=described("PlanConfig", "time_budget_s", "plan"))] = None,
    profile: Profile = "urban",
) -> None:
    """Plan a path on a map with RRT*: path length, geometric and semantic traversability in one cost."""
    from egotrav.deploy.navigate import parse_goal, run_navigate

    config = stage_config(profile, "plan", iterations=iterations, time_budget_s=time_budget)
    with claimed(out, "this plan", keep_written=True):  # a failed plan is written, then reported
        result = run_navigate(map_dir, out, config, goal=parse_goal(goal), ahead=ahead, yaw_deg=yaw)
    table(f"navigate -> {out}", {k: v for k, v in result.items() if k != "weights"})


