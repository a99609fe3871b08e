import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from egotrav.errors import InputError
from egotrav.geometry import make_pose
from egotrav.io.trajectory import Trajectory, parse_up, read_kitti, read_orbslam3, read_trajectory, read_tum, write_tum


def random_trajectory(count=20, seed=0) -> Trajectory:
    rng = np.random.default_rng(seed)
    rotations = Rotation.from_rotvec(rng.normal(size=(count, 3))).as_matrix()
    return Trajectory(np.cumsum(rng.uniform(0.01, 0.2, count)), make_pose(rotations, rng.normal(size=(count, 3))))


def test_tum_round_trip_is_exact(tmp_path):
    trajectory = random_trajectory()
    write_tum(tmp_path / "t.tum", trajectory)
    again = read_tum(tmp_path / "t.tum")
    assert np.allclose(again.timestamps, trajectory.timestamps, atol=1e-12, rtol=0)
    assert np.allclose(again.poses, trajectory.poses, atol=1e-12)


def test_kitti_reads_the_bundled_ground_truth(kitti_dir):
    trajectory = read_kitti(kitti_dir / "poses.txt", kitti_dir / "times.txt")
    assert len(trajectory.timestamps) == 11
    assert np.allclose(trajectory.poses[0], np.eye(4), atol=1e-9)
    assert trajectory.positions[1] == pytest.approx([-1.401751e-02, -2.820321e-02, 1.198998e00])
    assert trajectory.up.tolist() == [0.0, -1.0, 0.0]


def test_kitti_needs_its_times_file(kitti_dir):
    with pytest.raises(InputError, match="--times"):
        read_trajectory(kitti_dir / "poses.txt", "kitti")


def test_orbslam3_nanosecond_timestamps_become_seconds(tmp_path):
    (tmp_path / "KeyFrameTrajectory.txt").write_text(
        "1403636579763555584 0 0 0 0 0 0 1\n1403636580263555584 1 0 0 0 0 0 1\n")
    trajectory = read_orbslam3(tmp_path / "KeyFrameTrajectory.txt")
    assert trajectory.timestamps[1] - trajectory.timestamps[0] == pytest.approx(0.5)


def test_interpolation_and_no_extrapolation():
    start, end = make_pose(np.eye(3), [0, 0, 0]), make_pose(Rotation.from_rotvec([0, 0, 1.0]).as_matrix(), [1, 0, 0])
    trajectory = Trajectory(np.array([10.0, 12.0]), np.stack([start, end]))
    pose = trajectory.interpolate([10.5])[0]
    assert pose[:3, 3] == pytest.approx([0.25, 0, 0])
    assert Rotation.from_matrix(pose[:3, :3]).as_rotvec() == pytest.approx([0, 0, 0.25])
    assert trajectory.covers([9.99, 10.0, 12.0, 12.01]).tolist() == [False, True, True, False]
    with pytest.raises(InputError, match="does not extrapolate"):
        trajectory.interpolate([12.5])


@pytest.mark.parametrize("text, message", [
    ("0 0 0 0 0 0 0 1\n1 nan 0 0 0 0 0 1\n", "non-finite"),
    ("0 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", "not sorted"),
    ("0 0 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n", "twice"),
    ("0 0 0 0 0 0 0 0\n", "invalid quaternion"),
    ("0 0 0 0 0 0 1\n", "has 7 numbers"),
    ("0 0 0 zero 0 0 0 1\n", "not a number"),
    ("# only a comment\n", "no TUM trajectory lines"),
])
def test_bad_trajectories_get_one_sentence(tmp_path, text, message):
    (tmp_path / "bad.tum").write_text(text)
    with pytest.raises(InputError, match=message):
        read_tum(tmp_path / "bad.tum")


def test_parse_up():
    assert parse_up("0,-2,0").tolist() == [0.0, -1.0, 0.0]
    for text in ("0,0", "a,b,c", "0,0,0"):
        with pytest.raises(InputError, match="--up"):
            parse_up(text)


def test_up_from_gravity_recovers_a_tilted_world():
    from egotrav.io.trajectory import up_from_gravity
    from egotrav.synthetic import SyntheticWalk

    walk = SyntheticWalk(duration=2.0)
    truth = walk.trajectory()
    tilt = Rotation.from_rotvec([0.4, -0.3, 1.0]).as_matrix()  # an SfM world with no notion of up
    tilted = Trajectory(truth.timestamps, np.einsum("ij,njk->nik", make_pose(tilt, np.zeros(3)), truth.poses))
    gravity = np.einsum("nji,j->ni", truth.poses[:, :3, :3], [0.0, 0.0, -1.0])  # down, in each camera
    up, spread = up_from_gravity(tilted, truth.timestamps, gravity)
    assert np.allclose(up, tilt @ [0.0, 0.0, 1.0], atol=1e-9)
    assert spread < 1e-6
    with pytest.raises(InputError, match="do not overlap"):
        up_from_gravity(tilted, truth.timestamps + 100, gravity)
