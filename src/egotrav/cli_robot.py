"""The verbs a robot runs (predict, export, map, navigate): the exported estimator, the map and the planner.
They are registered on the `egotrav` app by egotrav.cli; kept apart so that what a robot needs reads on its own."""

from __future__ import annotations

from rich.console import Console

from egotrav import cli_options as opt
from egotrav.cli_shared import make_recording, one_of, stage_config, table, up_vector
from egotrav.errors import InputError
from egotrav.io.lock import claimed


def predict(
    model: opt.PredictModel,
    recording: opt.PredictRecording,
    out: opt.PredictOut,
    backend: opt.Backend = "auto",
    precision: opt.Precision = "auto",
    profile: opt.Profile = "urban",
) -> None:
    """Per-pixel traversability for every image or frame, as PNGs and colour overlays."""
    from egotrav.deploy.predict import run_predict

    config = stage_config(profile, "evaluate")
    with claimed(out, "these predictions"):
        summary = run_predict(model, recording, out, threshold=config.threshold, backend=backend, precision=precision)
    table(f"predict -> {out}", summary)


def export(
    run: opt.ExportRun,
    out: opt.ExportOut,
    int8: opt.Int8 = False,
    calibration: opt.ExportCalibration = None,
    format: opt.ExportFormat = "onnx",
) -> None:
    """Export the estimator to ONNX with dynamic height and width (and OpenVINO IR with --format openvino)."""
    from egotrav.deploy.export import run_export

    with claimed(out, f"export {out.name}", file=True):
        written = run_export(run, out, int8=int8, calibration=calibration, format=format)
    Console().print(f"onnx: {written}" + (f"\nopenvino: {written.with_suffix('.xml')}" if format == "openvino" else ""))


def map_command(
    out: opt.MapOut,
    recording: opt.RGBDArg = None,
    calib: opt.Calib = None,
    poses: opt.MapPoses = None,
    trajectory: opt.Trajectory = None,
    trajectory_format: opt.TrajectoryFormat = "tum",
    model: opt.MapModel = None,
    traversability: opt.TraversabilityFolder = None,
    backend: opt.Backend = "auto",
    precision: opt.Precision = "auto",
    depth_scale: opt.DepthScale = None,
    size: opt.MapSize = None,
    resolution: opt.Resolution = None,
    up: opt.MapUp = None,
    calib_format: opt.CalibFormat = None,
    rgb_topic: opt.RGBTopic = None,
    depth_topic: opt.DepthTopic = None,
    pose_topic: opt.PoseTopic = None,
    bag_out: opt.BagOut = None,
    profile: opt.Profile = "urban",
    rgbd: opt.OldRGBD = None,
    poses_format: opt.PosesFormat = None,
) -> None:
    """Integrate RGB-D frames into a 2.5D grid map with geometric and semantic traversability layers."""
    from egotrav.deploy.navigate import run_map

    folder = one_of("RGBD", recording, rgbd, "--rgbd")
    if folder is None:
        raise InputError("give the RGB-D folder (rgb/ and depth/) or a ROS bag as the first argument")
    track = one_of("--trajectory", trajectory, poses, "--poses FILE")
    config = stage_config(profile, "map", size=size, resolution=resolution, depth_scale=depth_scale)
    rgbd_input = make_recording(
        folder,
        image_topic=rgb_topic,
        trajectory=track,
        trajectory_format=poses_format or trajectory_format,
        calibration=calib,
        calibration_format=calib_format,
        depth_topic=depth_topic,
        pose_topic=pose_topic,
    )
    with claimed(out, "this map"):
        plan = stage_config(profile, "plan") if bag_out else None
        summary = run_map(
            rgbd_input,
            out,
            config,
            model=model,
            traversability=traversability,
            up=up if up == "ground" else up_vector(up),
            backend=backend,
            precision=precision,
            bag_out=bag_out,
            plan=plan,
        )
    table(f"map -> {out}", summary.model_dump(exclude_unset=True, exclude={"layers"}))


def navigate(
    map_dir: opt.MapDir,
    out: opt.NavigateOut,
    goal: opt.Goal = None,
    ahead: opt.Ahead = None,
    yaw: opt.Yaw = 0.0,
    iterations: opt.Iterations = None,
    time_budget: opt.PlanTimeBudget = None,
    profile: opt.Profile = "urban",
) -> None:
    """Plan a path on a map with RRT*: path length, geometric and semantic traversability in one cost."""
    from egotrav.deploy.navigate import parse_goal, run_navigate

    config = stage_config(profile, "plan", iterations=iterations, time_budget_s=time_budget)
    with claimed(out, "this plan", keep_written=True):  # a failed plan is written, then reported
        result = run_navigate(map_dir, out, config, goal=parse_goal(goal), ahead=ahead, yaw_deg=yaw)
    table(f"navigate -> {out}", result.model_dump(exclude_unset=True, exclude={"weights"}))
