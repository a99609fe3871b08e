"""The `egotrav` command line: one verb per stage. Parsing, one call of the stage's entry point, and printing;
the rules live with the stages. Every flag is declared in egotrav.cli_options, what the verbs share (the
handling of bad input included) in egotrav.cli_shared, the verbs a robot runs (predict, export, map,
navigate) in egotrav.cli_robot, the verbs that score estimators (labels convert, evaluate,
benchmark) in egotrav.cli_evaluate.

The same thing has the same name in every verb: the recording a verb reads is its first argument
(RECORDING: a video, an image folder or a ROS bag, with --times / --fps / --image-topic), a poses folder
is --poses DIR, a trajectory file --trajectory FILE, a calibration --calib FILE, a time budget
--time-budget SECONDS, pictures --overlays. Older spellings still work as hidden aliases. A flag whose
default comes from the profile shows the shipped urban profile's value in --help, and its help text is
the config field's own description.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from egotrav import __version__, cli_evaluate, cli_robot
from egotrav import cli_options as opt
from egotrav.cli_shared import (
    PosedFlags,
    annotate_profile,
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

app = typer.Typer(
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    help="Semantic traversability from egocentric walking video, with automatic labels.",
)


def _version(show: bool) -> None:
    if show:
        Console().print(f"egotrav {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """Semantic traversability from egocentric walking video, with automatic labels."""


@app.command()
def footsteps(
    ctx: typer.Context,
    out: opt.FootstepsOut,
    recording: opt.RecordingArg = None,
    poses: opt.PosesDir = None,
    trajectory: opt.Trajectory = None,
    calib: opt.Calib = None,
    trajectory_format: opt.TrajectoryFormat = "tum",
    times: opt.Times = None,
    calib_format: opt.CalibFormat = None,
    camera: opt.CameraIndex = 0,
    height: opt.FootstepHeight = None,
    horizon: opt.Horizon = None,
    up: opt.FootstepsUp = None,
    prompts: opt.Prompts = None,
    overlays: opt.FootstepsOverlays = False,
    overlays_dir: opt.OverlaysDir = None,
    fps: opt.Fps = None,
    image_topic: opt.ImageTopic = None,
    accept_failed_checks: opt.AcceptFailed = False,
    profile: opt.Profile = "urban",
    frames: opt.Frames = None,
) -> None:
    """Project the walker's future footsteps into every frame (paper eq. 1-2)."""
    from egotrav.annotate.footsteps import run_footsteps

    config = stage_config(profile, "footsteps", horizon=horizon, prompts=prompts, up=up_vector(up))
    source = one_of("RECORDING", recording, frames, "--frames")
    posed = posed_recording(source, PosedFlags.of(ctx.params), config.up)
    pictures = overlays_folder(overlays, overlays_dir, out.with_name(f"{out.stem}_overlays"))
    table(f"footsteps -> {out}", run_footsteps(posed, out, config, overlays=pictures))


@app.command()
def poses(
    recording: opt.PosesRecording,
    out: opt.PosesOut,
    calib: opt.PosesCalib = None,
    calib_format: opt.CalibFormat = None,
    camera: opt.CameraIndex = 0,
    height: opt.PosesHeight = None,
    keyframes_per_second: opt.KeyframesPerSecond = None,
    scale: opt.Scale = "auto",
    up: opt.PosesUp = None,
    times: opt.Times = None,
    fps: opt.Fps = None,
    image_topic: opt.ImageTopic = None,
    imu_topic: opt.ImuTopic = None,
    mapper: opt.Mapper = None,
    profile: opt.Profile = "urban",
    backend: opt.PosesBackend = "local",
    ray_address: opt.RayAddress = None,
) -> None:
    """Metric, gravity-aligned keyframe poses and a camera model from a raw recording (COLMAP, no ORB-SLAM3).

    The result is written even when a self-check fails; the failed checks are then one sentence on stderr,
    the exit status is 2, and footsteps and annotate refuse the folder unless given --accept-failed-checks.
    """
    from egotrav.poses.pipeline import run_poses

    config = stage_config(profile, "poses", keyframes_per_second=keyframes_per_second, mapper=mapper)
    with claimed(out, "these poses"):
        given = make_recording(recording, times, fps, image_topic, imu_topic)
        report = run_poses(
            given,
            out,
            config,
            calib=calib,
            calib_format=calib_format,
            camera_index=camera,
            height=height,
            scale=scale,
            up=up_vector(up),
            backend=backend,
            ray_address=ray_address,
        )
    table(f"poses -> {out}", report.summary())
    if report.failed_checks:
        raise InputError(report.failed_checks)


@app.command()
def annotate(
    ctx: typer.Context,
    out: opt.AnnotateOut,
    recording: opt.RecordingArg = None,
    poses: opt.PosesDir = None,
    trajectory: opt.Trajectory = None,
    calib: opt.Calib = None,
    trajectory_format: opt.TrajectoryFormat = "tum",
    times: opt.Times = None,
    calib_format: opt.CalibFormat = None,
    camera: opt.CameraIndex = 0,
    height: opt.FootstepHeight = None,
    up: opt.AnnotateUp = None,
    profile: opt.Profile = "urban",
    prompt_model: opt.PromptModel = None,
    semantic_model: opt.SemanticModel = None,
    select: opt.Select = "keyframes",
    overlays: opt.AnnotateOverlays = False,
    overlays_dir: opt.OverlaysDir = None,
    backend: opt.AnnotateBackend = "local",
    workers: opt.Workers = 1,
    class_map: opt.ClassMap = None,
    fps: opt.Fps = None,
    image_topic: opt.ImageTopic = None,
    accept_failed_checks: opt.AcceptFailed = False,
    fresh: opt.AnnotateFresh = False,
    frames: opt.Frames = None,
    points: opt.ScenePoints = None,
    depth: opt.SceneDepth = None,
    recording_name: opt.RecordingName = None,
) -> None:
    """Label frames automatically: footsteps -> prompts -> mask -> label, resumable, into a dataset folder."""
    from egotrav.annotate.pipeline import run_annotate

    resolved = annotate_profile(profile, up, prompt_model, semantic_model, class_map)
    source = one_of("RECORDING", recording, frames, "--frames")
    posed = posed_recording(source, PosedFlags.of(ctx.params), resolved.footsteps.up, points, depth)
    pictures = overlays_folder(overlays, overlays_dir, out / "overlays")
    summary = run_annotate(
        posed,
        out,
        resolved,
        select=select,
        overlays=pictures,
        backend=backend,
        workers=workers,
        fresh=fresh,
        recording_name=recording_name,
    )
    table(f"annotate -> {out}", summary)


@app.command()
def campaign(
    plan: opt.Plan,
    out: opt.CampaignOut,
    backend: opt.CampaignBackend = "local",
    ray_address: opt.RayAddress = None,
) -> None:
    """Poses then labels for every recording of PLAN, resumable; exit 1 names each recording left out and why."""
    from egotrav.campaign.run import run_campaign

    result = run_campaign(plan, out, backend=backend, ray_address=ray_address)
    table(f"campaign -> {out}", result.totals.model_dump(exclude={"labels_skipped"}))
    left_out = result.left_out_sentence()
    if left_out:
        raise Failed(left_out)


@app.command()
def prompt(
    image: opt.PromptImage,
    points: opt.PromptPoints,
    out: opt.PromptOut,
    prompt_model: opt.PromptModel = None,
    profile: opt.Profile = "urban",
) -> None:
    """Segment one image from positive point prompts (proposals, area filter, largest contour)."""
    from egotrav.annotate.prompt import run_prompt

    config = stage_config(profile, "prompt", model=prompt_model)
    with claimed(out, f"prompt {out.name}", file=True):
        covered = run_prompt(image, points, out, config)
    Console().print(f"mask: {out} ({covered:.1%} of the image)")


@app.command()
def telemetry(
    recording: opt.TelemetryRecording,
    out: opt.TelemetryOut,
    imu_topic: opt.ImuTopic = None,
    image_topic: opt.TelemetryImageTopic = None,
) -> None:
    """Extract GoPro IMU, gravity, orientation and GPS telemetry, timed on the video clock (or a bag's IMU)."""
    from egotrav.telemetry import run_telemetry

    with claimed(out, "this telemetry"):
        summary = run_telemetry(recording, out, imu_topic, image_topic)
    table(f"telemetry of {recording.name}", summary.model_dump(exclude_unset=True))  # NaN printed as nan


@app.command()
def train(
    datasets: opt.Datasets,
    out: opt.TrainOut,
    init: opt.Init = None,
    epochs: opt.Epochs = None,
    steps: opt.Steps = None,
    batch_size: opt.BatchSize = None,
    lr: opt.Lr = None,
    image_size: opt.ImageSize = None,
    decoder_width: opt.DecoderWidth = None,
    teacher: opt.Teacher = None,
    val_fraction: opt.ValFraction = None,
    val_recordings: opt.ValRecordings = None,
    seed: opt.Seed = None,
    loss: opt.Loss = None,
    adaptor: opt.Adaptor = None,
    backbone: opt.Backbone = None,
    freeze_backbone: opt.FreezeBackbone = None,
    no_augment: opt.NoAugment = False,
    time_budget: opt.TrainTimeBudget = None,
    min_confidence: opt.MinConfidence = None,
    weight_by_confidence: opt.WeightByConfidence = None,
    resume: opt.Resume = False,
    fresh: opt.TrainFresh = False,
    profile: opt.Profile = "urban",
    time_budget_s: opt.TimeBudgetS = None,
) -> None:
    """Fine-tune the traversability estimator on automatically labelled datasets (torchrun for many processes)."""
    from egotrav.train.loop import run_train, saved_config

    config = stage_config(
        profile,
        "train",
        base=saved_config(out) if resume else None,
        init=init,
        epochs=epochs,
        steps=steps,
        batch_size=batch_size,
        lr=lr,
        image_size=image_size,
        decoder_width=decoder_width,
        teacher=teacher,
        val_fraction=val_fraction,
        seed=seed,
        loss=loss,
        adaptor=adaptor,
        backbone=backbone,
        freeze_backbone=freeze_backbone,
        augment=False if no_augment else None,
        time_budget_s=one_of("--time-budget", time_budget, time_budget_s, "--time-budget-s"),
        min_confidence=min_confidence,
        weight_by_confidence=weight_by_confidence,
        val_recordings=val_recordings,
    )
    table(f"train -> {out}", run_train(datasets, out, config, resume=resume, fresh=fresh))


app.add_typer(cli_evaluate.labels_app, name="labels")
app.command()(cli_evaluate.evaluate)
app.command()(cli_robot.predict)
app.command()(cli_robot.export)
app.command("map")(cli_robot.map_command)
app.command()(cli_robot.navigate)
app.command()(cli_evaluate.benchmark)


@app.command()
def review(dataset: opt.ReviewDataset, port: opt.Port = 8000, open_browser: opt.OpenBrowser = False) -> None:
    """Keep or reject each sample in a local web page (keyboard: arrows, r, k); train leaves rejected ones out."""
    from egotrav.review import run_review

    run_review(dataset, port=port, open_browser=open_browser)


@app.command()
def demo(
    out: opt.DemoOut = Path("out/demo"),
    data: opt.DemoData = None,
    steps: opt.DemoSteps = None,
    time_budget: opt.DemoTimeBudget = None,
    fresh: opt.DemoFresh = False,
    budget_minutes: opt.BudgetMinutes = None,
) -> None:
    """Run egotrav end to end on the bundled samples and write report.html (and report.md)."""
    from egotrav.config import DemoConfig
    from egotrav.demo import run_demo

    defaults = DemoConfig()
    seconds = 60 * budget_minutes if budget_minutes is not None else time_budget
    given = {key: value for key, value in (("steps", steps), ("time_budget_s", seconds)) if value is not None}
    training = validated(type(defaults.train), {**defaults.train.model_dump(), **given})
    with claimed(out, "this demo", keep_written=True):  # a rerun reuses the stages a refused run finished
        result = run_demo(out, data, fresh=fresh, config=defaults.model_copy(update={"train": training}))
    for note in result.notes:
        Console().print(f"note: {note}")
    Console().print(f"report: {result.page}")


def main() -> None:
    """Entry point (see egotrav.cli_shared.run)."""
    run(app)


if __name__ == "__main__":
    main()
