"""Rigid-body helpers shared by every stage: poses, quaternions, SLERP, up-vector alignment, sampling."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


def make_pose(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Stack rotations (N x 3 x 3) and translations (N x 3) into homogeneous poses (N x 4 x 4)."""
    rotation = np.asarray(rotation, dtype=float)
    translation = np.asarray(translation, dtype=float)
    poses = np.zeros(rotation.shape[:-2] + (4, 4))
    poses[..., :3, :3] = rotation
    poses[..., :3, 3] = translation
    poses[..., 3, 3] = 1.0
    return poses


def invert_pose(pose: np.ndarray) -> np.ndarray:
    """Inverse of one or many rigid transforms, without a general matrix inverse."""
    rotation_t = np.swapaxes(pose[..., :3, :3], -1, -2)
    translation = -np.einsum("...ij,...j->...i", rotation_t, pose[..., :3, 3])
    return make_pose(rotation_t, translation)


def transform_points(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply one 4 x 4 pose to N x 3 points."""
    return points @ pose[:3, :3].T + pose[:3, 3]


def quaternions_to_rotations(quat_xyzw: np.ndarray) -> np.ndarray:
    """Unit quaternions in (x, y, z, w) order, as TUM files store them, to rotation matrices."""
    return Rotation.from_quat(quat_xyzw).as_matrix()


def rotations_to_quaternions(rotation: np.ndarray) -> np.ndarray:
    """Rotation matrices to (x, y, z, w) quaternions with w >= 0, so written files are canonical."""
    quat = Rotation.from_matrix(rotation).as_quat()
    return np.where(quat[..., 3:4] < 0, -quat, quat)


def interpolate_poses(times: np.ndarray, poses: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Poses at `query` times: positions linear, rotations by SLERP. `query` must lie inside `times`."""
    slerp = Slerp(times, Rotation.from_matrix(poses[:, :3, :3]))
    positions = np.stack([np.interp(query, times, poses[:, i, 3]) for i in range(3)], axis=-1)
    return make_pose(slerp(query).as_matrix(), positions)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction a onto direction b (3 x 3)."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    axis = np.cross(a, b)
    sin, cos = np.linalg.norm(axis), float(np.dot(a, b))
    if sin < 1e-12:
        if cos > 0:
            return np.eye(3)
        # Opposite directions: turn half a circle about any axis perpendicular to a.
        perpendicular = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        return Rotation.from_rotvec(np.pi * perpendicular / np.linalg.norm(perpendicular)).as_matrix()
    return Rotation.from_rotvec(axis / sin * np.arctan2(sin, cos)).as_matrix()


def farthest_point_sampling(points: np.ndarray, count: int) -> np.ndarray:
    """Indices of `count` points spread out by greedy farthest point sampling.

    Starts from the first point (for footsteps: the earliest, nearest to the walker) and each time adds
    the point farthest from all chosen so far, so a cluster of distant footsteps yields one prompt, not many.
    """
    points = np.asarray(points, dtype=float)
    if len(points) <= count:
        return np.arange(len(points))
    chosen = [0]
    distance = np.linalg.norm(points - points[0], axis=1)
    for _ in range(count - 1):
        index = int(np.argmax(distance))
        chosen.append(index)
        distance = np.minimum(distance, np.linalg.norm(points - points[index], axis=1))
    return np.array(chosen)


EARTH_RADIUS = 6_371_000.0  # metres, the mean radius: a tangent plane is exact enough over a walk


def gps_to_local(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """Latitude and longitude (degrees) to east-north metres around the first fix (tangent plane)."""
    north = np.radians(lat - lat[0]) * EARTH_RADIUS
    east = np.radians(lon - lon[0]) * EARTH_RADIUS * np.cos(np.radians(lat[0]))
    return np.column_stack([east, north])
