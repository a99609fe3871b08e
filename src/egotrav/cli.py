"""The `egotrav` command line: one verb per stage. Parsing, one call of the stage's entry point, and printing;
the rules live with the stages. The options every verb shares and the handling of bad input are in
egotrav.cli_shared, the verbs a robot runs (predict, export, map, navigate) in egotrav.cli_robot.

The same thing has the same name in every verb: the recording a verb reads is its first argument
(RECORDING: a video, an image folder or a ROS bag, with --times / --fps / --image-topic), a poses folder
is --poses DIR, a trajectory file --trajectory FILE, a calibration --calib FILE, a time budget
--time-budget SECONDS, pictures --overlays. Older spellings still work as hidden aliases. A flag whose
default comes from the profile shows the shipped urban profile's value in --help, and its help text is
the config field's own description.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from egotrav import __version__, cli_robot
from egotrav.cli_shared import (
    AcceptFailed,
    Calib,
    CalibFormat,
    CameraIndex,
    FootstepHeight,
    Fps,
    Frames,
    ImageTopic,
    ImuTopic,
    PosesDir,
    Profile,
    RecordingArg,
    Times,
    Trajectory,
    TrajectoryFormat,
    described,
    make_recording,
    one_of,
    overlays_folder,
    posed_recording,
    run,
    stage_config,
    table,
    up_vector,
    validated,
)
from egotrav.errors import Failed, InputError
from egotrav.io.lock import claimed

app = typer.Typer(no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False,
                  help="Semantic traversability from egocentric walking video, with automatic labels.")


def _version(show: bool) -> None:
    if show:
        Console().print(f"egotrav {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                                help="Print the version and exit.")] = False) -> None:
    """Semantic traversability from egocentric walking video, with automatic labels."""


@app.command()
def footsteps(
    out: Annotated[Path, typer.Option(help="Output footsteps.jsonl, one JSON object per frame.")],
    recording: RecordingArg = None,
    poses: PosesDir = None,
    trajectory: Trajectory = None,
    calib: Calib = None,
    trajectory_format: TrajectoryFormat = "tum",
    times: Times = None,
    calib_format: CalibFormat = None,
    camera: CameraIndex = 0,
    height: FootstepHeight = None,
    horizon: Annotated[Optional[float], typer.Option(help=described("FootstepsConfig", "horizon", "footsteps"))] = None,
    up: Annotated[Optional[str], typer.Option(help="World up direction x,y,z (default: the recording's gravity, else z; KITTI -y).")] = None,
    prompts: Annotated[Optional[int], typer.Option(help=described("FootstepsConfig", "prompts", "footsteps"))] = None,
    overlays: Annotated[bool, typer.Option("--overlays", help="Write one picture per frame into OUT's folder, <OUT name>_overlays/.")] = False,
    overlays_dir: Annotated[Optional[Path], typer.Option(help="Write the pictures into this folder instead.")] = None,
    fps: Fps = None,
    image_topic: ImageTopic = None,
    accept_failed_checks: AcceptFailed = False,
    profile: Profile = "urban",
    frames: Frames = None,
) -> None:
    """Project the walker's future footsteps into every frame (paper eq. 1-2)."""
    from egotrav.annotate.footsteps import run_footsteps

    config = stage_config(profile, "footsteps", horizon=horizon, prompts=prompts, up=up_vector(up))
    posed = posed_recording(one_of("RECORDING", recording, frames, "--frames"), poses, trajectory, calib,
                            trajectory_format, times, calib_format, camera, fps, image_topic, height, config.up,
                            accept_failed_checks)
    pictures = overlays_folder(overlays, overlays_dir, out.with_name(f"{out.stem}_overlays"))
    table(f"footsteps -> {out}", run_footsteps(posed, out, config, overlays=pictures))


@app.command()
def poses(
    recording: Annotated[list[Path], typer.Argument(metavar="RECORDING", help="Video file, image folder or ROS bag, or a "
                                                    "GoPro recording's chapter files (one chapter finds the others).")],
    out: Annotated[Path, typer.Option(help="Folder for trajectory.tum, camera.yaml, points.ply, poses.json, trajectory.png.")],
    calib: Annotated[Optional[Path], typer.Option(help="Calibration file (held fixed); without it the camera is estimated.")] = None,
    calib_format: CalibFormat = None,
    camera: CameraIndex = 0,
    height: Annotated[Optional[float], typer.Option(help="Camera height above the ground, metres (for --scale height).")] = None,
    keyframes_per_second: Annotated[Optional[float], typer.Option(help=described("PosesConfig", "keyframes_per_second", "poses"))] = None,
    scale: Annotated[str, typer.Option(help="auto (imu, then gps, then height) | height | imu | gps")] = "auto",
    up: Annotated[Optional[str], typer.Option(help="Up direction x,y,z in the reconstruction's own frame (rarely known); default: the recording's gravity, else the camera track and the ground.")] = None,
    times: Times = None,
    fps: Fps = None,
    image_topic: ImageTopic = None,
    imu_topic: ImuTopic = None,
    mapper: Annotated[Optional[str], typer.Option(help="COLMAP mapper: auto | incremental | global [profile default: auto].")] = None,
    profile: Profile = "urban",
    backend: Annotated[str, typer.Option(help="local | ray (the chunks of a recording longer than poses.chunk_seconds as Ray tasks, one CPU each)")] = "local",
    ray_address: Annotated[Optional[str], typer.Option(help="Address of a running Ray cluster for --backend ray (its machines must see --out); default: a local Ray.")] = None,
) -> None:
    """Metric, gravity-aligned keyframe poses and a camera model from a raw recording (COLMAP, no ORB-SLAM3).

    The result is written even when a self-check fails; the failed checks are then one sentence on stderr,
    the exit status is 2, and footsteps and annotate refuse the folder unless given --accept-failed-checks.
    """
    from egotrav.poses.pipeline import run_poses

    config = stage_config(profile, "poses", keyframes_per_second=keyframes_per_second, mapper=mapper)
    with claimed(out, "these poses"):
        report = run_poses(make_recording(recording, times, fps, image_topic, imu_topic), out, config, calib=calib,
                           calib_format=calib_format, camera_index=camera, height=height, scale=scale,
                           up=up_vector(up), backend=backend, ray_address=ray_address)
    table(f"poses -> {out}", report.summary())
    if report.failed_checks:
        raise InputError(report.failed_checks)


@app.command()
def annotate(
    out: Annotated[Path, typer.Option(help="Dataset folder (images/, labels/, manifest.jsonl, config.yaml).")],
    recording: RecordingArg = None,
    poses: PosesDir = None,
    trajectory: Trajectory = None,
    calib: Calib = None,
    trajectory_format: TrajectoryFormat = "tum",
    times: Times = None,
    calib_format: CalibFormat = None,
    camera: CameraIndex = 0,
    height: FootstepHeight = None,
    up: Annotated[Optional[str], typer.Option(help="World up direction x,y,z.")] = None,
    profile: Profile = "urban",
    prompt_model: Annotated[Optional[str], typer.Option(help=described("PromptConfig", "model", "prompt"))] = None,
    semantic_model: Annotated[Optional[str], typer.Option(help=described("RefineConfig", "semantic_model", "refine"))] = None,
    select: Annotated[str, typer.Option(help="keyframes (the trajectory's, as in the paper) | all | every:N | list:FILE")] = "keyframes",
    overlays: Annotated[bool, typer.Option("--overlays", help="Write a picture per sample into DATASET/overlays/.")] = False,
    overlays_dir: Annotated[Optional[Path], typer.Option(help="Write the pictures into this folder instead.")] = None,
    backend: Annotated[str, typer.Option(help="local (in this process) | ray (Ray actors, one model copy each)")] = "local",
    workers: Annotated[int, typer.Option(help="Ray actors for --backend ray.")] = 1,
    class_map: Annotated[Optional[str], typer.Option(help=described("RefineConfig", "class_map", "refine"))] = None,
    fps: Fps = None,
    image_topic: ImageTopic = None,
    accept_failed_checks: AcceptFailed = False,
    fresh: Annotated[bool, typer.Option("--fresh", help="Start the dataset over (its files are replaced) instead of resuming it.")] = False,
    frames: Frames = None,
    points: Annotated[Optional[Path], typer.Option(metavar="PLY", help="3D points in the trajectory's world (PLY), "
                                                   "for hidden footsteps and off-ground pixels; with --poses DIR "
                                                   "its points.ply is used.")] = None,
    depth: Annotated[Optional[Path], typer.Option(metavar="DIR", help="Depth images aligned with the frames, one per "
                                                  "frame in name order (an RGB-D recording), for hidden footsteps.")] = None,
    recording_name: Annotated[Optional[str], typer.Option(help="The dataset's `recording` column (default: the "
                                                          "recording's name, GX0042 for a GoPro's chapters).")] = None,
) -> None:
    """Label frames automatically: footsteps -> prompts -> mask -> label, resumable, into a dataset folder."""
    from egotrav.annotate.pipeline import run_annotate
    from egotrav.config import load_profile

    resolved = load_profile(profile).model_copy(update={
        "footsteps": stage_config(profile, "footsteps", up=up_vector(up)),
        "prompt": stage_config(profile, "prompt", model=prompt_model),
        "refine": stage_config(profile, "refine", semantic_model=semantic_model, class_map=class_map),
    })
    posed = posed_recording(one_of("RECORDING", recording, frames, "--frames"), poses, trajectory, calib,
                            trajectory_format, times, calib_format, camera, fps, image_topic, height,
                            resolved.footsteps.up, accept_failed_checks, points=points, depth=depth)
    summary = run_annotate(posed, out, resolved, select=select, overlays=overlays_folder(overlays, overlays_dir,
                                                                                           out / "overlays"),
                           backend=backend, workers=workers, fresh=fresh, recording_name=recording_name)
    table(f"annotate -> {out}", summary)


@app.command()
def campaign(
    plan: Annotated[Path, typer.Argument(metavar="PLAN", help="A folder of recordings (videos, image folders, bags), or a "
                                         "YAML file: recordings: [{path: walks/a.mp4, height: 1.45}, ...], whose keys "
                                         "are the flags of poses and annotate without their dashes.")],
    out: Annotated[Path, typer.Option(help="Campaign folder: poses/NAME/, datasets/NAME/, campaign.json, "
                                      "report.html.")],
    backend: Annotated[str, typer.Option(help="local | ray (poses as Ray tasks, annotation on Ray actors, "
                                         "one driver)")] = "local",
    ray_address: Annotated[Optional[str], typer.Option(help="Address of a running Ray cluster for --backend ray "
                                                       "(its machines must see --out); default: a local Ray.")] = None,
) -> None:
    """Poses then labels for every recording of PLAN, resumable; exit 1 names each recording left out and why."""
    from egotrav.campaign.report import left_out_sentence
    from egotrav.campaign.run import run_campaign

    result = run_campaign(plan, out, backend=backend, ray_address=ray_address)
    table(f"campaign -> {out}", {k: v for k, v in result["totals"].items() if k != "labels_skipped"})
    if left_out_sentence(result):
        raise Failed(left_out_sentence(result))


@app.command()
def prompt(
    image: Annotated[Path, typer.Argument(help="Image file.")],
    points: Annotated[str, typer.Option(help='Positive prompts "u,v;u,v;u,v" in pixels.')],
    out: Annotated[Path, typer.Option(help="Output mask PNG (255 inside, 0 outside).")],
    prompt_model: Annotated[Optional[str], typer.Option(help=described("PromptConfig", "model", "prompt"))] = None,
    profile: Profile = "urban",
) -> None:
    """Segment one image from positive point prompts (proposals, area filter, largest contour)."""
    from egotrav.annotate.prompt import run_prompt

    config = stage_config(profile, "prompt", model=prompt_model)
    with claimed(out, f"prompt {out.name}", file=True):
        covered = run_prompt(image, points, out, config)
    Console().print(f"mask: {out} ({covered:.1%} of the image)")


@app.command()
def telemetry(
    recording: Annotated[Path, typer.Argument(metavar="RECORDING", help="GoPro MP4 with its GPMF telemetry track, or a ROS bag.")],
    out: Annotated[Path, typer.Option(help="Folder for imu.csv, gps.csv, frames.csv and the summary.")],
    imu_topic: ImuTopic = None,
    image_topic: Annotated[Optional[str], typer.Option(help="Image topic for frames.csv when RECORDING is a ROS bag.")] = None,
) -> None:
    """Extract GoPro IMU, gravity, orientation and GPS telemetry, timed on the video clock (or a bag's IMU)."""
    from egotrav.telemetry import run_telemetry

    with claimed(out, "this telemetry"):
        summary = run_telemetry(recording, out, imu_topic, image_topic)
    table(f"telemetry of {recording.name}", summary)


@app.command()
def train(
    datasets: Annotated[list[Path], typer.Argument(metavar="DATASET...", help="Dataset folders from egotrav annotate, "
                                                   "or a campaign folder (its labelled recordings' datasets).")],
    out: Annotated[Path, typer.Option(help="Run folder (checkpoints, metrics.csv, TensorBoard, split).")],
    init: Annotated[Optional[str], typer.Option(help=described("TrainConfig", "init", "train"))] = None,
    epochs: Annotated[Optional[int], typer.Option(help=described("TrainConfig", "epochs", "train"))] = None,
    steps: Annotated[Optional[int], typer.Option(help=described("TrainConfig", "steps", "train"))] = None,
    batch_size: Annotated[Optional[int], typer.Option(help=described("TrainConfig", "batch_size", "train"))] = None,
    lr: Annotated[Optional[float], typer.Option(help=described("TrainConfig", "lr", "train"))] = None,
    image_size: Annotated[Optional[int], typer.Option(help=described("TrainConfig", "image_size", "train"))] = None,
    decoder_width: Annotated[Optional[int], typer.Option(help=described("TrainConfig", "decoder_width", "train"))] = None,
    teacher: Annotated[Optional[str], typer.Option(metavar="RUN", help=described("TrainConfig", "teacher", "train"))] = None,
    val_fraction: Annotated[Optional[float], typer.Option(help=described("TrainConfig", "val_fraction", "train"))] = None,
    val_recordings: Annotated[Optional[int], typer.Option(help=described("TrainConfig", "val_recordings", "train"))] = None,
    seed: Annotated[Optional[int], typer.Option(help=described("TrainConfig", "seed", "train"))] = None,
    loss: Annotated[Optional[str], typer.Option(help="bce | paper. " + described("TrainConfig", "loss", "train"))] = None,
    adaptor: Annotated[Optional[str], typer.Option(help=described("TrainConfig", "adaptor", "train"))] = None,
    backbone: Annotated[Optional[str], typer.Option(help=described("TrainConfig", "backbone", "train"))] = None,
    freeze_backbone: Annotated[Optional[bool], typer.Option("--freeze-backbone", help=described("TrainConfig", "freeze_backbone"))] = None,
    no_augment: Annotated[bool, typer.Option("--no-augment", help="Switch the augmentations off.")] = False,
    time_budget: Annotated[Optional[float], typer.Option(help=described("TrainConfig", "time_budget_s", "train"))] = None,
    min_confidence: Annotated[Optional[float], typer.Option(help=described("TrainConfig", "min_confidence", "train"))] = None,
    weight_by_confidence: Annotated[Optional[bool], typer.Option("--weight-by-confidence", help=described("TrainConfig", "weight_by_confidence"))] = None,
    resume: Annotated[bool, typer.Option(help="Continue from the run's last checkpoint, same data order and "
                                              "the run's own settings.")] = False,
    fresh: Annotated[bool, typer.Option("--fresh", help="Replace a run already in --out instead of refusing.")] = False,
    profile: Profile = "urban",
    time_budget_s: Annotated[Optional[float], typer.Option("--time-budget-s", hidden=True)] = None,
) -> None:
    """Fine-tune the traversability estimator on automatically labelled datasets (torchrun for many processes)."""
    from egotrav.train.loop import run_train, saved_config

    config = stage_config(profile, "train", base=saved_config(out) if resume else None, init=init, epochs=epochs, steps=steps, batch_size=batch_size, lr=lr,
                           image_size=image_size, decoder_width=decoder_width, teacher=teacher,
                           val_fraction=val_fraction, seed=seed, loss=loss, adaptor=adaptor,
                           backbone=backbone, freeze_backbone=freeze_backbone, augment=False if no_augment else None,
                           time_budget_s=one_of("--time-budget", time_budget, time_budget_s, "--time-budget-s"),
                           min_confidence=min_confidence, weight_by_confidence=weight_by_confidence,
                           val_recordings=val_recordings)
    table(f"train -> {out}", run_train(datasets, out, config, resume=resume, fresh=fresh))


labels_app = typer.Typer(no_args_is_help=True, help="Human label sets: conversion to the binary evaluation format.")
app.add_typer(labels_app, name="labels")


@labels_app.command("convert")
def labels_convert(
    source: Annotated[Path, typer.Argument(metavar="SRC", help="Folder with images/ and class-index labels/.")],
    destination: Annotated[Path, typer.Argument(metavar="DST", help="Output labelled set (binary labels, 128 = ignore).")],
    classes: Annotated[str, typer.Option(help="Class map: camvid, rellis, or a YAML file (traversable, ignore).")],
) -> None:
    """Convert class-index labels (CamVid, RELLIS, Cityscapes...) to traversable / non-traversable / ignore."""
    from egotrav.evaluate.labels import run_labels_convert

    with claimed(destination, "these labels"):
        summary = run_labels_convert(source, destination, classes)
    table(f"labels -> {destination}", summary)


@app.command()
def evaluate(
    data: Annotated[Path, typer.Option(help="Labelled set: images/ and labels/ (0, 255, 128 = ignore).")],
    out: Annotated[Path, typer.Option(help="Report folder: metrics.json, per_image.csv, report.md, pictures/.")],
    model: Annotated[Optional[Path], typer.Argument(help="Training run, model folder, ONNX file, or 'heuristic'.")] = None,
    predictions: Annotated[Optional[Path], typer.Option(help="Folder of prediction PNGs from egotrav predict.")] = None,
    threshold: Annotated[Optional[float], typer.Option(help=described("EvaluateConfig", "threshold", "evaluate"))] = None,
    group_by: Annotated[Optional[Path], typer.Option(help="File of 'stem group' lines, e.g. same / different viewpoint.")] = None,
    semantic_model: Annotated[Optional[str], typer.Option(help="For MODEL 'heuristic': a Segformer or Mask2Former id or folder.")] = None,
    values: Annotated[str, typer.Option(help="For MODEL 'heuristic': value table ade20k, mapillary or a YAML file.")] = "ade20k",
    profile: Profile = "urban",
) -> None:
    """Score an estimator (or the `heuristic` baseline) or saved predictions against human labels, with a report."""
    from egotrav.evaluate.report import run_evaluate

    config = stage_config(profile, "evaluate", threshold=threshold)
    with claimed(out, "this evaluation"):
        summary = run_evaluate(data, out, model=model, predictions=predictions, threshold=config.threshold,
                                 group_by=group_by, semantic_model=semantic_model, values=values)
    table(f"evaluate -> {out}", {k: v for k, v in summary.items() if k != "groups"})


for verb, name in ((cli_robot.predict, None), (cli_robot.export, None), (cli_robot.map_command, "map"),
                   (cli_robot.navigate, None)):
    app.command(name)(verb)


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
    from egotrav.experiments.paper_table import load_benchmark_config, run_benchmark, semantic_overrides

    settings = load_benchmark_config(config)
    updates = {"init": init} if init else {}
    settings = settings.model_copy(update={**updates, **semantic_overrides(semantic_model or [])})
    table = run_benchmark(settings, out, quick=quick, fresh=fresh)
    Console().print((out / "table.md").read_text())
    Console().print(f"table: {out / 'table.md'} ({len(table['rows'])} rows)")


@app.command()
def review(
    dataset: Annotated[Path, typer.Argument(metavar="DATASET", help="Dataset folder from egotrav annotate.")],
    port: Annotated[int, typer.Option(min=0, max=65535, help="Port on 127.0.0.1 (the page is not served to other machines).")] = 8000,
    open_browser: Annotated[bool, typer.Option("--open", help="Open the page in a browser.")] = False,
) -> None:
    """Keep or reject each sample in a local web page (keyboard: arrows, r, k); train leaves rejected ones out."""
    from egotrav.review import run_review

    run_review(dataset, port=port, open_browser=open_browser)


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="Folder for every output, report.html and report.md.")] = Path("out/demo"),
    data: Annotated[Optional[Path], typer.Option(help="Bundled sample data folder (default: the repository's data/).")] = None,
    steps: Annotated[Optional[int], typer.Option(help="Optimiser steps of training from scratch (default "
                                                 f"{_demo_steps()}: the same model on every machine).")] = None,
    time_budget: Annotated[Optional[float], typer.Option(help="A cap, in seconds, on training (default: none); a "
                                                         "cap that cuts training short makes a model of this "
                                                         "machine's speed, and the report says so.")] = None,
    fresh: Annotated[bool, typer.Option(help="Start over instead of reusing the stages a previous run finished.")] = False,
    budget_minutes: Annotated[Optional[float], typer.Option("--budget-minutes", hidden=True)] = None,
) -> None:
    """Run egotrav end to end on the bundled samples and write report.html (and report.md)."""
    from egotrav.config import DemoConfig
    from egotrav.demo import run_demo

    defaults = DemoConfig()
    seconds = 60 * budget_minutes if budget_minutes is not None else time_budget
    given = {key: value for key, value in (("steps", steps), ("time_budget_s", seconds)) if value is not None}
    training = validated(type(defaults.train), {**defaults.train.model_dump(), **given},
                          {"time_budget_s": "time_budget"})
    with claimed(out, "this demo", keep_written=True):  # a rerun reuses the stages a refused run finished
        result = run_demo(out, data, fresh=fresh, config=defaults.model_copy(update={"train": training}))
    for note in result.notes:
        Console().print(f"note: {note}")
    Console().print(f"report: {result.page}")


def _demo_steps() -> int | None:
    from egotrav.config import DemoConfig

    return DemoConfig().train.steps


def main() -> None:
    """Entry point (see egotrav.cli_shared.run)."""
    run(app)


if __name__ == "__main__":
    main()
