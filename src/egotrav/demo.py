"""`egotrav demo`: the bundled samples through every stage built so far, and a report to read.

Today: footsteps on the KITTI frames with their ground-truth poses; on the GoPro walk its telemetry,
poses from the raw video (COLMAP, IMU scale), footsteps, automatic labels, a from-scratch estimator
trained on them (frames within 1 s of a hand-labelled frame left out), its scores on the hand labels and
on CamVid, and its ONNX export. The map and the plan join when they land.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from egotrav.annotate.footsteps import run_footsteps
from egotrav.annotate.pipeline import run_annotate
from egotrav.config import FootstepsConfig, PosesConfig, TrainConfig, load_profile
from egotrav.deploy.export import export_onnx
from egotrav.evaluate.labels import convert_labels
from egotrav.evaluate.report import evaluate
from egotrav.io.dataset import copy_subset
from egotrav.train.loop import train
from egotrav.errors import InputError
from egotrav.io.gopro import run_telemetry
from egotrav.poses.pipeline import run_poses

#: The repository's bundled sample data (see data/README.md for sources and licences).
DEFAULT_DATA = Path(__file__).resolve().parents[2] / "data"
#: KITTI's camera 0 is about 1.65 m above the road (KITTI set-up description).
KITTI_CAMERA_HEIGHT = 1.65
#: Training from scratch within the demo's time budget, at this size (the walk is 848x480).
DEMO_TRAINING = TrainConfig(loss="bce", epochs=1000, batch_size=8, lr=1e-3, image_size=240)
VIDEO_FPS = 30000 / 1001


def run_demo(out: Path, data: Path | None = None, budget_minutes: float = 2.0) -> Path:
    """Every stage on the bundled samples; training gets `budget_minutes`. Returns report.md's path."""
    data = Path(data) if data is not None else DEFAULT_DATA
    kitti, gopro = data / "kitti06", data / "gopro_max_walk" / "max-heromode.mp4"
    if not kitti.is_dir() or not gopro.is_file():
        raise InputError(f"the bundled samples are not in {data} (expected kitti06/ and gopro_max_walk/)")
    out.mkdir(parents=True, exist_ok=True)
    timings = {}

    started = time.perf_counter()
    config = FootstepsConfig(height=KITTI_CAMERA_HEIGHT, horizon=3.0, prompts=3, up=(0.0, -1.0, 0.0))
    counts = run_footsteps(kitti / "image_0", kitti / "poses.txt", kitti / "calib.txt", out / "kitti" / "footsteps.jsonl",
                           config, trajectory_format="kitti", times=kitti / "times.txt", calib_format="kitti",
                           overlays=out / "kitti" / "overlays")
    timings["footsteps (KITTI, 11 frames)"] = time.perf_counter() - started

    started = time.perf_counter()
    summary = run_telemetry(gopro, out / "gopro" / "telemetry")
    timings["telemetry (GoPro walk)"] = time.perf_counter() - started

    started = time.perf_counter()
    poses = run_poses(gopro, out / "gopro" / "poses", PosesConfig())
    timings["poses (GoPro walk, COLMAP, IMU scale)"] = time.perf_counter() - started

    started = time.perf_counter()
    walk_config = FootstepsConfig(height=poses["camera_height_for_footsteps_m"], horizon=3.0)
    walk_counts = run_footsteps(gopro, out / "gopro" / "poses" / "trajectory.tum", out / "gopro" / "poses" / "camera.yaml",
                                out / "gopro" / "footsteps.jsonl", walk_config, overlays=out / "gopro" / "overlays")
    timings["footsteps (GoPro walk, 315 frames)"] = time.perf_counter() - started

    started = time.perf_counter()
    shutil.rmtree(out / "gopro" / "dataset", ignore_errors=True)  # labels from an earlier run's poses would be stale
    labels = run_annotate(gopro, out / "gopro" / "dataset", load_profile("urban"), poses=out / "gopro" / "poses",
                          overlays=True)
    timings["automatic labels (GoPro keyframes, classical segmenter)"] = time.perf_counter() - started

    started = time.perf_counter()
    hand = data / "gopro_max_walk" / "labels"
    labelled = [int(p.stem.split("_")[1]) for p in (hand / "labels").glob("*.png")]
    shutil.rmtree(out / "gopro" / "train_data", ignore_errors=True)
    kept = copy_subset(out / "gopro" / "dataset", out / "gopro" / "train_data",
                       lambda r: all(abs(r["frame"] - f) / VIDEO_FPS > 1.0 for f in labelled))
    shutil.rmtree(out / "run", ignore_errors=True)
    budget = DEMO_TRAINING.model_copy(update={"time_budget_s": 60 * budget_minutes})
    training = train([out / "gopro" / "train_data"], out / "run", budget)
    training["train_data_samples"] = kept
    timings[f"training from scratch (budget {60 * budget_minutes:.0f} s)"] = time.perf_counter() - started

    started = time.perf_counter()
    convert_labels(data / "camvid", out / "camvid_eval", "camvid")
    scores = {"GoPro hand labels (same walk, unseen frames)": evaluate(hand, out / "eval_gopro", model=out / "run"),
              "CamVid (another city, a car's viewpoint)": evaluate(out / "camvid_eval", out / "eval_camvid", model=out / "run")}
    export_onnx(out / "run", out / "model.onnx")
    timings["evaluation and ONNX export"] = time.perf_counter() - started

    report = out / "report.md"
    report.write_text(_report(counts, summary, poses, walk_counts, labels, out / "gopro" / "dataset", timings,
                              training, scores))
    results = {"footsteps_kitti": counts, "telemetry": summary, "poses": poses, "footsteps_gopro": walk_counts,
               "labels": labels, "training": training, "scores": scores, "seconds": timings}
    (out / "demo.json").write_text(json.dumps(results, indent=2) + "\n")
    return report


def _report(counts: dict, summary: dict, poses: dict, walk_counts: dict, labels: dict, dataset: Path,
            timings: dict, training: dict, scores: dict) -> str:
    lengths = poses["path_length_m_by_source"]
    overlays = sorted((dataset / "overlays").glob("*.png"))
    shown = [overlays[len(overlays) // 4], overlays[(3 * len(overlays)) // 4]] if len(overlays) >= 2 else overlays
    skipped = {k: v for k, v in labels.items() if k not in ("selected", "done_before", "written", "up", "seconds")}
    lines = [
        "# egotrav demo report",
        "",
        "## Footsteps on KITTI odometry 06 (ground-truth poses)",
        "",
        f"Camera 0 at {KITTI_CAMERA_HEIGHT} m above the road, horizon 3 s, 3 prompts by farthest point sampling. "
        f"{counts['with_pose']} of {counts['frames']} frames have a pose; {counts['footsteps']} footsteps in all; "
        f"{counts['without_visible_footsteps']} frames (the last ones: no future pose far enough ahead) show none.",
        "",
        "![footsteps on KITTI frame 0](kitti/overlays/frame_000000.png)",
        "",
        "![footsteps on KITTI frame 5](kitti/overlays/frame_000005.png)",
        "",
        "Footsteps are coloured from near in time (yellow) to far (purple); white rings are the prompts.",
        "",
        "## GoPro walk telemetry",
        "",
        "| quantity | value |",
        "| --- | --- |",
        *[f"| {key} | {value} |" for key, value in summary.items()],
        "",
        "![telemetry](gopro/telemetry/telemetry.png)",
        "",
        "## GoPro walk: poses from the raw video, and its footsteps",
        "",
        f"COLMAP registered {poses['registered_keyframes']} of {poses['total_keyframes']} keyframes with no calibration "
        f"(estimated {poses['camera']['model']} lens, f = {poses['camera']['fx']:.1f} px); up from the "
        f"{poses['gravity_source']} ({poses['gravity_vs_ground_deg']:.1f} deg from the fitted ground plane). "
        f"Metric scale from {poses['scale_source']}: the walk is {poses['path_length_m']:.2f} m "
        f"(every source: " + ", ".join(f"{k} {v:.2f} m" for k, v in lengths.items()) + f"; the raw GPS track "
        f"{poses['gps_path_length_m']:.2f} m), and the camera is {poses['camera_height_m']:.2f} m above the ground.",
        "",
        "![trajectory](gopro/poses/trajectory.png)",
        "",
        f"{walk_counts['footsteps']} footsteps over {walk_counts['with_pose']} frames, with that measured height:",
        "",
        "![footsteps on GoPro frame 60](gopro/overlays/frame_000060.png)",
        "",
        "![footsteps on GoPro frame 200](gopro/overlays/frame_000200.png)",
        "",
        "## Automatic labels (GoPro keyframes)",
        "",
        f"{labels.get('written', 0)} of {labels['selected']} keyframes labelled with the classical prompt segmenter "
        f"and no semantic refinement; skipped: {skipped or 'none'}. Each picture: footsteps and prompts, the "
        "prompt mask, the label.",
        "",
        *[f"![automatic label {p.stem}](gopro/dataset/overlays/{p.name})\n" for p in shown],
        "## A from-scratch estimator trained on those labels",
        "",
        f"Segformer-b0 + 1x1 conv + sigmoid, random initialisation, binary cross-entropy, {training['epochs_run']} epochs "
        f"within the time budget on {training['train_samples']} samples ({training['val_samples']} for validation; keyframes "
        "within 1 s of a hand-labelled frame left out). A from-scratch model trained on one 10-second clip is not the "
        "paper's result: the paper fine-tunes an ADE20K-trained Segformer on 2 h 20 min of video.",
        "",
        "![training curve](run/curve.png)",
        "",
        "| labelled set | images | precision | recall | IoU | RMSE |",
        "| --- | --- | --- | --- | --- | --- |",
        *[f"| {name} | {s['images']} | {s['precision']:.3f} | {s['recall']:.3f} | {s['iou']:.3f} | {s['rmse']:.3f} |"
          for name, s in scores.items()],
        "",
        "Full reports with the best and worst images: [GoPro](eval_gopro/report.md), [CamVid](eval_camvid/report.md). "
        "The ONNX export is `model.onnx`.",
        "",
        "## Run time (this machine)",
        "",
        "| stage | seconds |",
        "| --- | --- |",
        *[f"| {stage} | {seconds:.2f} |" for stage, seconds in timings.items()],
        "",
        "Repeat on your own data: `egotrav footsteps --frames DIR_OR_VIDEO --trajectory poses.tum --calib camera.yaml "
        "--height 1.4 --horizon 3 --out footsteps.jsonl --overlays overlays/`, `egotrav telemetry VIDEO.MP4 --out DIR` "
        "and `egotrav poses VIDEO.MP4 --out DIR` (add `--height H` where the video has no IMU or GPS).",
        "",
    ]
    return "\n".join(lines)
