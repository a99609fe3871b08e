import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from egotrav.errors import InputError
from egotrav.geometry import (
    farthest_point_sampling,
    interpolate_poses,
    interpolate_rotations,
    invert_pose,
    make_pose,
    quaternions_to_rotations,
    rotation_between,
    rotations_to_quaternions,
    rotations_to_rotvecs,
    rotvecs_to_rotations,
)

#: Random rotations, and those where the formulas change branch: half turns about each axis and between axes,
#: the identity, and turns too small for the plain formulas.
ROTATIONS = Rotation.concatenate([
    Rotation.random(500, random_state=1),
    Rotation.from_rotvec(np.array([[np.pi, 0, 0], [0, np.pi, 0], [0, 0, np.pi], [np.pi / 2**0.5, -np.pi / 2**0.5, 0],
                                   [3.14159, 0, 0], [0, 0, 0], [1e-9, 0, 0], [0, 3e-5, -2e-5], [0.2, -0.1, 0.05]])),
])


def test_quaternions_rotation_vectors_and_slerp_agree_with_scipy():
    """egotrav's numpy rotations (a robot's install has no SciPy) against SciPy's own, to rounding."""
    matrices, quat, rotvec = ROTATIONS.as_matrix(), ROTATIONS.as_quat(), ROTATIONS.as_rotvec()
    assert np.abs(quaternions_to_rotations(quat) - matrices).max() < 1e-14
    assert np.abs(quaternions_to_rotations(3 * quat) - matrices).max() < 1e-14  # normalised first
    assert np.abs(rotations_to_quaternions(matrices) - np.where(quat[:, 3:] < 0, -quat, quat)).max() < 1e-14
    assert np.abs(rotvecs_to_rotations(rotvec) - matrices).max() < 1e-14
    assert np.abs(rotations_to_rotvecs(matrices) - rotvec).max() < 1e-12
    times = np.cumsum(np.random.default_rng(0).uniform(0.01, 1.0, len(matrices)))
    query = np.concatenate([times[:1], np.random.default_rng(1).uniform(times[0], times[-1], 2000), times[-1:]])
    expected = Slerp(times, ROTATIONS)(query).as_matrix()
    assert np.abs(interpolate_rotations(times, matrices, query) - expected).max() < 1e-12


def test_rotations_refuse_what_names_no_rotation():
    with pytest.raises(InputError, match="zero length or is not a number"):
        quaternions_to_rotations(np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]]))
    with pytest.raises(InputError, match="zero length or is not a number"):
        quaternions_to_rotations(np.array([np.nan, 0.0, 0.0, 1.0]))
    with pytest.raises(InputError, match="strictly increasing"):
        interpolate_rotations(np.array([0.0, 1.0, 1.0]), ROTATIONS[:3].as_matrix(), np.array([0.5]))


def test_invert_pose_is_the_matrix_inverse():
    pose = make_pose(Rotation.from_rotvec([0.3, -0.2, 1.1]).as_matrix(), [1.0, -2.0, 0.5])
    assert np.allclose(invert_pose(pose), np.linalg.inv(pose))


def test_interpolation_halfway_is_half_the_rotation_and_the_midpoint():
    start = make_pose(np.eye(3), [0, 0, 0])
    end = make_pose(Rotation.from_rotvec([0, 0, np.pi / 2]).as_matrix(), [2, 4, -6])
    middle = interpolate_poses(np.array([0.0, 1.0]), np.stack([start, end]), np.array([0.5]))[0]
    assert np.allclose(middle[:3, 3], [1, 2, -3])
    assert np.allclose(Rotation.from_matrix(middle[:3, :3]).as_rotvec(), [0, 0, np.pi / 4])


def test_quaternions_are_canonical_with_non_negative_w():
    quat = rotations_to_quaternions(Rotation.from_rotvec([[0, 0, 3.0], [0, 0, -3.0]]).as_matrix())
    assert np.all(quat[:, 3] >= 0)


def test_rotation_between_maps_a_onto_b_including_opposites():
    for a, b in [([0, 0, 1], [0, -1, 0]), ([1, 2, 3], [-3, 0.5, 1]), ([0, 0, 1], [0, 0, -1]), ([1, 0, 0], [1, 0, 0])]:
        rotation = rotation_between(a, b)
        assert np.allclose(rotation @ (np.array(a) / np.linalg.norm(a)), np.array(b) / np.linalg.norm(b))
        assert np.isclose(np.linalg.det(rotation), 1.0)


def test_farthest_point_sampling_spreads_prompts_over_a_crowded_track():
    # Footsteps crowd far away (top of the image): FPS must not pick three from the crowd.
    near = np.array([[100.0, 400.0], [100.0, 300.0]])
    crowd = np.column_stack([np.full(20, 100.0), np.linspace(200, 190, 20)])
    chosen = farthest_point_sampling(np.vstack([near, crowd]), 3)
    assert chosen[0] == 0
    assert 1 in chosen
    assert sum(index >= 2 for index in chosen) == 1


def test_farthest_point_sampling_returns_all_when_there_are_few():
    assert farthest_point_sampling(np.zeros((2, 2)), 3).tolist() == [0, 1]
