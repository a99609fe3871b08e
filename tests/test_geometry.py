import numpy as np
from scipy.spatial.transform import Rotation

from egotrav.geometry import (
    farthest_point_sampling,
    interpolate_poses,
    invert_pose,
    make_pose,
    rotation_between,
    rotations_to_quaternions,
)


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
