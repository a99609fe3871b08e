"""The `egotrav` command line: one verb per stage. Parsing only; each verb calls one stage function."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from egotrav.errors import InputError

app = typer.Typer(no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False,
                  help="Semantic traversability from egocentric walking video, with automatic labels.")
console = Console(stderr=True)


def _table(title: str, numbers: dict) -> None:
    table = Table(title=title, show_header=False)
    for key, value in numbers.items():
        table.add_row(key, str(value))
    Console().print(table)


def _recording(path: Path, times: Path | None, fps: float | None, image_topic: str | None, imu_topic: str | None = None):
    """The Recording the recording flags describe, or one sentence when a flag is out of range."""
    from pydantic import ValidationError

    from egotrav.io.recording import Recording

    try:
        return Recording(path=path, times=times, fps=fps, image_topic=image_topic, imu_topic=imu_topic)
    except ValidationError as error:
        problem = error.errors()[0]
        raise InputError(f"--{str(problem['loc'][0]).replace('_', '-')} {problem['msg'].lower()} "
                         f"(got {problem.get('input')!r})") from None


def _stage_config(profile: str, stage: str, **flags):
    """A stage's config from the profile, with every flag the user gave (not None) taking precedence."""
    from pydantic import ValidationError

    from egotrav.config import load_profile

    base = getattr(load_profile(profile), stage)
    given = {key: value for key, value in flags.items() if value is not None}
    try:
        return type(base).model_validate({**base.model_dump(), **given})
    except ValidationError as error:
        problem = error.errors()[0]
        flag = "--" + str(problem["loc"][0]).replace("_", "-")
        raise InputError(f"{flag} {problem['msg'].lower()} (got {problem.get('input')!r})") from None


@app.command()
def footsteps(
    out: Annotated[Path, typer.Option(help="Output footsteps.jsonl, one JSON object per frame.")],
    frames: Annotated[Optional[Path], typer.Option(help="Video file, image folder or ROS bag (default with --poses: the one it was made from).")] = None,
    poses: Annotated[Optional[Path], typer.Option(help="An `egotrav poses` output folder (trajectory, camera, height, recording).")] = None,
    trajectory: Annotated[Optional[Path], typer.Option(help="Camera trajectory file (instead of --poses).")] = None,
    calib: Annotated[Optional[Path], typer.Option(help="Calibration file (instead of --poses).")] = None,
    trajectory_format: Annotated[str, typer.Option(help="tum | kitti | orbslam3")] = "tum",
    times: Annotated[Optional[Path], typer.Option(help="Timestamps file (KITTI times.txt; image folders).")] = None,
    calib_format: Annotated[Optional[str], typer.Option(help="orbslam3 | opencv | kitti (default: from content).")] = None,
    camera: Annotated[int, typer.Option(help="KITTI camera 0..3 (P0..P3).")] = 0,
    height: Annotated[Optional[float], typer.Option(help="Camera height H above the ground, metres (default: the one --poses measured).")] = None,
    horizon: Annotated[Optional[float], typer.Option(help="Seconds of future trajectory T' (profile: urban 3, field 4.5).")] = None,
    up: Annotated[Optional[str], typer.Option(help="World up direction x,y,z (default z; KITTI -y).")] = None,
    prompts: Annotated[Optional[int], typer.Option(help="Prompts chosen by farthest point sampling.")] = None,
    overlays: Annotated[Optional[Path], typer.Option(help="Folder for one PNG per frame with footsteps drawn.")] = None,
    fps: Annotated[Optional[float], typer.Option(help="Frame rate of an image folder without a times file.")] = None,
    image_topic: Annotated[Optional[str], typer.Option(help="Image topic when --frames is a ROS bag.")] = None,
    accept_failed_checks: Annotated[bool, typer.Option("--accept-failed-checks", help="Use a --poses folder whose self-checks failed.")] = False,
    profile: Annotated[str, typer.Option(help="Config profile name (urban, field) or YAML file.")] = "urban",
) -> None:
    """Project the walker's future footsteps into every frame (paper eq. 1-2)."""
    from egotrav.annotate.footsteps import run_footsteps
    from egotrav.io.trajectory import parse_up

    recording, measured = _inputs(frames, poses, trajectory, calib, trajectory_format, times, calib_format, camera,
                                  fps, image_topic, accept_failed_checks)
    up_vector = parse_up(up) if up else None
    config = _stage_config(profile, "footsteps", height=height if height is not None else measured, horizon=horizon,
                           prompts=prompts, up=tuple(up_vector) if up_vector is not None else None)
    counts = run_footsteps(recording, out, config, overlays=overlays)
    _table(f"footsteps -> {out}", counts)


def _inputs(frames, poses, trajectory, calib, trajectory_format, times, calib_format, camera, fps, image_topic,
            accept_failed_checks):
    """The Recording (frames, clock, trajectory, calibration) of a verb after poses, and the camera height its
    --poses folder measured (None without one)."""
    from egotrav.poses.result import recording_from_poses

    given = None if frames is None else _recording(frames, times, fps, image_topic)
    if poses is not None:
        if trajectory is not None or calib is not None:
            raise InputError("give --poses DIR, or --trajectory FILE with --calib FILE, not both")
        return recording_from_poses(poses, given, accept_failed_checks)
    if given is None:
        raise InputError("pass --frames (a video, image folder or bag), or --poses DIR from egotrav poses")
    if trajectory is None or calib is None:
        raise InputError("pass --poses DIR, or --trajectory FILE with --calib FILE")
    return _with(given, trajectory=trajectory, trajectory_format=trajectory_format, calibration=calib,
                 calibration_format=calib_format, camera=camera), None


def _with(recording, **fields):
    """The recording with more fields set, or one sentence when one is out of range."""
    from pydantic import ValidationError

    try:
        return type(recording).model_validate({**recording.model_dump(), **fields})
    except ValidationError as error:
        problem = error.errors()[0]
        flag = {"calibration_format": "calib-format", "calibration": "calib"}.get(str(problem["loc"][0]),
                                                                                    str(problem["loc"][0]))
        raise InputError(f"--{flag.replace('_', '-')} {problem['msg'].lower()} (got {problem.get('input')!r})") from None


@app.command()
def poses(
    source: Annotated[Path, typer.Argument(metavar="INPUT", help="Video file, image folder or ROS bag.")],
    out: Annotated[Path, typer.Option(help="Folder for trajectory.tum, camera.yaml, points.ply, poses.json, trajectory.png.")],
    calib: Annotated[Optional[Path], typer.Option(help="Calibration file (held fixed); without it the camera is estimated.")] = None,
    calib_format: Annotated[Optional[str], typer.Option(help="orbslam3 | opencv | kitti (default: from content).")] = None,
    camera: Annotated[int, typer.Option(help="KITTI camera 0..3 (P0..P3).")] = 0,
    height: Annotated[Optional[float], typer.Option(help="Camera height above the ground, metres (for --scale height).")] = None,
    keyframes_per_second: Annotated[Optional[float], typer.Option(help="Keyframes per second of video (profile: 5).")] = None,
    scale: Annotated[str, typer.Option(help="auto | height | imu | gps")] = "auto",
    up: Annotated[Optional[str], typer.Option(help="Up direction x,y,z in the reconstruction's own frame (rarely known); default: the recording's gravity, else the camera track and the ground.")] = None,
    times: Annotated[Optional[Path], typer.Option(help="Timestamps file for an image folder.")] = None,
    fps: Annotated[Optional[float], typer.Option(help="Frame rate of an image folder without a times file.")] = None,
    image_topic: Annotated[Optional[str], typer.Option(help="Image topic when INPUT is a ROS bag.")] = None,
    imu_topic: Annotated[Optional[str], typer.Option(help="IMU topic of the bag, for gravity and metric scale.")] = None,
    mapper: Annotated[Optional[str], typer.Option(help="COLMAP mapper: auto | incremental | global (profile: auto).")] = None,
    profile: Annotated[str, typer.Option(help="Config profile name (urban, field) or YAML file.")] = "urban",
) -> None:
    """Metric, gravity-aligned keyframe poses and a camera model from a raw recording (COLMAP, no ORB-SLAM3).

    The result is written even when a self-check fails; the failed checks are then one sentence on stderr,
    the exit status is 2, and footsteps and annotate refuse the folder unless given --accept-failed-checks.
    """
    from egotrav.io.trajectory import parse_up
    from egotrav.poses.pipeline import run_poses

    config = _stage_config(profile, "poses", keyframes_per_second=keyframes_per_second, mapper=mapper)
    recording = _recording(source, times, fps, image_topic, imu_topic)
    report = run_poses(recording, out, config, calib=calib, calib_format=calib_format, camera_index=camera,
                       height=height, scale=scale, up=parse_up(up) if up else None)
    _table(f"poses -> {out}", {
        "registered keyframes": f"{report['registered_keyframes']} of {report['total_keyframes']} ({report['mapper']} mapper)",
        "path length": f"{report['path_length_m']:.2f} m (scale from {report['scale_source']})",
        **{f"  with scale from {k}": f"{v:.2f} m" for k, v in report["path_length_m_by_source"].items()},
        "camera height": f"{report['camera_height_m']:.2f} m",
        "up from": report["gravity_source"],
        "reprojection error": f"{report['reprojection_error_px']:.2f} px",
        "checks": ", ".join(f"{name} {'ok' if c['passed'] else 'FAILED'}" for name, c in report["checks"].items()
                            if c["passed"] is not None),
        "seconds": f"{report['seconds']:.0f}",
    })
    if report["failed_checks"]:
        raise InputError(report["failed_checks"])


@app.command()
def annotate(
    out: Annotated[Path, typer.Option(help="Dataset folder (images/, labels/, manifest.jsonl, config.yaml).")],
    frames: Annotated[Optional[Path], typer.Option(help="Video file, image folder or ROS bag (default with --poses: the one it was made from).")] = None,
    poses: Annotated[Optional[Path], typer.Option(help="An `egotrav poses` output folder (trajectory, camera, height, recording).")] = None,
    trajectory: Annotated[Optional[Path], typer.Option(help="Camera trajectory file (instead of --poses).")] = None,
    calib: Annotated[Optional[Path], typer.Option(help="Calibration file (instead of --poses).")] = None,
    trajectory_format: Annotated[str, typer.Option(help="tum | kitti | orbslam3")] = "tum",
    times: Annotated[Optional[Path], typer.Option(help="Timestamps file (KITTI times.txt; image folders).")] = None,
    calib_format: Annotated[Optional[str], typer.Option(help="orbslam3 | opencv | kitti (default: from content).")] = None,
    camera: Annotated[int, typer.Option(help="KITTI camera 0..3 (P0..P3).")] = 0,
    height: Annotated[Optional[float], typer.Option(help="Camera height, metres (default: the one --poses measured).")] = None,
    up: Annotated[Optional[str], typer.Option(help="World up direction x,y,z.")] = None,
    profile: Annotated[str, typer.Option(help="Config profile name (urban, field) or YAML file.")] = "urban",
    prompt_model: Annotated[Optional[str], typer.Option(help="'classical' (default) or a SAM model id or folder.")] = None,
    semantic_model: Annotated[Optional[str], typer.Option(help="'none' (default) or a Mask2Former/Segformer id or folder.")] = None,
    select: Annotated[str, typer.Option(help="keyframes | all | every:N | list:FILE")] = "keyframes",
    overlays: Annotated[bool, typer.Option(help="Write a picture per sample into overlays/.")] = False,
    backend: Annotated[str, typer.Option(help="local (in this process) | ray (Ray actors, one model copy each)")] = "local",
    workers: Annotated[int, typer.Option(help="Ray actors for --backend ray.")] = 1,
    class_map: Annotated[Optional[str], typer.Option(help="Semantic class map: auto, mapillary, cityscapes, ade20k or a YAML file.")] = None,
    fps: Annotated[Optional[float], typer.Option(help="Frame rate of an image folder without a times file.")] = None,
    image_topic: Annotated[Optional[str], typer.Option(help="Image topic when --frames is a ROS bag.")] = None,
    accept_failed_checks: Annotated[bool, typer.Option("--accept-failed-checks", help="Use a --poses folder whose self-checks failed.")] = False,
) -> None:
    """Label frames automatically: footsteps -> prompts -> mask -> label, resumable, into a dataset folder."""
    from egotrav.annotate.pipeline import run_annotate
    from egotrav.config import load_profile
    from egotrav.io.trajectory import parse_up

    recording, measured = _inputs(frames, poses, trajectory, calib, trajectory_format, times, calib_format, camera,
                                  fps, image_topic, accept_failed_checks)
    up_vector = parse_up(up) if up else None
    resolved = load_profile(profile).model_copy(update={
        "footsteps": _stage_config(profile, "footsteps", height=height if height is not None else measured,
                                   up=tuple(up_vector) if up_vector is not None else None),
        "prompt": _stage_config(profile, "prompt", model=prompt_model),
        "refine": _stage_config(profile, "refine", semantic_model=semantic_model, class_map=class_map),
    })
    summary = run_annotate(recording, out, resolved, select, overlays, backend, workers)
    _table(f"annotate -> {out}", summary)


@app.command()
def prompt(
    image: Annotated[Path, typer.Argument(help="Image file.")],
    points: Annotated[str, typer.Option(help='Positive prompts "u,v;u,v;u,v" in pixels.')],
    out: Annotated[Path, typer.Option(help="Output mask PNG (255 inside, 0 outside).")],
    prompt_model: Annotated[Optional[str], typer.Option(help="'classical' (default) or a SAM model id or folder.")] = None,
    profile: Annotated[str, typer.Option(help="Config profile name (urban, field) or YAML file.")] = "urban",
) -> None:
    """Segment one image from positive point prompts (proposals, area filter, largest contour)."""
    import cv2

    from egotrav.annotate.prompt import load_segmenter, parse_points, segment

    config = _stage_config(profile, "prompt", model=prompt_model)
    picture = cv2.imread(str(image), cv2.IMREAD_COLOR)
    if picture is None:
        raise InputError(f"{image} is not a readable image")
    mask = segment(load_segmenter(config), picture, parse_points(points), config)
    if mask is None:
        raise InputError(f"no proposal covers more than {config.min_area_fraction:.0%} of the image")
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), mask.astype(np.uint8) * 255)
    Console().print(f"mask: {out} ({mask.mean():.1%} of the image)")


@app.command()
def telemetry(
    video: Annotated[Path, typer.Argument(help="GoPro MP4 with its GPMF telemetry track, or a ROS bag.")],
    out: Annotated[Path, typer.Option(help="Folder for imu.csv, gps.csv, frames.csv and the summary.")],
    imu_topic: Annotated[Optional[str], typer.Option(help="IMU topic when VIDEO is a ROS bag.")] = None,
    image_topic: Annotated[Optional[str], typer.Option(help="Image topic for frames.csv when VIDEO is a ROS bag.")] = None,
) -> None:
    """Extract GoPro IMU, gravity, orientation and GPS telemetry, timed on the video clock (or a bag's IMU)."""
    from egotrav.io.rosbag import is_bag
    from egotrav.telemetry import run_bag_telemetry, run_telemetry

    if is_bag(video):
        if imu_topic is None:
            raise InputError(f"{video} is a ROS bag: pass --imu-topic to say which IMU to read")
        summary = run_bag_telemetry(video, out, imu_topic, image_topic)
    else:
        summary = run_telemetry(video, out)
    _table(f"telemetry of {video.name}", summary)


@app.command()
def train(
    datasets: Annotated[list[Path], typer.Argument(metavar="DATASET...", help="Dataset folders from egotrav annotate.")],
    out: Annotated[Path, typer.Option(help="Run folder (checkpoints, metrics.csv, TensorBoard, split).")],
    init: Annotated[Optional[str], typer.Option(help="scratch, or a Segformer id or folder.")] = None,
    epochs: Annotated[Optional[int], typer.Option(help="Epochs (paper: 100).")] = None,
    batch_size: Annotated[Optional[int], typer.Option(help="Global batch size (paper: 48).")] = None,
    lr: Annotated[Optional[float], typer.Option(help="Learning rate (paper: 1e-5).")] = None,
    image_size: Annotated[Optional[int], typer.Option(help="Training crop size and shorter side (paper: 512).")] = None,
    val_fraction: Annotated[Optional[float], typer.Option(help="Validation share (paper: 0.1).")] = None,
    seed: Annotated[Optional[int], typer.Option(help="Seed of split, order, augmentations and weights.")] = None,
    loss: Annotated[Optional[str], typer.Option(help="paper | bce")] = None,
    adaptor: Annotated[Optional[str], typer.Option(help="conv1x1 | unet")] = None,
    backbone: Annotated[Optional[str], typer.Option(help="segformer | sam (the MobileSAM ablation; --init a SAM-format checkpoint).")] = None,
    freeze_backbone: Annotated[Optional[bool], typer.Option("--freeze-backbone", help="Train the adaptor only.")] = None,
    no_augment: Annotated[bool, typer.Option("--no-augment", help="Switch the augmentations off.")] = False,
    time_budget_s: Annotated[Optional[float], typer.Option(help="Stop after the epoch that passes this many seconds.")] = None,
    resume: Annotated[bool, typer.Option(help="Continue from the run's last checkpoint, same data order.")] = False,
    profile: Annotated[str, typer.Option(help="Config profile name (urban, field) or YAML file.")] = "urban",
) -> None:
    """Fine-tune the traversability estimator on automatically labelled datasets (torchrun for many processes)."""
    from egotrav.train.loop import train as run_training

    config = _stage_config(profile, "train", init=init, epochs=epochs, batch_size=batch_size, lr=lr,
                           image_size=image_size, val_fraction=val_fraction, seed=seed, loss=loss, adaptor=adaptor,
                           backbone=backbone, freeze_backbone=freeze_backbone, augment=False if no_augment else None,
                           time_budget_s=time_budget_s)
    _table(f"train -> {out}", run_training(datasets, out, config, resume))


@app.command()
def predict(
    model: Annotated[Path, typer.Argument(metavar="RUN_OR_ONNX", help="Training run, model folder or ONNX file.")],
    source: Annotated[Path, typer.Argument(metavar="IMAGES_OR_VIDEO", help="Image folder or video file.")],
    out: Annotated[Path, typer.Option(help="Folder for traversability PNGs (255 x p) and overlays/.")],
) -> None:
    """Per-pixel traversability for every image or frame, as PNGs and colour overlays."""
    from egotrav.deploy.predict import run_predict

    _table(f"predict -> {out}", run_predict(model, source, out))


@app.command()
def export(
    run: Annotated[Path, typer.Argument(help="Training run or model folder.")],
    out: Annotated[Path, typer.Option(help="Output .onnx file.")],
    int8: Annotated[bool, typer.Option(help="Quantise the weights to int8 (ONNX Runtime dynamic quantisation).")] = False,
) -> None:
    """Export the estimator to ONNX with dynamic height and width."""
    from egotrav.deploy.export import export_onnx

    Console().print(f"onnx: {export_onnx(run, out, int8)}")


labels_app = typer.Typer(no_args_is_help=True, help="Human label sets: conversion to the binary evaluation format.")
app.add_typer(labels_app, name="labels")


@labels_app.command("convert")
def labels_convert(
    source: Annotated[Path, typer.Argument(metavar="SRC", help="Folder with images/ and class-index labels/.")],
    destination: Annotated[Path, typer.Argument(metavar="DST", help="Output labelled set (binary labels, 128 = ignore).")],
    classes: Annotated[str, typer.Option(help="Class map: camvid, rellis, or a YAML file (traversable, ignore).")],
) -> None:
    """Convert class-index labels (CamVid, RELLIS, Cityscapes...) to traversable / non-traversable / ignore."""
    from egotrav.evaluate.labels import convert_labels

    _table(f"labels -> {destination}", convert_labels(source, destination, classes))


@app.command()
def evaluate(
    data: Annotated[Path, typer.Option(help="Labelled set: images/ and labels/ (0, 255, 128 = ignore).")],
    out: Annotated[Path, typer.Option(help="Report folder: metrics.json, per_image.csv, report.md, pictures/.")],
    model: Annotated[Optional[Path], typer.Argument(help="Training run, model folder, ONNX file, or 'heuristic'.")] = None,
    predictions: Annotated[Optional[Path], typer.Option(help="Folder of prediction PNGs from egotrav predict.")] = None,
    threshold: Annotated[float, typer.Option(help="Traversable at or above this prediction.")] = 0.5,
    group_by: Annotated[Optional[Path], typer.Option(help="File of 'stem group' lines, e.g. same / different viewpoint.")] = None,
    semantic_model: Annotated[Optional[str], typer.Option(help="For MODEL 'heuristic': a Segformer or Mask2Former id or folder.")] = None,
    values: Annotated[str, typer.Option(help="For MODEL 'heuristic': value table ade20k, mapillary or a YAML file.")] = "ade20k",
) -> None:
    """Score an estimator (or the `heuristic` baseline) or saved predictions against human labels, with a report."""
    from egotrav.evaluate.report import evaluate as run_evaluation

    summary = run_evaluation(data, out, model, predictions, threshold, group_by, semantic_model, values)
    _table(f"evaluate -> {out}", {k: v for k, v in summary.items() if k != "groups"})


@app.command("map")
def map_command(
    rgbd: Annotated[Path, typer.Option(help="Folder with rgb/ and depth/ images of the same names.")],
    calib: Annotated[Path, typer.Option(help="Calibration file (ORB-SLAM3, OpenCV, KITTI, 'fx fy cx cy', ORFD cam_K).")],
    out: Annotated[Path, typer.Option(help="Map folder: map.npz, one PNG per layer, map.png, map.json.")],
    poses: Annotated[Optional[Path], typer.Option(help="Camera poses, one per frame in name order (needed for several frames).")] = None,
    poses_format: Annotated[str, typer.Option(help="tum | orbslam3 | kitti")] = "tum",
    model: Annotated[Optional[Path], typer.Option(help="Estimator (training run, model folder or ONNX) for the semantic layer.")] = None,
    traversability: Annotated[Optional[Path], typer.Option(help="Folder of per-pixel traversability PNGs (255 x p), same names.")] = None,
    depth_scale: Annotated[float, typer.Option(help="Depth PNG units per metre: 1000 millimetres, 256 KITTI and ORFD.")] = 1000.0,
    size: Annotated[Optional[float], typer.Option(help="Map side, metres (profile: 10).")] = None,
    resolution: Annotated[Optional[float], typer.Option(help="Cell side, metres (profile: 0.025).")] = None,
    up: Annotated[Optional[str], typer.Option(help="Up in the first camera's frame: x,y,z, or 'ground' for the ground plane in its depth (default 0,-1,0: level).")] = None,
    calib_format: Annotated[Optional[str], typer.Option(help="Calibration format (default: from content).")] = None,
    profile: Annotated[str, typer.Option(help="Config profile name (urban, field) or YAML file.")] = "urban",
) -> None:
    """Integrate RGB-D frames into a 2.5D grid map with geometric and semantic traversability layers."""
    from egotrav.deploy.navigate import run_map
    from egotrav.io.trajectory import parse_up

    config = _stage_config(profile, "map", size=size, resolution=resolution)
    summary = run_map(rgbd, calib, out, config, poses, model, traversability, depth_scale,
                      up if up == "ground" else (parse_up(up) if up else None), calib_format, poses_format)
    _table(f"map -> {out}", {k: v for k, v in summary.items() if k != "layers"})


@app.command()
def navigate(
    map_dir: Annotated[Path, typer.Option("--map", help="Map folder written by egotrav map.")],
    out: Annotated[Path, typer.Option(help="Folder for path.csv, plan.json, plan.png.")],
    goal: Annotated[Optional[str], typer.Option(help="Goal x,y in metres, map frame.")] = None,
    ahead: Annotated[Optional[float], typer.Option(help="Goal this many metres ahead of the robot (profile: 4).")] = None,
    yaw: Annotated[float, typer.Option(help="Direction of the --ahead goal, degrees left of the robot's heading.")] = 0.0,
    time_budget: Annotated[Optional[float], typer.Option(help="Seconds for RRT* (profile: 0.5).")] = None,
    profile: Annotated[str, typer.Option(help="Config profile name (urban, field) or YAML file.")] = "urban",
) -> None:
    """Plan a path on a map with RRT*: path length, geometric and semantic traversability in one cost."""
    from egotrav.deploy.navigate import run_navigate

    goal_xy = None
    if goal is not None:
        try:
            goal_xy = tuple(float(v) for v in goal.split(","))
        except ValueError:
            goal_xy = ()
        if len(goal_xy) != 2:
            raise InputError(f"--goal takes x,y in metres, got {goal!r}")
    config = _stage_config(profile, "plan", time_budget_s=time_budget)
    result = run_navigate(map_dir, out, config, goal_xy, ahead, yaw)
    _table(f"navigate -> {out}", {k: v for k, v in result.items() if k != "weights"})


@app.command()
def benchmark(
    config: Annotated[Path, typer.Option(help="Benchmark YAML: dataset, labelled set, rows, training, models.")],
    out: Annotated[Path, typer.Option(help="Folder for table.md, table.json and rows/<row>/ (runs, scores).")],
    quick: Annotated[bool, typer.Option(help="CI-sized: 8 s of training per row at 96 px, tiny random heuristic models.")] = False,
    init: Annotated[Optional[str], typer.Option(help="Pretrained Segformer (id or folder) for the trained rows.")] = None,
    semantic_model: Annotated[Optional[list[str]], typer.Option(help="Segformer (ADE20K) and/or Mask2Former (Mapillary) for the heuristic rows; repeatable.")] = None,
    fresh: Annotated[bool, typer.Option(help="Rerun rows already done (by default a rerun resumes).")] = False,
) -> None:
    """The paper's Table I: ours, point labels, autoencoder, heuristics and ablations on one dataset."""
    from egotrav.experiments.benchmark import load_benchmark_config, run_benchmark, semantic_overrides

    settings = load_benchmark_config(config)
    updates = {"init": init} if init else {}
    settings = settings.model_copy(update={**updates, **semantic_overrides(semantic_model or [])})
    table = run_benchmark(settings, out, quick, fresh)
    Console().print((out / "table.md").read_text())
    Console().print(f"table: {out / 'table.md'} ({len(table['rows'])} rows)")


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="Folder for every output, report.html and report.md.")] = Path("out/demo"),
    data: Annotated[Optional[Path], typer.Option(help="Bundled sample data folder (default: the repository's data/).")] = None,
    budget_minutes: Annotated[float, typer.Option(help="Minutes of training from scratch.")] = 2.0,
    fresh: Annotated[bool, typer.Option(help="Start over instead of reusing the stages a previous run finished.")] = False,
) -> None:
    """Run egotrav end to end on the bundled samples and write report.html (and report.md)."""
    from egotrav.demo import run_demo

    report = run_demo(out, data, budget_minutes, fresh)
    Console().print(f"report: {report}")


def main() -> None:
    """Entry point: bad input ends with one sentence on stderr and exit status 2, never a traceback.

    Typer reports usage errors itself; egotrav's own InputError and unreadable files are caught here.
    """
    try:
        app()
    except InputError as error:
        _say(str(error))
        sys.exit(2)
    except OSError as error:
        _say(f"{error.strerror or error}: {error.filename or ''}")
        sys.exit(2)


def _say(sentence: str) -> None:
    """One error sentence on stderr, printed literally (a path like a[/x] is not markup)."""
    from rich.text import Text

    console.print(Text.assemble(("egotrav: ", "bold red"), sentence), highlight=False, soft_wrap=True)


if __name__ == "__main__":
    main()
