"""`egotrav demo`: the bundled samples through every stage, and one report to read (report.html, report.md).

Footsteps on the KITTI frames with their ground-truth poses; on the GoPro walk its telemetry, poses from
the raw video (COLMAP, IMU scale), footsteps, automatic labels, a from-scratch estimator trained on them
(frames within 1 s of a hand-labelled frame left out), its predictions on those held-out frames, its
scores on the hand labels and on CamVid, its ONNX export; then a grid map of the bundled KITTI RGB-D frame
with the estimator's traversability, and a path on it.

Training runs a fixed number of optimiser steps, so every machine trains the same model; a time budget is
only a cap, and the report says when it cut training short. A model that calls no pixel of the held-out
frames traversable is reported as an error, and `run_demo` raises `Failed` once the report is written.

Each stage's result is kept in stages/<stage>.json; a second run with the same settings reuses every stage
whose record is there (and whose earlier stages were reused too), so it only rewrites the report.
`fresh=True` starts over.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from egotrav.annotate.footsteps import FootstepsReport, run_footsteps
from egotrav.annotate.pipeline import AnnotateReport, run_annotate
from egotrav.config import DemoConfig, EvaluateConfig, FootstepsConfig, PosesConfig, load_profile
from egotrav.deploy.export import run_export
from egotrav.deploy.navigate import MapReport, PlanReport, run_map, run_navigate
from egotrav.deploy.predict import PredictReport, run_predict
from egotrav.errors import Failed, InputError
from egotrav.evaluate.labels import run_labels_convert
from egotrav.evaluate.report import EvaluateReport, Scores, run_evaluate
from egotrav.files import finite, read_json, write_json
from egotrav.io.dataset import copy_subset
from egotrav.io.posed import PosedRecording
from egotrav.io.poses_report import PosesReport
from egotrav.io.recording import Recording
from egotrav.io.video import VideoFrames
from egotrav.page import write_report
from egotrav.poses.pipeline import run_poses
from egotrav.results import StageReport
from egotrav.telemetry import TelemetryReport, run_telemetry
from egotrav.train.loop import TrainReport, run_train

#: The repository's bundled sample data (see data/README.md for sources and licences).
DEFAULT_DATA = Path(__file__).resolve().parents[2] / "data"
#: The evaluation set of frames from the training walk that training left out.
HELD_OUT = "GoPro hand labels (same walk, unseen frames)"
CAMVID = "CamVid (another city, a car's viewpoint)"


@dataclass(frozen=True)
class DemoResult:
    """The report's path, and what the user should know about this run (a time budget that cut training)."""

    page: Path
    notes: tuple[str, ...]


class DemoTraining(TrainReport):
    """The demo's training result: the run's, and the samples of the walk's dataset it could train on (those
    not within held_out_s of a hand-labelled frame)."""

    train_data_samples: int


#: A stage's typed result: one type, a dict of them by key (for a stage returning a dict of typed results), or
#: None (a plain dict).
Kind = type[StageReport] | dict[str, type[StageReport]] | None


class _Stages:
    """Runs each stage at most once: its JSON result is kept, and reused while nothing before it changed and
    it would run on the same data with the same settings."""

    def __init__(self, out: Path, fresh: bool, data: Path):
        self.folder = out / "stages"
        if fresh:
            shutil.rmtree(self.folder, ignore_errors=True)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.timings: list[tuple[str, float, bool]] = []
        self.reusing, self.data = True, str(data)

    def run(self, key: str, title: str, work, settings: dict | None = None, kind: Kind = None):
        """`work()`'s result, or the saved one; `settings`: the demo settings the stage depends on; `kind`: the
        stage's typed result (a dict of them by key for a dict of typed results; None: a plain dict)."""
        record = self.folder / f"{key}.json"
        inputs = {"data": self.data, "settings": settings}
        saved = read_json(record, "stage record") if self.reusing and record.is_file() else {}
        if saved.get("inputs") == inputs:
            self.timings.append((title, saved["seconds"], True))
            return _typed(saved["result"], kind, f"stage record {record}")
        self.reusing = False  # every later stage depends on this one's fresh output
        started = time.perf_counter()
        result = work()
        seconds = time.perf_counter() - started
        write_json(record, {"result": _json(result), "seconds": seconds, "inputs": inputs})
        self.timings.append((title, seconds, False))
        return result


def _typed(saved, kind: Kind, what: str):
    """A saved result read back as `kind` (see _Stages.run)."""
    if kind is None:
        return saved
    if isinstance(kind, dict):
        return {key: _typed(saved[key], item, what) for key, item in kind.items()}
    return kind.from_json(saved, what)


def _json(value):
    """A stage's result (typed, or dicts of typed ones) as JSON."""
    if isinstance(value, StageReport):
        return value.to_json()
    if isinstance(value, dict):
        return {key: _json(item) for key, item in value.items()}
    return finite(value)


@dataclass(frozen=True)
class _Samples:
    """Where the bundled samples are, and where the demo writes."""

    data: Path
    out: Path
    config: DemoConfig

    @property
    def kitti(self) -> Path:
        return self.data / "kitti06"

    @property
    def gopro(self) -> Path:
        return self.data / "gopro_max_walk" / "max-heromode.mp4"

    @property
    def hand(self) -> Path:
        return self.data / "gopro_max_walk" / "labels"

    @property
    def rgbd(self) -> Path:
        return self.data / "kitti_depth"

    @property
    def poses(self) -> Path:
        return self.out / "gopro" / "poses"


def run_demo(
    out: Path,
    data: Path | None = None,
    *,
    steps: int | None = None,
    time_budget_s: float | None = None,
    fresh: bool = False,
    config: DemoConfig | None = None,
) -> DemoResult:
    """Every stage on the bundled samples; training runs `steps` optimiser steps (default the config's),
    capped at `time_budget_s` seconds if given. Raises `Failed`, after writing the report, when the model
    predicts nothing traversable on the held-out frames."""
    given = {"steps": steps, "time_budget_s": time_budget_s}
    config = config or DemoConfig()
    config = config.model_copy(
        update={"train": config.train.model_copy(update={k: v for k, v in given.items() if v is not None})}
    )
    samples = _Samples(Path(data) if data is not None else DEFAULT_DATA, Path(out), config)
    if not samples.kitti.is_dir() or not samples.gopro.is_file() or not samples.rgbd.is_dir():
        raise InputError(
            f"the bundled samples are not in {samples.data} (expected kitti06/, gopro_max_walk/, kitti_depth/)"
        )
    samples.out.mkdir(parents=True, exist_ok=True)
    stages = _Stages(samples.out, fresh, samples.data)
    results = _labelling_stages(stages, samples)
    results.update(_estimator_stages(stages, samples))
    results["notes"], results["error"] = _verdict(results["training"], results["scores"][HELD_OUT], config)
    if not results["error"]:  # a model that sees nothing traversable would only fail to find a path
        results.update(_robot_stages(stages, samples))
    results["seconds"] = {title: round(seconds, 2) for title, seconds, _ in stages.timings}
    write_json(samples.out / "demo.json", _json(results))
    _, page = write_report(_report(results, samples.out, stages.timings, config), samples.out, "egotrav demo report")
    if results["error"]:
        raise Failed(f"{results['error']} (report: {page})")
    return DemoResult(page, tuple(results["notes"]))


def _kitti_footsteps(samples: _Samples) -> FootstepsReport:
    """Footsteps on the KITTI frames with their ground-truth poses."""
    kitti, out = samples.kitti, samples.out
    recording = Recording(
        path=kitti / "image_0",
        times=kitti / "times.txt",
        trajectory=kitti / "poses.txt",
        trajectory_format="kitti",
        calibration=kitti / "calib.txt",
        calibration_format="kitti",
    )
    posed = PosedRecording.open(recording, height=samples.config.kitti_camera_height_m, up=(0.0, -1.0, 0.0))
    return run_footsteps(
        posed, out / "kitti" / "footsteps.jsonl", FootstepsConfig(), overlays=out / "kitti" / "overlays"
    )


def _labelling_stages(stages: _Stages, samples: _Samples) -> dict:
    """Footsteps on KITTI; the walk's telemetry, poses, footsteps and automatic labels."""
    out, config = samples.out, samples.config

    def labels():
        shutil.rmtree(out / "gopro" / "dataset", ignore_errors=True)  # labels from other poses would be stale
        return run_annotate(
            PosedRecording.open(poses=samples.poses),
            out / "gopro" / "dataset",
            load_profile("urban"),
            overlays=out / "gopro" / "dataset" / "overlays",
        )

    return {
        "footsteps_kitti": stages.run(
            "footsteps_kitti",
            "footsteps (KITTI, 11 frames)",
            lambda: _kitti_footsteps(samples),
            config.model_dump(mode="json", include={"kitti_camera_height_m"}),
            FootstepsReport,
        ),
        "telemetry": stages.run(
            "telemetry",
            "telemetry (GoPro walk)",
            lambda: run_telemetry(samples.gopro, out / "gopro" / "telemetry"),
            kind=TelemetryReport,
        ),
        "poses": stages.run(
            "poses",
            "poses (GoPro walk, COLMAP, IMU scale)",
            lambda: run_poses(Recording(path=samples.gopro), samples.poses, PosesConfig()),
            kind=PosesReport,
        ),
        "footsteps_gopro": stages.run(
            "footsteps_gopro",
            "footsteps (GoPro walk, 315 frames)",
            lambda: run_footsteps(
                PosedRecording.open(poses=samples.poses),
                out / "gopro" / "footsteps.jsonl",
                FootstepsConfig(),
                overlays=out / "gopro" / "overlays",
            ),
            kind=FootstepsReport,
        ),
        "labels": stages.run(
            "labels", "automatic labels (GoPro keyframes, classical segmenter)", labels, kind=AnnotateReport
        ),
    }


def _estimator_stages(stages: _Stages, samples: _Samples) -> dict:
    """A from-scratch estimator trained on the walk's labels (the hand-labelled frames held out), its
    predictions on them, and its scores on them and on CamVid."""
    out, hand, config = samples.out, samples.hand, samples.config

    def training() -> DemoTraining:
        fps = VideoFrames(samples.gopro).fps
        labelled = [int(p.stem.split("_")[1]) for p in (hand / "labels").glob("*.png")]
        shutil.rmtree(out / "gopro" / "train_data", ignore_errors=True)
        kept = copy_subset(
            out / "gopro" / "dataset",
            out / "gopro" / "train_data",
            lambda r: all(abs(r["frame"] - f) / fps > config.held_out_s for f in labelled),
        )
        report = run_train([out / "gopro" / "train_data"], out / "run", config.train, fresh=True)
        return DemoTraining(**report.model_dump(exclude_unset=True), train_data_samples=kept)

    def scores() -> dict:
        run_labels_convert(samples.data / "camvid", out / "camvid_eval", "camvid")
        return {
            HELD_OUT: run_evaluate(hand, out / "eval_gopro", model=out / "run"),
            CAMVID: run_evaluate(out / "camvid_eval", out / "eval_camvid", model=out / "run"),
        }

    cap = f", capped at {config.train.time_budget_s:.0f} s" if config.train.time_budget_s is not None else ""
    return {
        "training": stages.run(
            "training",
            f"training from scratch ({config.train.steps} steps{cap})",
            training,
            config.model_dump(mode="json", include={"train", "held_out_s"}),
            DemoTraining,
        ),
        "predictions": stages.run(
            "predict",
            "prediction on the held-out hand-labelled frames",
            lambda: run_predict(
                out / "run", hand / "images", out / "predictions", threshold=EvaluateConfig().threshold
            ),
            kind=PredictReport,
        ),
        "scores": stages.run(
            "evaluate",
            "evaluation (GoPro hand labels, CamVid)",
            scores,
            kind={HELD_OUT: EvaluateReport, CAMVID: EvaluateReport},
        ),
    }


def _robot_stages(stages: _Stages, samples: _Samples) -> dict:
    """The estimator exported to ONNX, a grid map of the KITTI RGB-D frame with it, and a path on the map."""
    out, config = samples.out, samples.config

    def mapping() -> dict:
        summary = run_map(
            Recording(path=samples.rgbd, calibration=samples.rgbd / "intrinsics.txt"),
            out / "map",
            config.map,
            model=out / "model.onnx",
            up="ground",
        )
        return {"map": summary, "plan": run_navigate(out / "map", out / "plan", config.plan, goal=config.goal)}

    return {
        "onnx": stages.run("export", "ONNX export", lambda: {"path": str(run_export(out / "run", out / "model.onnx"))}),
        "map": stages.run(
            "map",
            "grid map and RRT* path (KITTI RGB-D frame)",
            mapping,
            config.model_dump(mode="json", include={"map", "goal", "plan"}),
            kind={"map": MapReport, "plan": PlanReport},
        ),
    }


def _verdict(training: TrainReport, held_out: Scores, config: DemoConfig) -> tuple[list[str], str | None]:
    """What the reader must be told: a time budget that cut training short, and a model that predicts no
    traversable pixel on the held-out frames (an error: its scores would read as a result)."""
    notes = []
    if training.stopped_by == "time_budget":
        notes.append(
            f"the time budget of {config.train.time_budget_s:g} s cut training short after "
            f"{training.steps} of {config.train.steps} steps: this model is not the one another "
            "machine trains"
        )
    error = None
    if held_out.predicted_traversable == 0:
        error = (
            f"the estimator predicts no traversable pixel on the {held_out.images} held-out hand-labelled "
            f"frames after {training.steps} training steps, so its scores mean nothing"
        )
    return notes, error


def _number(value) -> str:
    return "-" if value is None else f"{value:.3f}"


def _report(results: dict, out: Path, timings: list[tuple[str, float, bool]], config: DemoConfig) -> list[tuple]:
    """The report's blocks (see egotrav.page), section by section."""
    return [
        ("h1", "egotrav demo report"),
        *([("h2", "Error"), ("p", f"Error: {results['error']}.")] if results["error"] else []),
        *[("p", f"Note: {note}.") for note in results["notes"]],
        (
            "p",
            "Every stage of egotrav on its bundled samples, on this machine, with no network and no human label "
            "in training. The estimator is trained from scratch for a few minutes on one 10-second walk: a check "
            "that the pipeline works end to end, not the paper's result (the paper fine-tunes an ADE20K-trained "
            "Segformer on 2 h 20 min of video).",
        ),
        *_kitti_section(results["footsteps_kitti"], config),
        *_walk_section(results, out),
        *_estimator_section(results, out, config),
        *_robot(results, config),
        ("h2", "Run time (this machine)"),
        (
            "table",
            ["stage", "seconds", "this run"],
            [[title, f"{seconds:.1f}", "reused" if reused else "ran"] for title, seconds, reused in timings],
        ),
        *_repeat_section(),
    ]


def _kitti_section(counts: FootstepsReport, config: DemoConfig) -> list[tuple]:
    return [
        ("h2", "Footsteps on KITTI odometry 06 (ground-truth poses)"),
        (
            "p",
            f"Camera 0 at {config.kitti_camera_height_m} m above the road, horizon 3 s, 3 prompts by farthest point "
            "sampling. "
            f"{counts.with_pose} of {counts.frames} frames have a pose; {counts.footsteps} footsteps in all; "
            f"{counts.without_visible_footsteps} frames (the last ones: no future pose far enough ahead) show none.",
        ),
        (
            "img",
            "kitti/overlays/frame_000000.png",
            "KITTI frame 0: footsteps from near in time (yellow) to far (purple); white rings are the prompts",
        ),
    ]


def _walk_section(results: dict, out: Path) -> list[tuple]:
    """The walk's telemetry, its poses and footsteps, and its automatic labels."""
    telemetry, poses, walk, labels = (
        results["telemetry"],
        results["poses"],
        results["footsteps_gopro"],
        results["labels"],
    )
    overlays = sorted((out / "gopro" / "dataset" / "overlays").glob("*.png"))
    shown = [overlays[len(overlays) // 4], overlays[(3 * len(overlays)) // 4]] if len(overlays) >= 2 else overlays
    lengths = ", ".join(f"{k} {v:.2f} m" for k, v in poses.path_length_m_by_source.items())
    return [
        ("h2", "GoPro walk telemetry"),
        (
            "table",
            ["quantity", "value"],
            [[key, value] for key, value in telemetry.model_dump(exclude_unset=True).items()],
        ),
        ("img", "gopro/telemetry/telemetry.png", "accelerometer, gyroscope and GPS track of the walk"),
        ("h2", "GoPro walk: poses from the raw video, and its footsteps"),
        (
            "p",
            f"COLMAP registered {poses.registered_keyframes} of {poses.total_keyframes} keyframes with no "
            f"calibration (estimated {poses.camera['model']} lens, f = {poses.camera['fx']:.1f} px); up from "
            f"the {poses.gravity_source} ({poses.gravity_vs_ground_deg:.1f} deg from the fitted ground plane). "
            f"Metric scale from {poses.scale_source}: the walk is {poses.path_length_m:.2f} m (every source: "
            f"{lengths}; the raw GPS track {poses.gps_path_length_m:.2f} m), and the camera is "
            f"{poses.camera_height_m:.2f} m above the ground.",
        ),
        ("img", "gopro/poses/trajectory.png", "the camera trajectory from the video, with the GPS track"),
        ("p", f"{walk.footsteps} footsteps over {walk.with_pose} frames, with that measured height:"),
        ("img", "gopro/overlays/frame_000060.png", "footsteps on GoPro frame 60 (hand-labelled, held out of training)"),
        ("h2", "Automatic labels (GoPro keyframes)"),
        (
            "p",
            f"{labels.written} of {labels.selected} keyframes labelled with the classical prompt "
            f"segmenter and no semantic refinement; skipped: {labels.skipped or 'none'}.",
        ),
        *[
            (
                "img",
                f"gopro/dataset/overlays/{p.name}",
                f"automatic label of {p.stem}: footsteps and prompts, the prompt mask, the label",
            )
            for p in shown
        ],
    ]


def _estimator_section(results: dict, out: Path, config: DemoConfig) -> list[tuple]:
    """The estimator's training, its predictions on the held-out frames, and its scores."""
    training = results["training"]
    predictions = sorted((out / "predictions" / "overlays").glob("*.png"))
    return [
        ("h2", "A from-scratch estimator trained on those labels"),
        (
            "p",
            f"Segformer-b0 + 1x1 conv + sigmoid, random initialisation, binary cross-entropy, "
            f"{training.steps} optimiser steps of {config.train.batch_size} samples ({training.epochs_run} "
            f"epochs) on {training.train_samples} samples ({training.val_samples} for validation; keyframes "
            "within 1 s of a hand-labelled frame left out)"
            + (" before the time budget cut it short." if training.stopped_by == "time_budget" else "."),
        ),
        ("img", "run/curve.png", "training and validation loss, validation IoU"),
        (
            "p",
            "Its predictions on the hand-labelled frames, which it never saw (frame, then traversability from "
            "purple 0 to yellow 1):",
        ),
        *[("img", f"predictions/overlays/{p.name}", f"prediction on {p.stem}") for p in predictions],
        (
            "table",
            ["labelled set", "images", "precision", "recall", "IoU", "RMSE"],
            [
                [
                    name,
                    s.images,
                    *(
                        ["no pixel predicted traversable"] + [""] * 3
                        if s.predicted_traversable == 0
                        else [_number(v) for v in (s.precision, s.recall, s.iou, s.rmse)]
                    ),
                ]
                for name, s in results["scores"].items()
            ],
        ),
        (
            "p",
            "Full reports with the best and worst images: [GoPro](eval_gopro/report.md), "
            "[CamVid](eval_camvid/report.md)." + (" The ONNX export is `model.onnx`." if "onnx" in results else ""),
        ),
    ]


def _repeat_section() -> list[tuple]:
    """How to run the same on one's own data with the paper's models."""
    return [
        ("h2", "Repeat on your own data, with the paper's models"),
        (
            "p",
            "The paper's models, by Hugging Face id: SAM `facebook/sam-vit-huge` (prompted segmentation), "
            "Mask2Former `facebook/mask2former-swin-large-mapillary-vistas-semantic` (refinement), Segformer "
            "`nvidia/segformer-b0-finetuned-ade-512-512` (the estimator's initialisation and the heuristic "
            "baseline). They download on first use; each command also takes a local folder.",
        ),
        (
            "code",
            "\n".join(
                [
                    "egotrav telemetry WALK.MP4 --out out/telemetry",
                    "egotrav poses WALK.MP4 --out out/poses                      "
                    "# --height H for a video without IMU/GPS",
                    "egotrav annotate --frames WALK.MP4 --poses out/poses --out out/dataset \\",
                    "    --prompt-model facebook/sam-vit-huge \\",
                    "    --semantic-model facebook/mask2former-swin-large-mapillary-vistas-semantic "
                    "--class-map mapillary",
                    "egotrav train out/dataset --out out/run --init nvidia/segformer-b0-finetuned-ade-512-512",
                    "egotrav predict out/run FRAMES_OR_VIDEO --out out/predictions",
                    "egotrav labels convert HUMAN_LABELS out/eval_set --classes camvid",
                    "egotrav evaluate out/run --data out/eval_set --out out/eval",
                    "egotrav export out/run --out out/model.onnx",
                    "egotrav map --rgbd RGBD_DIR --calib CALIB --model out/model.onnx --out out/map",
                    "egotrav navigate --map out/map --ahead 4 --yaw 0 --out out/plan",
                    "egotrav benchmark --config benchmark.yaml --out out/benchmark \\",
                    "    --init nvidia/segformer-b0-finetuned-ade-512-512 \\",
                    "    --semantic-model nvidia/segformer-b0-finetuned-ade-512-512 \\",
                    "    --semantic-model facebook/mask2former-swin-large-mapillary-vistas-semantic",
                ]
            ),
        ),
    ]


def _robot(results: dict, config: DemoConfig) -> list[tuple]:
    """The grid map and path section; the map is not built with a model that sees nothing traversable."""
    if "map" not in results:
        return [
            ("h2", "On a robot: grid map and path"),
            ("p", "Not built: the estimator predicts nothing traversable, so the planner would find no path."),
        ]
    plan, built = results["map"]["plan"], results["map"]["map"]
    return [
        ("h2", "On a robot: grid map and path"),
        (
            "p",
            f"The bundled KITTI RGB-D frame (LiDAR depth) in a {config.map.size:.0f} m map of "
            f"{config.map.resolution} m cells, levelled by its ground plane (ground at "
            f"{built.median_ground_elevation} m), with the ONNX "
            f"estimator's traversability as the semantic layer; RRT* to the goal {list(config.goal)} m in "
            f"{plan.time_s} s: length {plan.length} m, cost {plan.cost} (geometric term "
            f"{plan.geometric_cost}, semantic term {plan.semantic_cost}). A model trained on one sidewalk "
            "walk judges a car's view of a city street: its semantic layer is this demo's weakest link.",
        ),
        ("img", "map/map.png", "camera frame, elevation, geometric and semantic traversability"),
        ("img", "plan/plan.png", "the planned path (blue) to the goal (star)"),
    ]
