"""egotrav poses at default flags on every bundled clip and on copies a new user would bring (re-encoded with
no telemetry, as an image folder, in a ROS bag), against ground truth where it exists; and its self-checks.

The bounds on measured quality: poses repeat byte for byte on this machine (test_repeatable.py), so each
input has one value here, written beside its bound. Before that (COLMAP numbering images by thread and
seeding RANSAC from the clock), four runs of the GoPro walk gave camera heights of 1.663-1.681 m and paths
of 12.41-12.47 m. The bounds leave room for another CPU's floating point or another COLMAP build, which
move the same input by about that much, and sit far from what a broken reconstruction gives.

kitti_turn (51 frames, a 98-degree turn) at default flags is measured by benchmarks/poses.py instead (54 s of
COLMAP here, where CI's 20 minutes are spent): KITTI 06 and the walk keep default flags gated in the suite."""

import json

import cv2
import numpy as np
import pytest

from egotrav.config import PosesConfig
from egotrav.errors import InputError
from egotrav.io.calibration import read_calibration
from egotrav.io.recording import Recording
from egotrav.io.trajectory import read_kitti, read_tum
from egotrav.poses.pipeline import run_poses
from egotrav.io.posed import PosedRecording
from egotrav.io.poses_report import PosesReport

from ..test_cli import assert_one_sentence, egotrav

KITTI_HEIGHT = 1.65  # camera 0 above the road (KITTI's set-up)


#: The re-encoded copies' size: at 640x360 the phone copy's mapping took 88 s of the suite, at 424x240 42 s on
#: a quiet 2-core machine.
PHONE_SIZE = (424, 240)


@pytest.fixture(scope="module")
def phone_walk(gopro_video, tmp_path_factory):
    """The walk as a phone or an editor would hand it over: PHONE_SIZE, re-encoded, no telemetry track
    (walk.mp4); and the same frames as an image folder (frames/). Its folder and frame rate."""
    from egotrav.io.video import VideoFrames, write_video

    video, folder = VideoFrames(gopro_video), tmp_path_factory.mktemp("phone_walk")
    images = [cv2.resize(frame.image, PHONE_SIZE, interpolation=cv2.INTER_AREA) for frame in video]
    write_video(images, folder / "walk.mp4", video.fps)
    (folder / "frames").mkdir()
    for index, image in enumerate(images):
        cv2.imwrite(str(folder / "frames" / f"{index:06d}.png"), image)
    return folder, video.fps


def kitti_recording(folder):
    return Recording(path=folder / "image_0", times=folder / "times.txt")


def errors_against_truth(out, folder) -> tuple[float, float, float]:
    """Against KITTI's ground truth: ATE after a rigid alignment as a fraction of the path, the scale error,
    and the ATE after a similarity alignment (the shape alone) as a fraction of the path."""
    ours, truth = read_tum(out / "trajectory.tum"), read_kitti(folder / "poses.txt", folder / "times.txt")
    gt = truth.positions[np.searchsorted(truth.timestamps, ours.timestamps - 1e-6)]
    centred, centred_gt = ours.positions - ours.positions.mean(0), gt - gt.mean(0)
    u, d, vt = np.linalg.svd(centred_gt.T @ centred)
    sign = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    rotation = u @ sign @ vt
    ate = np.sqrt(np.mean(np.sum((centred @ rotation.T - centred_gt) ** 2, axis=1)))
    scale = np.trace(np.diag(d) @ sign) / np.sum(centred**2)
    shape = np.sqrt(np.mean(np.sum((scale * centred @ rotation.T - centred_gt) ** 2, axis=1)))
    path = np.sum(np.linalg.norm(np.diff(gt, axis=0), axis=1))
    return ate / path, 1 / scale - 1, shape / path


def test_kitti_at_default_flags_is_metric_and_matches_ground_truth(kitti_poses, kitti_dir):
    out, report = kitti_poses
    assert report.registered_keyframes == report.total_keyframes == 11  # a short clip takes every frame
    ate, scale_error, _ = errors_against_truth(out, kitti_dir)
    assert ate < 0.01 and abs(scale_error) < 0.03  # measured 0.17 % of the path and +0.52 %
    ours = read_tum(out / "trajectory.tum")
    # World z is up: the car drives level, its median height over the fitted ground plane is the given 1.65 m.
    assert np.ptp(ours.positions[:, 2]) < 0.1 and np.median(ours.positions[:, 2]) == pytest.approx(1.65, abs=0.02)
    assert np.abs(ours.poses[:, 2, 2]).max() < 0.05  # the optical axis stays horizontal
    assert report.failed_checks is None and report.mapper == "incremental"


def test_a_poses_folder_says_how_it_was_made(kitti_poses, kitti_dir):
    out, report = kitti_poses
    saved = json.loads((out / "poses.json").read_text())
    assert saved["recording"] == {"path": str((kitti_dir / "image_0").resolve()),
                                  "times": str((kitti_dir / "times.txt").resolve())}
    assert "acceptable" in saved["mapper_reason"]
    # No gravity, one scale, a given camera; and 11 keyframes over 1 s: the ground under the first ones is never
    # in view (the runs of keyframes had 0, 11 and 230 ground points near them, 20 needed in two).
    assert {name for name, check in saved["checks"].items() if check["passed"] is None} == {
        "gravity_spread", "scale_sources", "camera_estimate", "imu_vs_video", "height_along_track"}
    assert saved["gravity_source"].startswith("the camera track")
    assert read_calibration(out / "camera.yaml").camera.fx == pytest.approx(707.0912)
    assert (out / "points.ply").read_text().startswith("ply\nformat ascii 1.0\nelement vertex")
    assert cv2.imread(str(out / "trajectory.png")) is not None
    # A later verb needs only the folder: the frames, their clock and the height come with it.
    posed = PosedRecording.open(poses=out)
    assert posed.recording.times == (kitti_dir / "times.txt").resolve() and posed.height == KITTI_HEIGHT


def test_a_stretch_of_cameras_folded_below_the_rest_makes_mapping_try_again():
    """What mapping judges a reconstruction by (its badness, above 1: the next seed) sees a fold that the
    slope, the ground's support and the step consistency let through: 100 keyframes walked 0.25 m apart at
    1.6 m over a ground of points, then ten of them dipping 2.6 m, as mapped on a chunk of the 8x walk."""
    from egotrav.camera import CameraModel
    from egotrav.geometry import make_pose
    from egotrav.io.trajectory import Trajectory
    from egotrav.poses.keyframes import Keyframe
    from egotrav.poses.pipeline import _badness
    from egotrav.poses.sfm import SfmResult

    config, rng, count = PosesConfig(), np.random.default_rng(0), 100
    ground = np.column_stack([rng.uniform(-2, 27, 3000), rng.uniform(-3, 3, 3000), np.zeros(3000)])
    keyframes = [Keyframe(i, 0.2 * i, f"{i:06d}.png", 20.0) for i in range(count)]

    def badness(heights: np.ndarray) -> float:
        cameras = np.column_stack([0.25 * np.arange(count), np.zeros(count), heights])
        result = SfmResult([k.name for k in keyframes], make_pose(np.tile(np.eye(3), (count, 1, 1)), cameras),
                           CameraModel(300, 300, 320, 180, "pinhole", width=640, height=360), ground, np.zeros((3000, 3), np.uint8),
                           np.ones(3000, bool), 0.5, count, count)
        track = Trajectory(0.2 * np.arange(count), result.world_from_camera, source="COLMAP")
        return _badness(result, track, np.array([0.0, 0.0, 1.0]), None, keyframes, config)

    level = np.full(count, 1.6)
    folded = level.copy()
    folded[50:60] -= 2.6 * np.sin(np.linspace(0, np.pi, 10))
    assert badness(level) < 0.5
    assert badness(folded) > 1


def test_denser_keyframes_are_tried_before_another_mapper(kitti_dir, tmp_path):
    # The six keyframes the global mapper takes over (test_repeatable.py), but the retry takes every frame (10 a second, twice the 5 asked for) first
    # (one seed each: the six fail with every seed).
    config = PosesConfig(min_keyframes=3, mapping_attempts=1)
    report = run_poses(kitti_recording(kitti_dir), tmp_path, config, calib=kitti_dir / "calib.txt", height=KITTI_HEIGHT)
    assert report.mapper == "incremental" and report.total_keyframes == report.registered_keyframes == 11
    retry = report.keyframe_retry
    assert retry["keyframes_per_second"] == 10.0 and retry["reason"].startswith("incremental 0/6")
    assert "retried on 11 denser keyframes" in retry["reason"]
    assert json.loads((tmp_path / "poses.json").read_text())["keyframe_retry"] == retry
    assert len(list((tmp_path / "keyframes_denser").glob("*.png"))) == 11
    ate, scale_error, _ = errors_against_truth(tmp_path, kitti_dir)
    assert ate < 0.01 and abs(scale_error) < 0.05


def test_refusals_are_one_sentence(kitti_dir, tmp_path):
    recording = kitti_recording(kitti_dir)
    with pytest.raises(InputError, match="no metric scale available"):
        run_poses(recording, tmp_path / "a", PosesConfig(), calib=kitti_dir / "calib.txt")
    with pytest.raises(InputError, match="only 3 keyframes"):
        run_poses(recording, tmp_path / "b", PosesConfig(keyframes_per_second=3, min_keyframes=3),
                  calib=kitti_dir / "calib.txt", height=1.65)
    with pytest.raises(InputError, match="--scale imu needs IMU data"):
        run_poses(recording, tmp_path / "c", PosesConfig(), calib=kitti_dir / "calib.txt", height=1.65, scale="imu")
    for height in (-1.65, 0.0, float("nan")):
        with pytest.raises(InputError, match="--height must be the camera's height"):
            run_poses(recording, tmp_path / "d", PosesConfig(), height=height, scale="height")
    with pytest.raises(InputError, match="--imu-topic reads a ROS bag"):
        run_poses(recording.model_copy(update={"imu_topic": "/imu"}), tmp_path / "e", PosesConfig(), height=1.65)


def test_a_failed_check_is_written_said_and_refused_downstream(tmp_path):
    # A camera 3 m up is no walker's: the result is written, one sentence names the check, exit status 2. On the
    # synthetic walk (3 s, 320x240, 15 frames): KITTI 06 took twice as long.
    from egotrav.synthetic import SyntheticWalk

    walk = SyntheticWalk(duration=3.0, fps=5.0).write(tmp_path / "walk")
    result = egotrav("poses", walk / "images", "--times", walk / "times.txt", "--calib", walk / "camera.yaml",
                     "--height", 3, "--out", tmp_path / "poses")
    assert_one_sentence(result, "camera_height 3 m", "0.8-2.2 m")
    assert (tmp_path / "poses/trajectory.tum").is_file()
    assert PosesReport.read(tmp_path / "poses").checks["camera_height"].passed is False
    footsteps = ["footsteps", "--poses", tmp_path / "poses", "--out", tmp_path / "f.jsonl"]
    assert_one_sentence(egotrav(*footsteps), "failed 1 self-check", "--accept-failed-checks")
    assert_one_sentence(egotrav("annotate", "--poses", tmp_path / "poses", "--out", tmp_path / "data"),
                        "failed 1 self-check")
    accepted = egotrav(*footsteps, "--accept-failed-checks")
    assert accepted.returncode == 0, accepted.stderr
    assert len((tmp_path / "f.jsonl").read_text().splitlines()) == 15


def test_gopro_walk_gets_an_imu_scaled_gravity_aligned_trajectory(gopro_poses):
    out, report = gopro_poses
    assert report["registered_keyframes"] == report["total_keyframes"] == 53
    assert report["scale_source"] == "imu" and report["scale_sources_consistent"]
    lengths = report["path_length_m_by_source"]
    assert abs(lengths["imu"] / lengths["gps"] - 1) < 0.10  # measured -6.0 % (12.47 m against 13.26 m)
    assert 1.4 < report["camera_height_m"] < 1.9  # measured 1.68 m; cadence and GPS suggest about 1.7 m
    # Gravity turned by the stabilisation (IORI) agrees with the reconstruction to 0.63 degrees (1.7 without);
    # the ground plane's normal is 1.1 degrees from it.
    assert report["gravity_spread_deg"] < 1.2 and report["gravity_vs_ground_deg"] < 3
    # The image's own turning rate from the gyroscope explains the reconstruction's turning (0.24 deg).
    assert report["checks"]["imu_vs_video"]["value"] < 0.5
    assert report["failed_checks"] is None
    camera = read_calibration(out / "camera.yaml").camera
    assert camera.model == "kannala_brandt" and 340 < camera.fx < 410  # measured 374 px


def test_a_walk_without_telemetry_gets_the_imu_runs_length_from_its_height(phone_walk, gopro_poses, tmp_path):
    # The same walk as an image folder (at 640x360) measured +1.3 %; image folders are mapped by the KITTI
    # tests, so the folder copy is not mapped again here (92 s of the suite).
    folder, _ = phone_walk
    _, imu_run = gopro_poses
    report = run_poses(Recording(path=folder / "walk.mp4"), tmp_path, PosesConfig(), height=imu_run["camera_height_m"])
    assert report.registered_keyframes >= 0.95 * report.total_keyframes
    # Measured +0.6 % against the IMU run (+2.6 % at 640x360): another encoding gives other features, so the
    # lengths differ by more than the repeatability of one input.
    assert report.path_length_m == pytest.approx(imu_run["path_length_m"], rel=0.05)
    assert report.failed_checks is None and report.imu == "none"
    ours = read_tum(tmp_path / "trajectory.tum")
    assert np.ptp(ours.positions[:, 2]) < 0.2  # level over the flat sidewalk


def test_other_frames_with_the_poses_must_keep_their_clock(phone_walk, gopro_poses):
    """The poses of the GoPro clip go with the same frames as an image folder on the same clock; on another
    clock (the folder read at twice the rate) every frame would meet the wrong pose, so that is refused."""
    folder, fps = phone_walk
    out, _ = gopro_poses
    same = PosesReport.read(out).applied_to(Recording(path=folder / "frames", fps=fps))
    assert same.path == folder / "frames" and same.trajectory == out / "trajectory.tum"
    with pytest.raises(InputError, match="does not keep its clock"):
        PosesReport.read(out).applied_to(Recording(path=folder / "frames", fps=2 * fps))


def test_a_bag_gives_frames_imu_and_its_mounting(bag_poses, gopro_poses, tmp_path):
    from .bags import EPOCH

    out, report = bag_poses
    assert report.scale_source == "imu" and "/tf_static imu_link -> camera_optical" in report.imu
    # Against the GoPro run over the same span of the walk: measured -1.8 % (5.92 m against 6.02 m).
    ours, gopro = read_tum(out / "trajectory.tum"), read_tum(gopro_poses[0] / "trajectory.tum")
    span = (gopro.timestamps >= ours.timestamps[0] - EPOCH - 1e-3) & (gopro.timestamps <= ours.timestamps[-1] - EPOCH + 1e-3)
    assert report.path_length_m == pytest.approx(np.linalg.norm(np.diff(gopro.positions[span], axis=0), axis=1).sum(),
                                                 rel=0.05)
    assert report.recording.image_topic == "/camera/image_raw"
    # The topics are remembered: footsteps read the bag from the poses folder alone.
    footsteps = egotrav("footsteps", "--poses", out, "--out", tmp_path / "f.jsonl")
    assert footsteps.returncode == 0, footsteps.stderr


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


def test_gopro_footsteps_land_on_the_hand_labelled_sidewalk(gopro_poses, data_dir, tmp_path):
    from egotrav.annotate.footsteps import read_footsteps, run_footsteps
    from egotrav.config import FootstepsConfig

    out, _ = gopro_poses
    run_footsteps(PosedRecording.open(poses=out), tmp_path / "footsteps.jsonl", FootstepsConfig(horizon=3.0))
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


def test_gopro_automatic_labels_against_the_hand_labels(gopro_poses, data_dir, tmp_path):
    from egotrav.annotate.pipeline import run_annotate
    from egotrav.config import load_profile

    out, _ = gopro_poses
    (tmp_path / "frames.txt").write_text("60\n200\n")
    summary = run_annotate(PosedRecording.open(poses=out), tmp_path / "data", load_profile("urban"),
                           select=f"list:{tmp_path / 'frames.txt'}")
    assert summary.written == 2
    for frame in (60, 200):
        truth = cv2.imread(str(data_dir / f"gopro_max_walk/labels/labels/frame_{frame:03d}.png"), cv2.IMREAD_GRAYSCALE)
        label = cv2.imread(str(tmp_path / f"data/labels/frame_{frame:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
        valid, walkable = truth != 128, truth == 255
        # Measured 0.884 (frame 60) and 0.927 (frame 200), the same in every run since the poses repeat; the
        # four differing pre-fix trajectories above gave these values too, and two CI runs saw 0.836 from a
        # state that was not reproduced. Against the hand labels' convention the labels follow the visible
        # concrete (README), which 0.85 allows; a label that floods the road or misses the path does not.
        assert (label & walkable & valid).sum() / ((label | walkable) & valid).sum() > 0.85
