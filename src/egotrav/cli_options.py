"""Every flag of the `egotrav` command line, declared once: its type, its name where that is not the
parameter's, and its help (a config field's own description where the flag sets one, with the urban
profile's value). A flag that means the same in several verbs is one declaration they share; the verbs
(egotrav.cli, egotrav.cli_robot, egotrav.cli_evaluate) name them as `opt.Calib`, `opt.Profile`, ..."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer


def described(model_name: str, field: str, stage: str | None = None, extra: str = "") -> str:
    """A flag's help: the config field's description, and the urban profile's value when it has a stage."""
    from egotrav import config

    model = getattr(config, model_name)
    text = model.model_fields[field].description or ""
    if stage is not None:
        value = getattr(getattr(config.load_profile("urban"), stage), field)
        text += f" [profile default: {value}]"
    return text + extra


def recording_help(field: str) -> str:
    """The help of a flag that sets a field of egotrav.io.recording.Recording: the field's description."""
    from egotrav.io.recording import Recording

    return Recording.model_fields[field].description or ""


def _demo_steps() -> int | None:
    from egotrav.config import DemoConfig

    return DemoConfig().train.steps


# --- what every verb that reads a recording shares -----------------------------------------------------------

Times = Annotated[Optional[Path], typer.Option(help=recording_help("times"))]
Fps = Annotated[Optional[float], typer.Option(help=recording_help("fps"))]
ImageTopic = Annotated[Optional[str], typer.Option(help=recording_help("image_topic"))]
ImuTopic = Annotated[Optional[str], typer.Option(help=recording_help("imu_topic"))]
Trajectory = Annotated[Optional[Path], typer.Option(help="Camera trajectory file (instead of --poses).")]
TrajectoryFormat = Annotated[str, typer.Option(help="tum | kitti (with --times) | orbslam3")]
Calib = Annotated[
    Optional[Path],
    typer.Option(help="Calibration file: ORB-SLAM3 or OpenCV YAML, KITTI calib.txt, a 'fx fy cx cy' line, ORFD cam_K."),
]
CalibFormat = Annotated[
    Optional[str], typer.Option(help="orbslam3 | opencv | kitti | intrinsics | orfd (default: from content).")
]
CameraIndex = Annotated[int, typer.Option("--camera", help=recording_help("camera"))]
PosesDir = Annotated[
    Optional[Path],
    typer.Option("--poses", help="An `egotrav poses` folder: trajectory, camera, height and the recording's clock."),
]
AcceptFailed = Annotated[
    bool,
    typer.Option(
        "--accept-failed-checks",
        help="Use a --poses folder whose self-checks failed, or a --height far from the one it measured.",
    ),
]
Profile = Annotated[str, typer.Option(help="Config profile: urban, field, or a YAML file of the same shape.")]
RecordingArg = Annotated[
    Optional[list[Path]],
    typer.Argument(
        metavar="[RECORDING]",
        help="Video, image folder or ROS bag, or a GoPro recording's chapter files (default with --poses: the one it "
        "was made from).",
    ),
]
FootstepHeight = Annotated[
    Optional[float],
    typer.Option(help=described("FootstepsConfig", "height", extra=" Default with --poses: the height it measured.")),
]
Frames = Annotated[Optional[Path], typer.Option("--frames", hidden=True)]  # the recording's older spelling
OverlaysDir = Annotated[Optional[Path], typer.Option(help="Write the pictures into this folder instead.")]
PromptModel = Annotated[Optional[str], typer.Option(help=described("PromptConfig", "model", "prompt"))]
RayAddress = Annotated[
    Optional[str],
    typer.Option(
        help="Address of a running Ray cluster for --backend ray (its machines must see --out); default: a local Ray."
    ),
]

# --- the estimator's runtime (predict, map) ----------------------------------------------------------------

Backend = Annotated[
    str,
    typer.Option(
        help="Estimator runtime: auto | pytorch | onnxruntime | openvino (auto: PyTorch for a run or model folder; "
        "for an exported file the fastest measured at its first load on this CPU, kept in MODEL.auto.json beside it)."
    ),
]
Precision = Annotated[
    str,
    typer.Option(
        help="auto | fp32 | bf16 | int8 (int8 needs a file exported with --int8; bf16 needs OpenVINO on a CPU with "
        "AMX or AVX512-BF16)."
    ),
]

# --- footsteps ------------------------------------------------------------------------------------------------

FootstepsOut = Annotated[Path, typer.Option(help="Output footsteps.jsonl, one JSON object per frame.")]
Horizon = Annotated[Optional[float], typer.Option(help=described("FootstepsConfig", "horizon", "footsteps"))]
FootstepsUp = Annotated[
    Optional[str], typer.Option(help="World up direction x,y,z (default: the recording's gravity, else z; KITTI -y).")
]
Prompts = Annotated[Optional[int], typer.Option(help=described("FootstepsConfig", "prompts", "footsteps"))]
FootstepsOverlays = Annotated[
    bool, typer.Option("--overlays", help="Write one picture per frame into OUT's folder, <OUT name>_overlays/.")
]

# --- poses ------------------------------------------------------------------------------------------------------

PosesRecording = Annotated[
    list[Path],
    typer.Argument(
        metavar="RECORDING",
        help="Video file, image folder or ROS bag, or a GoPro recording's chapter files (one chapter finds the "
        "others).",
    ),
]
PosesOut = Annotated[
    Path, typer.Option(help="Folder for trajectory.tum, camera.yaml, points.ply, poses.json, trajectory.png.")
]
PosesCalib = Annotated[
    Optional[Path], typer.Option(help="Calibration file (held fixed); without it the camera is estimated.")
]
PosesHeight = Annotated[
    Optional[float], typer.Option(help="Camera height above the ground, metres (for --scale height).")
]
KeyframesPerSecond = Annotated[
    Optional[float], typer.Option(help=described("PosesConfig", "keyframes_per_second", "poses"))
]
Scale = Annotated[str, typer.Option(help="auto (imu, then gps, then height) | height | imu | gps")]
PosesUp = Annotated[
    Optional[str],
    typer.Option(
        help="Up direction x,y,z in the reconstruction's own frame (rarely known); default: the recording's "
        "gravity, else the camera track and the ground."
    ),
]
Mapper = Annotated[
    Optional[str], typer.Option(help="COLMAP mapper: auto | incremental | global [profile default: auto].")
]
PosesBackend = Annotated[
    str,
    typer.Option(
        help="local | ray (the chunks of a recording longer than poses.chunk_seconds as Ray tasks, one CPU each)"
    ),
]

# --- annotate ---------------------------------------------------------------------------------------------------

AnnotateOut = Annotated[Path, typer.Option(help="Dataset folder (images/, labels/, manifest.jsonl, config.yaml).")]
AnnotateUp = Annotated[Optional[str], typer.Option(help="World up direction x,y,z.")]
SemanticModel = Annotated[Optional[str], typer.Option(help=described("RefineConfig", "semantic_model", "refine"))]
Select = Annotated[str, typer.Option(help="keyframes (the trajectory's, as in the paper) | all | every:N | list:FILE")]
AnnotateOverlays = Annotated[
    bool, typer.Option("--overlays", help="Write a picture per sample into DATASET/overlays/.")
]
AnnotateBackend = Annotated[str, typer.Option(help="local (in this process) | ray (Ray actors, one model copy each)")]
Workers = Annotated[int, typer.Option(help="Ray actors for --backend ray.")]
ClassMap = Annotated[Optional[str], typer.Option(help=described("RefineConfig", "class_map", "refine"))]
AnnotateFresh = Annotated[
    bool,
    typer.Option("--fresh", help="Start the dataset over (its files are replaced) instead of resuming it."),
]
ScenePoints = Annotated[
    Optional[Path],
    typer.Option(
        metavar="PLY",
        help="3D points in the trajectory's world (PLY), for hidden footsteps and off-ground pixels; with --poses "
        "DIR its points.ply is used.",
    ),
]
SceneDepth = Annotated[
    Optional[Path],
    typer.Option(
        metavar="DIR",
        help="Depth images aligned with the frames, one per frame in name order (an RGB-D recording), for hidden "
        "footsteps.",
    ),
]
RecordingName = Annotated[
    Optional[str],
    typer.Option(
        help="The dataset's `recording` column (default: the recording's name, GX0042 for a GoPro's chapters)."
    ),
]

# --- campaign ---------------------------------------------------------------------------------------------------

Plan = Annotated[
    Path,
    typer.Argument(
        metavar="PLAN",
        help="A folder of recordings (videos, image folders, bags), or a YAML file: recordings: [{path: walks/a.mp4, "
        "height: 1.45}, ...], whose keys are the flags of poses and annotate without their dashes.",
    ),
]
CampaignOut = Annotated[
    Path, typer.Option(help="Campaign folder: poses/NAME/, datasets/NAME/, campaign.json, report.html.")
]
CampaignBackend = Annotated[
    str, typer.Option(help="local | ray (poses as Ray tasks, annotation on Ray actors, one driver)")
]

# --- prompt and telemetry ---------------------------------------------------------------------------------------

PromptImage = Annotated[Path, typer.Argument(help="Image file.")]
PromptPoints = Annotated[str, typer.Option(help='Positive prompts "u,v;u,v;u,v" in pixels.')]
PromptOut = Annotated[Path, typer.Option(help="Output mask PNG (255 inside, 0 outside).")]
TelemetryRecording = Annotated[
    Path, typer.Argument(metavar="RECORDING", help="GoPro MP4 with its GPMF telemetry track, or a ROS bag.")
]
TelemetryOut = Annotated[Path, typer.Option(help="Folder for imu.csv, gps.csv, frames.csv and the summary.")]
TelemetryImageTopic = Annotated[
    Optional[str], typer.Option(help="Image topic for frames.csv when RECORDING is a ROS bag.")
]

# --- train --------------------------------------------------------------------------------------------------------

Datasets = Annotated[
    list[Path],
    typer.Argument(
        metavar="DATASET...",
        help="Dataset folders from egotrav annotate, or a campaign folder (its labelled recordings' datasets).",
    ),
]
TrainOut = Annotated[Path, typer.Option(help="Run folder (checkpoints, metrics.csv, TensorBoard, split).")]
Init = Annotated[Optional[str], typer.Option(help=described("TrainConfig", "init", "train"))]
Epochs = Annotated[Optional[int], typer.Option(help=described("TrainConfig", "epochs", "train"))]
Steps = Annotated[Optional[int], typer.Option(help=described("TrainConfig", "steps", "train"))]
BatchSize = Annotated[Optional[int], typer.Option(help=described("TrainConfig", "batch_size", "train"))]
Lr = Annotated[Optional[float], typer.Option(help=described("TrainConfig", "lr", "train"))]
ImageSize = Annotated[Optional[int], typer.Option(help=described("TrainConfig", "image_size", "train"))]
DecoderWidth = Annotated[Optional[int], typer.Option(help=described("TrainConfig", "decoder_width", "train"))]
Teacher = Annotated[Optional[str], typer.Option(metavar="RUN", help=described("TrainConfig", "teacher", "train"))]
ValFraction = Annotated[Optional[float], typer.Option(help=described("TrainConfig", "val_fraction", "train"))]
ValRecordings = Annotated[Optional[int], typer.Option(help=described("TrainConfig", "val_recordings", "train"))]
Seed = Annotated[Optional[int], typer.Option(help=described("TrainConfig", "seed", "train"))]
Loss = Annotated[Optional[str], typer.Option(help="bce | paper. " + described("TrainConfig", "loss", "train"))]
Adaptor = Annotated[Optional[str], typer.Option(help=described("TrainConfig", "adaptor", "train"))]
Backbone = Annotated[Optional[str], typer.Option(help=described("TrainConfig", "backbone", "train"))]
FreezeBackbone = Annotated[
    Optional[bool], typer.Option("--freeze-backbone", help=described("TrainConfig", "freeze_backbone"))
]
NoAugment = Annotated[bool, typer.Option("--no-augment", help="Switch the augmentations off.")]
TrainTimeBudget = Annotated[Optional[float], typer.Option(help=described("TrainConfig", "time_budget_s", "train"))]
MinConfidence = Annotated[Optional[float], typer.Option(help=described("TrainConfig", "min_confidence", "train"))]
WeightByConfidence = Annotated[
    Optional[bool], typer.Option("--weight-by-confidence", help=described("TrainConfig", "weight_by_confidence"))
]
Resume = Annotated[
    bool,
    typer.Option(help="Continue from the run's last checkpoint, same data order and the run's own settings."),
]
TrainFresh = Annotated[bool, typer.Option("--fresh", help="Replace a run already in --out instead of refusing.")]
TimeBudgetS = Annotated[Optional[float], typer.Option("--time-budget-s", hidden=True)]  # --time-budget's older name

# --- labels convert and evaluate ------------------------------------------------------------------------------

LabelsSource = Annotated[Path, typer.Argument(metavar="SRC", help="Folder with images/ and class-index labels/.")]
LabelsDestination = Annotated[
    Path, typer.Argument(metavar="DST", help="Output labelled set (binary labels, 128 = ignore).")
]
Classes = Annotated[str, typer.Option(help="Class map: camvid, rellis, or a YAML file (traversable, ignore).")]
LabelledSet = Annotated[Path, typer.Option(help="Labelled set: images/ and labels/ (0, 255, 128 = ignore).")]
EvaluateOut = Annotated[Path, typer.Option(help="Report folder: metrics.json, per_image.csv, report.md, pictures/.")]
EvaluatedModel = Annotated[
    Optional[Path], typer.Argument(help="Training run, model folder, ONNX file, or 'heuristic'.")
]
Predictions = Annotated[Optional[Path], typer.Option(help="Folder of prediction PNGs from egotrav predict.")]
Threshold = Annotated[Optional[float], typer.Option(help=described("EvaluateConfig", "threshold", "evaluate"))]
GroupBy = Annotated[Optional[Path], typer.Option(help="File of 'stem group' lines, e.g. same / different viewpoint.")]
HeuristicModel = Annotated[
    Optional[str], typer.Option(help="For MODEL 'heuristic': a Segformer or Mask2Former id or folder.")
]
HeuristicValues = Annotated[
    str, typer.Option(help="For MODEL 'heuristic': value table ade20k, mapillary or a YAML file.")
]

# --- benchmark, review and demo -----------------------------------------------------------------------------

BenchmarkConfig = Annotated[Path, typer.Option(help="Benchmark YAML: dataset, labelled set, rows, training, models.")]
BenchmarkOut = Annotated[Path, typer.Option(help="Folder for table.md, table.json and rows/<row>/ (runs, scores).")]
Quick = Annotated[bool, typer.Option(help="CI-sized: 8 s of training per row at 96 px, tiny random heuristic models.")]
BenchmarkInit = Annotated[Optional[str], typer.Option(help="Pretrained Segformer (id or folder) for the trained rows.")]
BenchmarkSemanticModels = Annotated[
    Optional[list[str]],
    typer.Option(help="Segformer (ADE20K) and/or Mask2Former (Mapillary) for the heuristic rows; repeatable."),
]
BenchmarkFresh = Annotated[bool, typer.Option(help="Rerun rows already done (by default a rerun resumes).")]
ReviewDataset = Annotated[Path, typer.Argument(metavar="DATASET", help="Dataset folder from egotrav annotate.")]
Port = Annotated[
    int, typer.Option(min=0, max=65535, help="Port on 127.0.0.1 (the page is not served to other machines).")
]
OpenBrowser = Annotated[bool, typer.Option("--open", help="Open the page in a browser.")]
DemoOut = Annotated[Path, typer.Option(help="Folder for every output, report.html and report.md.")]
DemoData = Annotated[Optional[Path], typer.Option(help="Bundled sample data folder (default: the repository's data/).")]
DemoSteps = Annotated[
    Optional[int],
    typer.Option(
        help=f"Optimiser steps of training from scratch (default {_demo_steps()}: the same model on every machine)."
    ),
]
DemoTimeBudget = Annotated[
    Optional[float],
    typer.Option(
        help="A cap, in seconds, on training (default: none); a cap that cuts training short makes a model of "
        "this machine's speed, and the report says so."
    ),
]
DemoFresh = Annotated[bool, typer.Option(help="Start over instead of reusing the stages a previous run finished.")]
BudgetMinutes = Annotated[Optional[float], typer.Option("--budget-minutes", hidden=True)]

# --- predict, export, map and navigate (egotrav.cli_robot) ------------------------------------------------------

PredictModel = Annotated[Path, typer.Argument(metavar="RUN_OR_ONNX", help="Training run, model folder or ONNX file.")]
PredictRecording = Annotated[Path, typer.Argument(metavar="RECORDING", help="Image folder or video file.")]
PredictOut = Annotated[Path, typer.Option(help="Folder for traversability PNGs (255 x p) and overlays/.")]
ExportRun = Annotated[Path, typer.Argument(help="Training run or model folder.")]
ExportOut = Annotated[Path, typer.Option(help="Output .onnx file.")]
Int8 = Annotated[
    bool,
    typer.Option(help="Static int8 quantisation of the whole network (NNCF), calibrated on --calibration."),
]
ExportCalibration = Annotated[
    Optional[Path],
    typer.Option(
        metavar="DATASET",
        help="Dataset (or image folder) of the run's kind of frames, for --int8 (at most a few hundred are used).",
    ),
]
ExportFormat = Annotated[
    str,
    typer.Option("--format", help="onnx | openvino (the .onnx file plus OpenVINO IR beside it: .xml and .bin)."),
]
MapOut = Annotated[Path, typer.Option(help="Map folder: map.npz, one PNG per layer, map.png, map.json.")]
RGBDArg = Annotated[
    Optional[Path],
    typer.Argument(
        metavar="RGBD",
        help="Folder with rgb/ and depth/ images of the same names, or a ROS bag (with --rgb-topic and --depth-topic).",
    ),
]
MapPoses = Annotated[
    Optional[Path],
    typer.Option(
        help="Camera poses, one per frame in name order: an `egotrav poses` folder or a trajectory file (needed "
        "for several frames)."
    ),
]
MapModel = Annotated[
    Optional[Path],
    typer.Option(help="Estimator (training run, model folder or ONNX) for the semantic layer."),
]
TraversabilityFolder = Annotated[
    Optional[Path], typer.Option(help="Folder of per-pixel traversability PNGs (255 x p), same names.")
]
DepthScale = Annotated[Optional[float], typer.Option(help=described("MapConfig", "depth_scale", "map"))]
MapSize = Annotated[Optional[float], typer.Option(help=described("MapConfig", "size", "map"))]
Resolution = Annotated[Optional[float], typer.Option(help=described("MapConfig", "resolution", "map"))]
MapUp = Annotated[
    Optional[str],
    typer.Option(
        help="Up in the first camera's frame: x,y,z, or 'ground' for the ground plane in its depth (default "
        "0,-1,0: level)."
    ),
]
RGBTopic = Annotated[
    Optional[str], typer.Option("--rgb-topic", "--image-topic", help="Colour image topic of a ROS bag.")
]
DepthTopic = Annotated[Optional[str], typer.Option(help=recording_help("depth_topic"))]
PoseTopic = Annotated[Optional[str], typer.Option("--pose-topic", "--odom-topic", help=recording_help("pose_topic"))]
BagOut = Annotated[
    Optional[Path],
    typer.Option(
        help="Also write the run as a ROS 2 bag (MCAP) in this new folder: each frame's traversability "
        "(sensor_msgs/Image) and the geometric, semantic and combined layers (nav_msgs/OccupancyGrid)."
    ),
]
OldRGBD = Annotated[Optional[Path], typer.Option("--rgbd", hidden=True)]  # the RGBD argument's older spelling
PosesFormat = Annotated[Optional[str], typer.Option("--poses-format", hidden=True)]  # --trajectory-format's older
MapDir = Annotated[Path, typer.Option("--map", help="Map folder written by egotrav map.")]
NavigateOut = Annotated[Path, typer.Option(help="Folder for path.csv, plan.json, plan.png.")]
Goal = Annotated[Optional[str], typer.Option(help="Goal x,y in metres, map frame.")]
Ahead = Annotated[Optional[float], typer.Option(help=described("PlanConfig", "ahead", "plan"))]
Yaw = Annotated[float, typer.Option(help="Direction of the --ahead goal, degrees left of the robot's heading.")]
Iterations = Annotated[Optional[int], typer.Option(help=described("PlanConfig", "iterations", "plan"))]
PlanTimeBudget = Annotated[Optional[float], typer.Option(help=described("PlanConfig", "time_budget_s", "plan"))]
