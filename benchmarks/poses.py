"""Pose quality and speed on the bundled recordings (prints numbers; asserts nothing).

KITTI 06 (frames 0-10, calibration given, --scale height with H = 1.65 m) against its ground truth:
absolute trajectory error after a rigid alignment, and the scale error. The GoPro MAX walk (no
calibration): every scale source side by side, the IMU-scaled length against GPS, the implied camera
height, and the run time.

    .venv/bin/python benchmarks/poses.py [--out out/benchmarks/poses]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from egotrav.config import PosesConfig
from egotrav.io.trajectory import read_kitti, read_tum
from egotrav.poses.pipeline import run_poses

DATA = Path(__file__).resolve().parents[1] / "data"


def umeyama(source: np.ndarray, target: np.ndarray, with_scale: bool):
    """target ~ s R source + t (least squares); s = 1 when with_scale is False."""
    mean_s, mean_t = source.mean(0), target.mean(0)
    u, d, vt = np.linalg.svd((target - mean_t).T @ (source - mean_s) / len(source))
    sign = np.diag([1.0, 1.0, np.sign(np.linalg.det(u) * np.linalg.det(vt))])
    rotation = u @ sign @ vt
    scale = np.trace(np.diag(d) @ sign) / np.mean(np.sum((source - mean_s) ** 2, 1)) if with_scale else 1.0
    return scale, rotation, mean_t - scale * rotation @ mean_s


def kitti(out: Path) -> dict:
    folder = DATA / "kitti06"
    started = time.perf_counter()
    report = run_poses(folder / "image_0", out, PosesConfig(keyframes_per_second=20), calib=folder / "calib.txt",
                       calib_format="kitti", height=1.65, scale="height", times=folder / "times.txt")
    seconds = time.perf_counter() - started
    ours = read_tum(out / "trajectory.tum")
    truth = read_kitti(folder / "poses.txt", folder / "times.txt")
    index = np.searchsorted(truth.timestamps, ours.timestamps)
    gt = truth.positions[index]
    scale, rotation, shift = umeyama(ours.positions, gt, with_scale=True)
    _, rigid_rotation, rigid_shift = umeyama(ours.positions, gt, with_scale=False)
    ate = np.sqrt(np.mean(np.sum((ours.positions @ rigid_rotation.T + rigid_shift - gt) ** 2, axis=1)))
    length = float(np.sum(np.linalg.norm(np.diff(gt, axis=0), axis=1)))
    return {"registered": f"{report['registered_keyframes']}/{report['total_keyframes']}",
            "scale_error_pct": 100 * (1 / scale - 1), "ate_rigid_m": float(ate), "path_m": length,
            "ate_pct_of_path": 100 * float(ate) / length, "seconds": seconds}


def gopro(out: Path) -> dict:
    started = time.perf_counter()
    report = run_poses(DATA / "gopro_max_walk" / "max-heromode.mp4", out, PosesConfig(), height=1.7, scale="imu")
    seconds = time.perf_counter() - started
    lengths = report["path_length_m_by_source"]
    return {"registered": f"{report['registered_keyframes']}/{report['total_keyframes']}",
            "path_m_by_scale_source": lengths, "gps_track_length_m": report["gps_path_length_m"],
            "imu_vs_gps_fit_pct": 100 * (lengths["imu"] / lengths["gps"] - 1),
            "imu_vs_gps_track_pct": 100 * (lengths["imu"] / report["gps_path_length_m"] - 1),
            "camera_height_from_imu_m": report["camera_height_m"],
            "gravity_vs_ground_deg": report["gravity_vs_ground_deg"], "focal_px": report["camera"]["fx"],
            "distortion": report["camera"]["distortion"], "seconds": seconds}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/benchmarks/poses"))
    args = parser.parse_args()
    results = {"machine": f"{platform.processor() or platform.machine()}, {__import__('os').cpu_count()} cores",
               "kitti06": kitti(args.out / "kitti06"), "gopro_max_walk": gopro(args.out / "gopro")}
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
