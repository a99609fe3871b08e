"""`egotrav map` and `egotrav navigate` on the bundled KITTI RGB-D frame, and their answers to bad input."""

import json
import shutil

import cv2
import numpy as np
import pytest

from egotrav.config import PlanConfig
from egotrav.deploy.mapfile import MapFile
from egotrav.deploy.planner import plan_path

from ..test_cli import egotrav


@pytest.fixture(scope="module")
def kitti_map(data_dir, tmp_path_factory):
    folder = data_dir / "kitti_depth"
    out = tmp_path_factory.mktemp("kitti") / "map"
    result = egotrav("map", "--rgbd", folder, "--calib", folder / "intrinsics.txt", "--depth-scale", 256,
                     "--traversability", folder / "traversability", "--size", 30, "--resolution", 0.1, "--out", out)
    assert result.returncode == 0, result.stderr
    return out


def test_map_writes_layers_and_pictures(kitti_map):
    assert MapFile.read(kitti_map)["geometric"].shape == (300, 300)
    for name in ("map.npz", "map.png", "elevation.png", "geometric.png", "semantic.png", "step.png", "map.json"):
        assert (kitti_map / name).is_file(), name
    summary = json.loads((kitti_map / "map.json").read_text())
    assert summary["semantic"] == "images" and -1.75 < summary["median_ground_elevation"] < -1.4


def test_navigate_writes_path_and_plan(kitti_map, tmp_path):
    result = egotrav("navigate", "--map", kitti_map, "--goal", "12,0", "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert plan["solved"] and plan["length"] >= 12.0 and plan["planner"] == "ompl.RRTstar"
    path = np.loadtxt(tmp_path / "path.csv", delimiter=",", skiprows=1)
    assert np.allclose(path[0], [0, 0], atol=1e-6) and np.allclose(path[-1], [12, 0], atol=1e-6)
    assert (tmp_path / "plan.png").is_file()


def test_kitti_plan_keeps_to_the_band_the_semantic_layer_prefers(kitti_map):
    """The real KITTI geometry with a semantic layer that calls the lane beside the robot's the sidewalk."""
    saved = MapFile.read(kitti_map)
    y = saved.grid.position_of(np.column_stack([np.zeros(300), np.arange(300)]))[:, 1]
    band = (y > 1.5) & (y < 3.0)
    saved.layers["semantic"] = np.where(band[None, :], 1.0, 0.25).repeat(300, axis=0).astype(np.float32)
    start, goal = np.array([7.0, 0.0]), np.array([14.0, 0.0])

    def in_band(plan) -> float:
        dense = np.concatenate([np.linspace(a, b, 50) for a, b in zip(plan.path[:-1], plan.path[1:])])
        return float(np.mean((dense[:, 1] > 1.5) & (dense[:, 1] < 3.0)))

    # Measured over OMPL seeds 1-8 at the default 200 iterations: 0.38-0.59 of the path in the band (at 400:
    # 0.49-0.58); the path must leave the straight line to reach the band and come back to the goal. Which
    # seed a test meets depends on the plans its process made before, so the bound sits below that spread;
    # a planner that ignored the semantic layer would keep the straight line, outside the band.
    plan = plan_path(saved, start, goal, PlanConfig())
    assert plan.solved and in_band(plan) > 0.3
    assert in_band(plan_path(saved, start, goal, PlanConfig(w_semantic=0.0))) < 0.05


def test_rgb_and_depth_of_different_sizes_are_one_sentence(data_dir, tmp_path):
    folder = tmp_path / "rgbd"
    shutil.copytree(data_dir / "kitti_depth", folder)
    depth = cv2.imread(str(folder / "depth" / "0000000005.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(folder / "depth" / "0000000005.png"), depth[:200])
    result = egotrav("map", "--rgbd", folder, "--calib", folder / "intrinsics.txt", "--out", tmp_path / "map")
    assert result.returncode == 2 and "must be pixel-aligned" in result.stderr
    assert "Traceback" not in result.stderr


def test_no_depth_in_the_map_and_goals_outside_it_are_one_sentence(data_dir, kitti_map, tmp_path):
    folder = data_dir / "kitti_depth"
    result = egotrav("map", "--rgbd", folder, "--calib", folder / "intrinsics.txt", "--depth-scale", 1e6,
                     "--out", tmp_path / "map")
    assert result.returncode == 2 and "no valid depth" in result.stderr
    result = egotrav("navigate", "--map", kitti_map, "--goal", "40,0", "--out", tmp_path / "plan")
    assert result.returncode == 2 and "outside the map" in result.stderr
    assert "Traceback" not in result.stderr


def test_several_frames_follow_their_poses(data_dir, tmp_path):
    folder = tmp_path / "rgbd"
    shutil.copytree(data_dir / "kitti_depth", folder)
    for sub in ("rgb", "depth"):
        shutil.copy(folder / sub / "0000000005.png", folder / sub / "0000000006.png")
    # TUM camera-to-world poses: the second camera 1 m further along its optical axis (z).
    (tmp_path / "poses.tum").write_text("0 0 0 0 0 0 0 1\n0.1 0 0 1 0 0 0 1\n")
    result = egotrav("map", "--rgbd", folder, "--calib", folder / "intrinsics.txt", "--depth-scale", 256,
                     "--poses", tmp_path / "poses.tum", "--size", 30, "--resolution", 0.1, "--out", tmp_path / "map")
    assert result.returncode == 0, result.stderr
    assert MapFile.read(tmp_path / "map").robot[:2] == pytest.approx([1.0, 0.0], abs=1e-6)
    assert json.loads((tmp_path / "map" / "map.json").read_text())["frames"] == 2
    single = egotrav("map", "--rgbd", folder, "--calib", folder / "intrinsics.txt", "--out", tmp_path / "none")
    assert single.returncode == 2 and "need --poses" in single.stderr


def test_no_path_is_written_as_unsolved_and_reported(tmp_path):
    geometric = np.ones((100, 100), np.float32)
    geometric[60:63, :] = 0.0  # a wall from side to side, 1 m ahead of the robot
    np.savez(tmp_path / "map.npz", geometric=geometric, semantic=np.ones_like(geometric), resolution=np.float64(0.05),
             origin=np.array([-2.5, -2.5]), robot=np.array([0.0, 0.0, 0.0]))
    result = egotrav("navigate", "--map", tmp_path, "--ahead", 2, "--iterations", 200, "--out", tmp_path / "plan")
    assert result.returncode == 2 and "no path" in result.stderr and "200 RRT* iterations" in result.stderr
    plan = json.loads((tmp_path / "plan" / "plan.json").read_text())
    assert plan["solved"] is False and plan["cost"] is None and plan["goal"] == [2.0, 0.0]
