"""egotrav poses end to end on real frames (KITTI 06 with ground truth), and its refusals."""

import json

import cv2
import numpy as np
import pytest

from egotrav.config import PosesConfig
from egotrav.errors import InputError
from egotrav.io.calibration import read_calibration
from egotrav.io.trajectory import read_kitti, read_tum
from egotrav.poses.pipeline import run_poses


@pytest.fixture(scope="module")
def kitti_poses(kitti_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("kitti_poses")
    report = run_poses(kitti_dir / "image_0", out, PosesConfig(keyframes_per_second=20), calib=kitti_dir / "calib.txt",
                       calib_format="kitti", height=1.65, scale="height", times=kitti_dir / "times.txt")
    return out, report


def test_kitti_trajectory_is_metric_and_matches_ground_truth(kitti_poses, kitti_dir):
    out, report = kitti_poses
    ours = read_tum(out / "trajectory.tum")
    truth = read_kitti(kitti_dir / "poses.txt", kitti_dir / "times.txt")
    assert report["registered_keyframes"] == report["total_keyframes"] == 11
    assert np.allclose(ours.timestamps, truth.timestamps)
    steps, true_steps = (np.linalg.norm(np.diff(p, axis=0), axis=1) for p in (ours.positions, truth.positions))
    assert steps.sum() == pytest.approx(true_steps.sum(), rel=0.03)  # the scale from a 1.65 m camera height
    assert np.abs(steps - true_steps).max() < 0.05
    # World z is up: the car drives level, its median height over the fitted ground plane is the given 1.65 m.
    assert np.ptp(ours.positions[:, 2]) < 0.1 and np.median(ours.positions[:, 2]) == pytest.approx(1.65, abs=0.02)
    assert report["camera_height_m"] == pytest.approx(1.65)
    forward = ours.poses[:, :3, 2]  # the camera's optical axis in the world
    assert np.abs(forward[:, 2]).max() < 0.05


def test_kitti_outputs_are_readable(kitti_poses):
    out, report = kitti_poses
    assert read_calibration(out / "camera.yaml").camera.fx == pytest.approx(707.0912)
    assert (out / "points.ply").read_text().startswith("ply\nformat ascii 1.0\nelement vertex")
    saved = json.loads((out / "poses.json").read_text())
    for key in ("scale_source", "scale_m_per_unit", "scale_estimates_m_per_unit", "camera_height_m", "gravity_source",
                "reprojection_error_px", "registered_keyframes", "total_keyframes", "seconds"):
        assert key in saved
    assert saved["gravity_source"] == "ground plane under the walk"
    assert cv2.imread(str(out / "trajectory.png")) is not None


def test_refusals_are_one_sentence(kitti_dir, tmp_path):
    with pytest.raises(InputError, match="no metric scale available"):
        run_poses(kitti_dir / "image_0", tmp_path / "a", PosesConfig(keyframes_per_second=20),
                  calib=kitti_dir / "calib.txt", times=kitti_dir / "times.txt")
    with pytest.raises(InputError, match="only 3 keyframes"):
        run_poses(kitti_dir / "image_0", tmp_path / "b", PosesConfig(keyframes_per_second=3),
                  calib=kitti_dir / "calib.txt", height=1.65, times=kitti_dir / "times.txt")
    with pytest.raises(InputError, match="--scale imu needs a video with IMU telemetry"):
        run_poses(kitti_dir / "image_0", tmp_path / "c", PosesConfig(keyframes_per_second=20),
                  calib=kitti_dir / "calib.txt", height=1.65, scale="imu", times=kitti_dir / "times.txt")


def test_a_still_camera_gives_no_keyframes_beyond_the_first(tmp_path):
    from egotrav.io.video import ImageFolderFrames
    from egotrav.poses.keyframes import select_keyframes

    image = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    image = cv2.GaussianBlur(image, (5, 5), 2)
    (tmp_path / "frames").mkdir()
    for index in range(10):
        cv2.imwrite(str(tmp_path / "frames" / f"{index:03d}.png"), image)
    keyframes = select_keyframes(ImageFolderFrames(tmp_path / "frames", fps=10), tmp_path / "keyframes", 5, 1.0)
    assert [k.index for k in keyframes] == [0]


@pytest.fixture(scope="module")
def gopro_poses(gopro_video, tmp_path_factory):
    out = tmp_path_factory.mktemp("gopro_poses")
    return out, run_poses(gopro_video, out, PosesConfig())


def test_gopro_walk_gets_an_imu_scaled_gravity_aligned_trajectory(gopro_poses):
    out, report = gopro_poses
    assert report["registered_keyframes"] == report["total_keyframes"] == 53
    assert report["scale_source"] == "imu" and report["scale_sources_consistent"]
    lengths = report["path_length_m_by_source"]
    assert abs(lengths["imu"] / lengths["gps"] - 1) < 0.10
    assert 1.4 < report["camera_height_m"] < 1.9  # cadence and GPS suggest about 1.7 m
    # Gravity turned by the stabilisation (IORI) agrees with the reconstruction to about 0.6 degrees (1.7 without).
    assert report["gravity_spread_deg"] < 1.2 and report["gravity_vs_ground_deg"] < 3
    camera = read_calibration(out / "camera.yaml").camera
    assert camera.model == "kannala_brandt" and 340 < camera.fx < 410


def test_gopro_footsteps_land_on_the_hand_labelled_sidewalk(gopro_poses, gopro_video, data_dir, tmp_path):
    from egotrav.annotate.footsteps import read_footsteps, run_footsteps
    from egotrav.config import FootstepsConfig

    out, report = gopro_poses
    config = FootstepsConfig(height=report["camera_height_for_footsteps_m"], horizon=3.0)
    run_footsteps(gopro_video, out / "trajectory.tum", out / "camera.yaml", tmp_path / "footsteps.jsonl", config)
    records = {r["frame"]: r for r in read_footsteps(tmp_path / "footsteps.jsonl")}
    for frame in (60, 200):
        label = cv2.imread(str(data_dir / f"gopro_max_walk/labels/labels/frame_{frame:03d}.png"), cv2.IMREAD_GRAYSCALE)
        u, v = np.round(np.array(records[frame]["pixels"])).astype(int).T
        assert len(u) >= 5
        assert np.mean(label[v, u] == 255) >= 0.9
        for pu, pv in records[frame]["prompts"]:
            assert label[round(pv), round(pu)] == 255


def test_a_finished_keyframe_selection_is_reused(kitti_dir, tmp_path):
    from egotrav.io.video import ImageFolderFrames
    from egotrav.poses.keyframes import select_keyframes

    frames = ImageFolderFrames(kitti_dir / "image_0", times=kitti_dir / "times.txt")
    first = select_keyframes(frames, tmp_path, 5, 1.0)
    marker = tmp_path / first[0].name
    marker.write_bytes(marker.read_bytes())  # a reuse must not rewrite the images
    stamp = marker.stat().st_mtime_ns
    assert select_keyframes(frames, tmp_path, 5, 1.0) == first
    assert marker.stat().st_mtime_ns == stamp
    assert select_keyframes(frames, tmp_path, 20, 1.0) != first  # other settings: selected again


def test_gopro_automatic_labels_against_the_hand_labels(gopro_poses, gopro_video, data_dir, tmp_path):
    from egotrav.annotate.pipeline import run_annotate
    from egotrav.config import load_profile

    out, _ = gopro_poses
    (tmp_path / "frames.txt").write_text("60\n200\n")
    summary = run_annotate(gopro_video, tmp_path / "data", load_profile("urban"), poses=out,
                           select=f"list:{tmp_path / 'frames.txt'}")
    assert summary["written"] == 2
    for frame in (60, 200):
        truth = cv2.imread(str(data_dir / f"gopro_max_walk/labels/labels/frame_{frame:03d}.png"), cv2.IMREAD_GRAYSCALE)
        label = cv2.imread(str(tmp_path / f"data/labels/frame_{frame:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
        valid, walkable = truth != 128, truth == 255
        assert (label & walkable & valid).sum() / ((label | walkable) & valid).sum() > 0.85
