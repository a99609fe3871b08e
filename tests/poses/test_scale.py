"""Gravity and scale estimators on the synthetic walk, where every answer is known exactly."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from egotrav.errors import InputError
from egotrav.geometry import fit_ground_plane, make_pose
from egotrav.geometry import EARTH_RADIUS, gps_to_local
from egotrav.io.imu import ImuSamples
from egotrav.config import PosesConfig
from egotrav.poses.scale import (
    camera_from_imu,
    height_excursion,
    height_spread,
    scale_from_gps,
    scale_from_height,
    scale_from_imu,
    similarity,
    track_slope_deg,
    track_up,
)
from egotrav.synthetic import SIDEWALK_TOP, SyntheticWalk

SCALE = 0.37  # SfM units are arbitrary: the synthetic walk is shrunk by this much, then recovered


@pytest.fixture(scope="module")
def walk():
    return SyntheticWalk(duration=6.0, fps=5.0)


def sidewalk_points(count=400, seed=0):
    rng = np.random.default_rng(seed)
    ground = np.column_stack([rng.uniform(-1, 12, count), rng.uniform(-0.9, 1.9, count), np.full(count, SIDEWALK_TOP)])
    clutter = rng.uniform([-1, -5, 0.5], [12, 6, 3], (count // 4, 3))  # walls, cars, trees above the ground
    return np.vstack([ground, clutter])


def test_ground_plane_and_height_scale_are_exact(walk):
    trajectory = walk.trajectory()
    tilt = Rotation.from_rotvec([0.2, -0.5, 0.9]).as_matrix()  # an SfM world with no notion of up
    cameras = SCALE * trajectory.positions @ tilt.T
    plane = fit_ground_plane(SCALE * sidewalk_points() @ tilt.T, cameras)
    assert np.allclose(plane.normal, tilt @ [0, 0, 1], atol=1e-9)
    heights = trajectory.positions[:, 2] - SIDEWALK_TOP  # the camera height with its 2 cm bob
    assert scale_from_height(walk.camera_height, plane, cameras) == pytest.approx(
        walk.camera_height / (SCALE * np.median(heights)), rel=1e-9)
    assert scale_from_height(walk.camera_height, plane, cameras) == pytest.approx(1 / SCALE, rel=0.01)


def test_the_height_along_the_track_sees_a_scale_that_changes_along_it(walk):
    tilt = Rotation.from_rotvec([0.2, -0.5, 0.9]).as_matrix()
    points, walked = sidewalk_points(2000), walk.trajectory().positions
    limit, windows = PosesConfig().max_height_spread, PosesConfig().height_windows

    def spread(cameras):
        mapped = SCALE * cameras @ tilt.T
        return height_spread(mapped, SCALE * points @ tilt.T, fit_ground_plane(SCALE * points @ tilt.T, mapped),
                             windows)

    assert spread(walked) < 0.03  # the 2 cm bob and the random ground points
    along = (walked[:, 0] - walked[0, 0]) / np.ptp(walked[:, 0])
    for drift, seen in ((0.1, False), (0.4, True)):  # the map's scale grows by `drift` from start to end
        drifted = walked.copy()
        drifted[:, 2] = SIDEWALK_TOP + (walked[:, 2] - SIDEWALK_TOP) * (1 + drift * along)
        assert (spread(drifted) > limit) == seen
    assert height_spread(walked, points[:10], fit_ground_plane(points, walked), windows) is None  # too few points


def test_the_height_excursion_sees_a_folded_stretch_and_not_a_stair(walk):
    """Heights in any unit: the check is a fraction of the camera height."""
    config = PosesConfig()
    times = np.arange(0.0, 20.0, 0.2)
    bob = SCALE * (walk.camera_height + 0.02 * np.sin(2 * np.pi * 2 * times))
    assert height_excursion(times, bob, config.height_excursion_window_s) < 0.05
    stair = bob + SCALE * 0.3 * np.clip(times - 8, 0, 4)  # 1.2 m climbed in 4 s, then level again
    assert height_excursion(times, stair, config.height_excursion_window_s) < config.max_height_excursion
    folded = bob.copy()
    folded[50:60] -= SCALE * 2.6 * np.sin(np.linspace(0, np.pi, 10))  # ten cameras dipping 2.6 m, as mapped
    assert height_excursion(times, folded, config.height_excursion_window_s) > config.max_height_excursion
    order = np.random.default_rng(0).permutation(len(times))  # the keyframes in any order
    assert height_excursion(times[order], folded[order], 5.0) == height_excursion(times, folded, 5.0)
    assert height_excursion(times[:2], bob[:2], 5.0) is None


def test_ground_plane_refuses_without_points():
    with pytest.raises(InputError, match="too few"):
        fit_ground_plane(np.zeros((2, 3)), np.ones((5, 3)))


def test_gps_scale_recovers_the_factor_whatever_the_heading(walk):
    trajectory = walk.trajectory()
    heading = Rotation.from_rotvec([0, 0, 2.1]).as_matrix()
    east_north = (trajectory.positions @ heading.T)[:, :2]
    lat0, lon0 = 33.1, -117.3
    lat = lat0 + np.degrees(east_north[:, 1] / EARTH_RADIUS)
    lon = lon0 + np.degrees(east_north[:, 0] / (EARTH_RADIUS * np.cos(np.radians(lat0))))
    assert np.allclose(gps_to_local(lat, lon), east_north - east_north[0], atol=1e-3)
    scale = scale_from_gps(trajectory.timestamps, SCALE * trajectory.positions, trajectory.timestamps, lat, lon)
    assert scale == pytest.approx(1 / SCALE, rel=1e-4)


def test_similarity_inverts_a_known_transform():
    source = np.random.default_rng(3).normal(size=(30, 2))
    rotation = Rotation.from_rotvec([0, 0, -0.7]).as_matrix()[:2, :2]
    scale, found, shift = similarity(source, 2.5 * source @ rotation.T + [4.0, -1.0])
    assert scale == pytest.approx(2.5) and np.allclose(found, rotation) and np.allclose(shift, [4, -1])
    # In 3D, as two chunks' shared keyframes are fitted.
    source = np.random.default_rng(4).normal(size=(30, 3))
    rotation = Rotation.from_rotvec([0.2, -0.1, 1.3]).as_matrix()
    scale, found, shift = similarity(source, 0.8 * source @ rotation.T + [1.0, 2.0, -3.0])
    assert scale == pytest.approx(0.8) and np.allclose(found, rotation) and np.allclose(shift, [1, 2, -3])


def test_imu_scale_and_bias_from_the_exact_imu(walk):
    trajectory = walk.trajectory()
    imu = walk.imu()
    bias = np.array([0.05, -0.1, 0.08])
    biased = type(imu)(imu.t, imu.accel + bias, imu.gyro)
    shrunk = make_pose(trajectory.poses[:, :3, :3], SCALE * trajectory.positions)
    result = scale_from_imu(trajectory.timestamps, shrunk, biased)
    assert result.scale == pytest.approx(1 / SCALE, rel=0.01)
    assert np.allclose(result.accel_bias, bias, atol=0.02)
    assert result.intervals == len(trajectory.timestamps) - 1


def test_the_track_alone_gives_up(walk):
    tilt = Rotation.from_rotvec([0.2, -0.5, 0.9]).as_matrix()  # an SfM world with no notion of up
    poses = walk.poses(walk.frame_times)
    poses[:, :3, :] = tilt @ poses[:, :3, :]
    up = track_up(walk.frame_times, poses, prior_weight=0.1)
    assert np.degrees(np.arccos(up @ tilt @ [0, 0, 1])) < 0.2


def test_track_slope_is_the_climb_over_the_distance():
    travelled = np.linspace(0, 10, 20)
    positions = np.column_stack([travelled, np.zeros(20), np.zeros(20)])
    assert track_slope_deg(positions, 1.6 + travelled * np.tan(np.radians(4.0))) == pytest.approx(4.0)
    assert track_slope_deg(positions, np.full(20, 1.6)) == pytest.approx(0.0)


def test_the_imu_mounting_comes_back_from_the_gyroscope():
    walk = SyntheticWalk(duration=6.0, fps=10.0)

    def rotation(t):  # the walk's camera, also turning about its own axes as a robot's does
        wobble = np.column_stack([0.3 * np.sin(t), 0.2 * np.cos(1.3 * t), 0.1 * np.sin(0.7 * t)])
        return Rotation.from_matrix(walk.rotation(t)) * Rotation.from_rotvec(wobble)

    times, t = walk.frame_times, np.arange(0, 6.0, 1 / 200)
    poses = walk.poses(times)
    poses[:, :3, :3] = rotation(times).as_matrix()
    rates = (rotation(t - 1e-5).inv() * rotation(t + 1e-5)).as_rotvec() / 2e-5  # body rates, camera axes
    mount = Rotation.from_euler("xyz", [90, 0, -90], degrees=True).as_matrix()  # camera_from_imu
    imu = ImuSamples(t, np.zeros((len(t), 3)), rates @ mount)  # each row R^T w: in the IMU's axes
    found, residual = camera_from_imu(times, poses, imu, span_s=1.0)
    assert np.degrees(Rotation.from_matrix(found.T @ mount).magnitude()) < 0.1 and residual < 0.05
    with pytest.raises(InputError, match="turns too little"):
        camera_from_imu(times, walk.poses(times), imu, span_s=1.0)  # the walk alone barely turns
