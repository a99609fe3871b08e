"""Time to integrate one 640x360 RGB-D frame into the 400 x 400 grid map (10 m, 0.025 m), prints numbers only.

The frame is the bundled ORFD off-road frame (dense depth, 83 % valid) resized to 640x360, with a
per-pixel traversability image, integrated from a moving pose so every update also recentres the map.
The camera sees the ground from 5.5 m ahead, so the map is centred 8 m in front of it (x 3..13 m): a
robot-centred 10 m map would hold none of it, as on the paper's robot a much lower camera would.
Reported separately: the integration (points, binning, max, semantic sums) and the derived layers
(slope, step, roughness, geometric and semantic over the footprint), median of repeated runs.

    .venv/bin/python benchmarks/gridmap.py [--repeats 50]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from egotrav.camera import CameraModel
from egotrav.config import MapConfig
from egotrav.deploy.gridmap import GridMap, level_camera_pose
from egotrav.io.depth import read_depth
from egotrav.io.calibration import read_calibration

DATA = Path(__file__).resolve().parents[1] / "data" / "orfd"
WIDTH, HEIGHT = 640, 360


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    full = read_calibration(DATA / "calib.txt").camera
    depth = read_depth(next((DATA / "depth").glob("*.png")), 256)
    scale = WIDTH / depth.shape[1]
    camera = CameraModel(full.fx * scale, full.fy * scale, full.cx * scale, full.cy * scale)
    depth = cv2.resize(depth, (WIDTH, HEIGHT), interpolation=cv2.INTER_NEAREST)
    semantic = np.random.default_rng(0).random((HEIGHT, WIDTH), dtype=np.float32)
    ahead = np.array([8.0, 0.0])
    grid = GridMap(MapConfig(), center=tuple(ahead))
    pose = level_camera_pose()
    inside = grid.integrate(depth, camera, pose, semantic)  # warm-up, and the rays are cached per camera
    integrate, derive = [], []
    for step in range(args.repeats):
        pose[:2, 3] = [0.05 * step, 0.0]
        began = time.perf_counter()
        grid.move_to(tuple(pose[:2, 3] + ahead))
        grid.integrate(depth, camera, pose, semantic)
        middle = time.perf_counter()
        grid.layers()
        integrate.append(1000 * (middle - began))
        derive.append(1000 * (time.perf_counter() - middle))
    valid = int(np.isfinite(depth).sum())
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs; map {grid.grid.cells}x{grid.grid.cells} cells of {grid.grid.resolution} m")
    print(f"frame {WIDTH}x{HEIGHT}: {valid} valid depths, {inside} inside the map")
    print(f"integrate one frame:  median {statistics.median(integrate):.2f} ms (min {min(integrate):.2f})")
    print(f"derived layers:       median {statistics.median(derive):.2f} ms (min {min(derive):.2f})")
    total = [a + b for a, b in zip(integrate, derive)]
    print(f"frame + layers:       median {statistics.median(total):.2f} ms -> {1000 / statistics.median(total):.0f} Hz")


if __name__ == "__main__":
    main()
