"""Pose quality and speed of `egotrav poses` at default flags on every bundled clip (prints numbers; asserts
nothing), and how its time grows with the number of keyframes.

- KITTI 06 (11 frames) and kitti_turn (51 frames, a 98-degree turn), calibration given, --height 1.65:
  ATE after a rigid alignment as a share of the path, and the scale error, against ground truth.
- The GoPro MAX walk, nothing given: IMU-scaled length against the GPS fit and the raw GPS track.
- The same walk re-encoded at 640x360 with no telemetry track, as a video and as an image folder, with
  --height set to the camera height the IMU run measured: length against the IMU run's.
- Seconds per keyframe for the first third, two thirds and all of the walk's frames (image folders at
  full size, --height): how the time grows toward an hour-long walk.

    .venv/bin/python benchmarks/poses.py [--out out/benchmarks/poses] [--skip-growth]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import cv2
import numpy as np

from egotrav.config import PosesConfig
from egotrav.io.recording import Recording
from egotrav.io.trajectory import read_kitti, read_tum
from egotrav.io.video import VideoFrames, write_video
from egotrav.poses.pipeline import run_poses

DATA = Path(__file__).resolve().parents[1] / "data"
WALK = DATA / "gopro_max_walk" / "max-heromode.mp4"


def rigid_ate_and_scale(out: Path, folder: Path) -> dict:
    """ATE after a rigid alignment (as % of the path) and the scale error (%) against KITTI's ground truth."""
    ours, truth = read_tum(out / "trajectory.tum"), read_kitti(folder / "poses.txt", folder / "times.txt")
    gt = truth.positions[np.searchsorted(truth.timestamps, ours.timestamps - 1e-6)]
    centred, centred_gt = ours.positions - ours.positions.mean(0), gt - gt.mean(0)
    u, d, vt = np.linalg.svd(centred_gt.T @ centred)
    sign = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    ate = np.sqrt(np.mean(np.sum((centred @ (u @ sign @ vt).T - centred_gt) ** 2, axis=1)))
    path = float(np.sum(np.linalg.norm(np.diff(gt, axis=0), axis=1)))
    scale = np.trace(np.diag(d) @ sign) / np.sum(centred**2)
    return {"ate_pct_of_path": round(100 * ate / path, 3), "scale_error_pct": round(100 * (1 / scale - 1), 2),
            "path_m": round(path, 1)}


def summary(report: dict) -> dict:
    return {"registered": f"{report['registered_keyframes']}/{report['total_keyframes']}",
            "mapper": report["mapper"], "failed_checks": report["failed_checks"],
            "seconds": round(report["seconds"], 1), "seconds_by_step": report["seconds_by_step"]}


def kitti(name: str, out: Path) -> dict:
    folder = DATA / name
    report = run_poses(Recording(path=folder / "image_0", times=folder / "times.txt"), out, PosesConfig(),
                       calib=folder / "calib.txt", height=1.65)
    return {**summary(report), **rigid_ate_and_scale(out, folder)}


def gopro(out: Path) -> tuple[dict, dict]:
    report = run_poses(Recording(path=WALK), out, PosesConfig())
    lengths = report["path_length_m_by_source"]
    return report, {**summary(report), "length_m": round(report["path_length_m"], 2),
                    "imu_vs_gps_fit_pct": round(100 * (lengths["imu"] / lengths["gps"] - 1), 1),
                    "imu_vs_gps_track_pct": round(100 * (lengths["imu"] / report["gps_path_length_m"] - 1), 1),
                    "camera_height_m": round(report["camera_height_m"], 3)}


def no_telemetry(out: Path, imu_run: dict) -> dict:
    """The walk re-encoded at 640x360 without its telemetry, as a video and as an image folder."""
    video = VideoFrames(WALK)
    images = [cv2.resize(frame.image, (640, 360), interpolation=cv2.INTER_AREA) for frame in video]
    out.mkdir(parents=True, exist_ok=True)
    write_video(images, out / "walk_640x360.mp4", video.fps)
    (out / "frames").mkdir(exist_ok=True)
    for index, image in enumerate(images):
        cv2.imwrite(str(out / "frames" / f"{index:06d}.png"), image)
    results = {}
    for name, recording in (("video", Recording(path=out / "walk_640x360.mp4")),
                            ("image folder", Recording(path=out / "frames", fps=video.fps))):
        report = run_poses(recording, out / name.replace(" ", "_"), PosesConfig(), height=imu_run["camera_height_m"])
        results[name] = {**summary(report), "length_m": round(report["path_length_m"], 2),
                         "vs_imu_run_pct": round(100 * (report["path_length_m"] / imu_run["path_length_m"] - 1), 1)}
    return results


def growth(out: Path, height: float) -> list[dict]:
    """Seconds per keyframe for growing prefixes of the walk (full-size image folders, --height)."""
    video = VideoFrames(WALK)
    frames = out / "frames"
    frames.mkdir(parents=True, exist_ok=True)
    for frame in video:
        cv2.imwrite(str(frames / f"{frame.index:06d}.png"), frame.image)
    rows = []
    for share in (1 / 3, 2 / 3, 1.0):
        count = round(share * 315)
        prefix = out / f"first_{count}"
        (prefix / "images").mkdir(parents=True, exist_ok=True)
        for index in range(count):
            target = prefix / "images" / f"{index:06d}.png"
            if not target.exists():
                os.link(frames / f"{index:06d}.png", target)
        started = time.perf_counter()
        report = run_poses(Recording(path=prefix / "images", fps=video.fps), prefix / "poses", PosesConfig(), height=height)
        seconds = time.perf_counter() - started
        rows.append({"frames": count, "keyframes": report["total_keyframes"], "seconds": round(seconds, 1),
                     "seconds_per_keyframe": round(seconds / report["total_keyframes"], 2),
                     "seconds_by_step": report["seconds_by_step"]})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/benchmarks/poses"))
    parser.add_argument("--skip-growth", action="store_true", help="Leave out the keyframe-count runs.")
    args = parser.parse_args()
    results = {"machine": f"{platform.machine()}, {os.cpu_count()} cores"}
    results["kitti06"] = kitti("kitti06", args.out / "kitti06")
    results["kitti_turn"] = kitti("kitti_turn", args.out / "kitti_turn")
    imu_run, results["gopro_max_walk"] = gopro(args.out / "gopro")
    results["walk without telemetry"] = no_telemetry(args.out / "no_telemetry", imu_run)
    if not args.skip_growth:
        results["growth"] = growth(args.out / "growth", imu_run["camera_height_m"])
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
