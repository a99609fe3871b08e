"""RRT*'s path cost after its iterations against the optimum of the same cost on the 8-connected grid.

Maps: the bundled KITTI frame (30 m at 0.1 m, semantic layer from its hand-drawn traversability image),
the bundled ORFD frame (10 m at 0.025 m, centred 8 m ahead of the camera, geometric layer only), both
levelled by their ground planes (`egotrav map --up ground`), and two
synthetic 10 m maps at 0.025 m (a wall to go round; a road beside a sidewalk). Each has a few start-goal
pairs; the reference is Dijkstra (scipy) over the same per-cell costs. An 8-connected grid path is not
the continuous optimum (it can be up to 8 % longer), so a ratio below 1 is possible. Prints numbers only.

    .venv/bin/python benchmarks/planner.py [--iterations N]
"""

from __future__ import annotations

import argparse
import os
import platform
from pathlib import Path

import cv2
import numpy as np

from egotrav.camera import CameraModel
from egotrav.config import MapConfig, PlanConfig
from egotrav.deploy.gridmap import GridMap, ground_up, level_camera_pose
from egotrav.io.depth import read_depth
from egotrav.deploy.mapfile import Grid, MapFile
from egotrav.deploy.planner import grid_optimum, plan_path
from egotrav.io.calibration import read_calibration

DATA = Path(__file__).resolve().parents[1] / "data"


def real_map(folder: str, config: MapConfig, center: tuple[float, float], semantic: bool) -> MapFile:
    root = DATA / folder
    calib = root / ("intrinsics.txt" if (root / "intrinsics.txt").is_file() else "calib.txt")
    camera: CameraModel = read_calibration(calib).camera
    depth_path = next((root / "depth").glob("*.png"))
    depth = read_depth(depth_path, 256)
    values = None
    if semantic:
        values = cv2.imread(str(root / "traversability" / depth_path.name), cv2.IMREAD_GRAYSCALE).astype(np.float32) / 255
    grid = GridMap(config, center=center)
    grid.integrate(depth, camera, level_camera_pose(ground_up(depth, camera, config)), values)
    return MapFile(grid.grid, grid.layers(), np.array([*grid.grid.centre, 0.0]))


def synthetic_map(kind: str) -> MapFile:
    geometric, semantic = np.ones((400, 400), np.float32), np.ones((400, 400), np.float32)
    if kind == "wall":
        geometric[180:220, 100:300] = 0.0
    else:  # road (0.25) with a sidewalk band (1) and grass (0.5) beyond
        semantic[:, :240] = 0.25
        semantic[:, 320:] = 0.5
    return MapFile(Grid(400, 0.025, np.zeros(2)), {"geometric": geometric, "semantic": semantic}, np.zeros(3))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=PlanConfig().iterations)
    args = parser.parse_args()
    cases = {
        "KITTI 30 m / 0.1 m": (real_map("kitti_depth", MapConfig(size=30, resolution=0.1), (0, 0), True),
                               [((0, 0), (12, 0)), ((7, 0), (14, -1)), ((0, 0), (14, 8))]),
        "ORFD 10 m / 0.025 m": (real_map("orfd", MapConfig(), (8, 0), False),
                                [((4, 0), (12, 0)), ((4, -2), (12, 2)), ((6, 3), (12, -3))]),
        "synthetic wall": (synthetic_map("wall"), [((1, 5), (9, 5)), ((1, 2), (9, 8))]),
        "synthetic road + sidewalk": (synthetic_map("road"), [((0.5, 5), (9.5, 5)), ((1, 1), (9, 9))]),
    }
    config = PlanConfig(iterations=args.iterations)
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs; RRT* {args.iterations} iterations; weights "
          f"length {config.w_length}, geometric {config.w_geometric}, semantic {config.w_semantic}")
    print(f"{'map':28s} {'start -> goal':24s} {'RRT* cost':>10s} {'optimum':>9s} {'ratio':>7s} {'RRT* s':>7s} {'Dijkstra s':>10s}")
    ratios = []
    for name, (layers, pairs) in cases.items():
        for start, goal in pairs:
            optimum = grid_optimum(layers, np.array(start, float), np.array(goal, float), config)
            plan = plan_path(layers, np.array(start, float), np.array(goal, float), config)
            ratio = plan.cost / optimum.cost if plan.solved and optimum.solved else float("nan")
            ratios.append(ratio)
            print(f"{name:28s} {str(start) + ' -> ' + str(goal):24s} {plan.cost:10.3f} {optimum.cost:9.3f} "
                  f"{ratio:7.3f} {plan.time_s:7.2f} {optimum.time_s:10.2f}")
    finite = [r for r in ratios if np.isfinite(r)]
    print(f"within 5 %: {sum(r <= 1.05 for r in finite)} of {len(ratios)}; worst ratio {max(finite):.3f}, "
          f"median {float(np.median(finite)):.3f}")


if __name__ == "__main__":
    main()
