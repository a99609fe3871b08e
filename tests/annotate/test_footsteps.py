import json

import cv2
import numpy as np
import pytest

from egotrav.annotate.footsteps import footsteps_in_frame, read_footsteps, run_footsteps
from egotrav.io.posed import PosedRecording
from egotrav.io.recording import Recording
from egotrav.config import FootstepsConfig
from egotrav.errors import InputError
from egotrav.io.calibration import read_calibration
from egotrav.io.trajectory import read_kitti, read_tum, write_tum
from egotrav.synthetic import SIDEWALK, SyntheticWalk

KITTI_HEIGHT = 1.65
#: The lane ahead in KITTI 06 frames 0-10, traced by eye on frame 0 (u, v): kerb on the left, parked cars right.
KITTI_ROAD = np.array([[430, 369], [800, 369], [640, 200], [575, 200]], dtype=np.float32)


@pytest.fixture(scope="module")
def walk():
    return SyntheticWalk(duration=4.0)


def test_synthetic_footsteps_fall_on_the_sidewalk_at_the_rendered_depth(walk):
    config = FootstepsConfig(height=walk.camera_height, horizon=3.0, prompts=3)
    trajectory = walk.trajectory()
    checked = 0
    for index in (0, 5, 10):
        t = walk.frame_times[index]
        steps = footsteps_in_frame(trajectory, walk.camera, index, t, config)
        frame = walk.render(t)
        u, v = np.round(steps.pixels).astype(int).T
        assert len(steps.pixels) >= 5
        assert np.all(frame.semantic[v, u] == SIDEWALK)
        # The camera bobs 2 cm about its mean height, so footsteps sit within a few per cent of the surface.
        assert np.allclose(frame.depth[v, u], steps.depths, rtol=0.05)
        assert len(steps.prompts) == 3 and all(any(np.allclose(p, q) for q in steps.pixels) for p in steps.prompts)
        assert np.all(np.diff(steps.times) > 0)
        checked += len(steps.pixels)
    assert checked > 30


def test_footsteps_behind_or_under_the_camera_are_dropped(walk):
    config = FootstepsConfig(height=walk.camera_height, horizon=3.0, min_depth=0.3)
    steps = footsteps_in_frame(walk.trajectory(), walk.camera, 0, 0.0, config)
    assert steps.depths.min() >= 0.3
    # Walking backwards: the same footsteps are all behind the camera.
    reverse = walk.trajectory()
    turned = reverse.poses.copy()
    turned[:, :3, :3] = turned[:, :3, :3] @ np.diag([-1.0, 1.0, -1.0])
    behind = footsteps_in_frame(type(reverse)(reverse.timestamps, turned, reverse.up), walk.camera, 0, 0.0, config)
    assert len(behind.pixels) == 0 and len(behind.prompts) == 0


def kitti_reference(kitti_dir, frame: int, horizon: float) -> np.ndarray:
    """Footsteps of one KITTI frame straight from the raw text files, with nothing of egotrav."""
    poses = np.loadtxt(kitti_dir / "poses.txt").reshape(-1, 3, 4)
    times = np.loadtxt(kitti_dir / "times.txt")
    projection = np.array([float(v) for v in (kitti_dir / "calib.txt").read_text().splitlines()[0].split()[1:]]).reshape(3, 4)
    # KITTI's rotations are orthonormal to about 1e-6; take the nearest rotation, as any pose library does.
    left, _, right = np.linalg.svd(poses[frame, :, :3])
    rotation, centre = left @ right, poses[frame, :, 3]
    pixels = []
    for j in np.flatnonzero((times >= times[frame]) & (times <= times[frame] + horizon)):
        ground = poses[j, :, 3] + np.array([0.0, KITTI_HEIGHT, 0.0])  # KITTI's y points down
        point = rotation.T @ (ground - centre)
        if point[2] <= 0.3:
            continue
        u, v, w = projection @ np.append(point, 1.0)
        if 0 <= u / w <= 1225 and 0 <= v / w <= 369:
            pixels.append((u / w, v / w))
    return np.array(pixels).reshape(-1, 2)


def test_kitti_footsteps_match_an_independent_computation_and_fall_on_the_road(kitti_dir):
    trajectory = read_kitti(kitti_dir / "poses.txt", kitti_dir / "times.txt")
    camera = read_calibration(kitti_dir / "calib.txt", "kitti").camera.with_size(1226, 370)
    config = FootstepsConfig(height=KITTI_HEIGHT, horizon=3.0)
    total = 0
    for frame, t in enumerate(trajectory.timestamps):
        steps = footsteps_in_frame(trajectory, camera, frame, t, config)
        reference = kitti_reference(kitti_dir, frame, 3.0)
        assert steps.pixels.shape == reference.shape
        assert np.abs(steps.pixels - reference).max(initial=0) < 1e-6
        for u, v in steps.pixels:
            assert cv2.pointPolygonTest(KITTI_ROAD, (float(u), float(v)), False) > 0
        total += len(steps.pixels)
    assert total >= 20


def test_run_footsteps_streams_jsonl_overlays_and_counts_skipped_frames(walk, tmp_path):
    folder = walk.write(tmp_path / "walk")
    # Keep only the first half of the trajectory: the later frames have no pose and are skipped.
    full = read_tum(folder / "trajectory.tum")
    half = type(full)(full.timestamps[:20], full.poses[:20], full.up)
    write_tum(tmp_path / "half.tum", half)
    config = FootstepsConfig(height=walk.camera_height, horizon=1.0)
    recording = Recording(path=folder / "images", times=folder / "times.txt", trajectory=tmp_path / "half.tum",
                          calibration=folder / "camera.yaml")
    counts = run_footsteps(PosedRecording.open(recording), tmp_path / "out/footsteps.jsonl", config, overlays=tmp_path / "overlays")
    assert counts.frames == 40 and counts.with_pose == 20 and counts.skipped_no_pose == 20
    records = read_footsteps(tmp_path / "out/footsteps.jsonl")
    assert [r["frame"] for r in records] == list(range(20))
    assert set(records[0]) == {"frame", "timestamp", "pixels", "depths", "prompts"}
    assert len(records[0]["pixels"]) == len(records[0]["depths"]) and len(records[0]["prompts"]) == 3
    assert counts.footsteps == sum(len(r["pixels"]) for r in records)
    assert len(list((tmp_path / "overlays").glob("*.png"))) == 20
    saved = (tmp_path / "out/footsteps.config.yaml").read_text()
    assert "horizon: 1.0" in saved and "height: 1.36" in saved


def test_a_calibration_for_other_frames_is_refused(walk, tmp_path):
    folder = SyntheticWalk(duration=0.3, width=160, height=120).write(tmp_path / "small")
    other = walk.write(tmp_path / "walk")
    with pytest.raises(InputError, match="is for 320x240 images but the frames are 160x120"):
        run_footsteps(PosedRecording.open(Recording(path=folder / "images", times=folder / "times.txt", trajectory=folder / "trajectory.tum",
                                calibration=other / "camera.yaml")), tmp_path / "f.jsonl", FootstepsConfig(height=1.36))


def test_a_trajectory_on_another_clock_is_refused(walk, tmp_path):
    folder = SyntheticWalk(duration=0.5).write(tmp_path / "walk")
    late = read_tum(folder / "trajectory.tum")
    write_tum(tmp_path / "late.tum", type(late)(late.timestamps + 1000, late.poses, late.up))
    with pytest.raises(InputError, match="covers none of the 5 frames"):
        run_footsteps(PosedRecording.open(Recording(path=folder / "images", times=folder / "times.txt", trajectory=tmp_path / "late.tum",
                                calibration=folder / "camera.yaml")), tmp_path / "f.jsonl", FootstepsConfig(height=1.36))


def test_up_comes_from_the_gopro_gravity_vector_when_the_video_has_one(gopro_video, tmp_path):
    from egotrav.camera import CameraModel
    from egotrav.geometry import make_pose
    from egotrav.io.calibration import Calibration, write_orbslam3
    from egotrav.io.trajectory import Trajectory

    # A world that is the first camera frame, walking straight ahead: up must come out near -y (camera up).
    times = np.linspace(0.0, 10.4, 53)
    poses = make_pose(np.tile(np.eye(3), (len(times), 1, 1)), np.column_stack([0 * times, 0 * times, 1.2 * times]))
    write_tum(tmp_path / "walk.tum", Trajectory(times, poses))
    write_orbslam3(tmp_path / "camera.yaml", Calibration(CameraModel(420.0, 420.0, 424.0, 240.0, width=848, height=480)),
                   fps=29.97)
    counts = run_footsteps(PosedRecording.open(Recording(path=gopro_video, trajectory=tmp_path / "walk.tum",
                                     calibration=tmp_path / "camera.yaml")), tmp_path / "f.jsonl", FootstepsConfig(height=1.7))
    assert "GoPro gravity" in counts.up
    up = np.array(json.loads(counts.up.split(" from ")[0]))
    assert up[1] < -0.98 and up[2] < -0.05  # camera up, tilted back: the camera looks slightly down
    assert counts.with_pose == 312 and counts.skipped_no_pose == 3
