"""`egotrav demo`: the bundled samples through every stage built so far, and a report to read.

Today: footsteps on the KITTI frames with their ground-truth poses, and the GoPro walk's telemetry.
Later stages (poses from the video, labels, training, evaluation, map and plan) join as they land.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from egotrav.annotate.footsteps import run_footsteps
from egotrav.config import FootstepsConfig
from egotrav.errors import InputError
from egotrav.io.gopro import run_telemetry

#: The repository's bundled sample data (see data/README.md for sources and licences).
DEFAULT_DATA = Path(__file__).resolve().parents[2] / "data"
#: KITTI's camera 0 is about 1.65 m above the road (KITTI set-up description).
KITTI_CAMERA_HEIGHT = 1.65


def run_demo(out: Path, data: Path | None = None) -> Path:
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

    report = out / "report.md"
    report.write_text(_report(counts, summary, timings))
    (out / "demo.json").write_text(json.dumps({"footsteps": counts, "telemetry": summary, "seconds": timings}, indent=2) + "\n")
    return report


def _report(counts: dict, summary: dict, timings: dict) -> str:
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
        "## Run time (this machine)",
        "",
        "| stage | seconds |",
        "| --- | --- |",
        *[f"| {stage} | {seconds:.2f} |" for stage, seconds in timings.items()],
        "",
        "Repeat on your own data: `egotrav footsteps --frames DIR_OR_VIDEO --trajectory poses.tum --calib camera.yaml "
        "--height 1.4 --horizon 3 --out footsteps.jsonl --overlays overlays/` and `egotrav telemetry VIDEO.MP4 --out DIR`.",
        "",
    ]
    return "\n".join(lines)
