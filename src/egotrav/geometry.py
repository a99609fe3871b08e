"""Geometry shared by every stage: poses, quaternions, rotation vectors, SLERP, up-vector alignment, the ground
plane under a set of cameras, farthest point sampling, GPS to local metres.

Rotations are plain numpy (3 x 3 matrices, and the standard formulas between them and quaternions or rotation
vectors) rather than SciPy's Rotation, so that a robot's install, which maps and plans with these, needs no
SciPy (142 MB); tests/test_geometry.py holds them to SciPy's results."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from egotrav.errors import InputError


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
    """Quaternions in (x, y, z, w) order, as TUM files and ROS messages store them, to rotation matrices
    (normalised first). A quaternion of zero length, or not a number, has no rotation: one sentence."""
    quat = np.asarray(quat_xyzw, dtype=float)
    norms = np.linalg.norm(quat, axis=-1, keepdims=True)
    if not np.all(np.isfinite(norms) & (norms > 0)):
        raise InputError("a rotation quaternion has zero length or is not a number, so it names no rotation")
    x, y, z, w = np.moveaxis(quat / norms, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def rotations_to_quaternions(rotation: np.ndarray) -> np.ndarray:
    """Rotation matrices to (x, y, z, w) unit quaternions with w >= 0, so written files are canonical.

    Shepperd's method: the largest of the four components comes from the diagonal, the other three from the
    off-diagonal sums and differences divided by it, which stays accurate for every rotation, half turns too."""
    m = np.asarray(rotation, dtype=float)
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = (np.moveaxis(row, -1, 0) for row in np.moveaxis(m, -2, 0))
    trace = m00 + m11 + m22
    # For each component that may be the largest (x, y, z, w): the quaternion (x, y, z, w) times 4 x that one.
    candidates = np.stack(
        [
            np.stack([1 + 2 * m00 - trace, m01 + m10, m02 + m20, m21 - m12], axis=-1),
            np.stack([m01 + m10, 1 + 2 * m11 - trace, m12 + m21, m02 - m20], axis=-1),
            np.stack([m02 + m20, m12 + m21, 1 + 2 * m22 - trace, m10 - m01], axis=-1),
            np.stack([m21 - m12, m02 - m20, m10 - m01, 1 + trace], axis=-1),
        ],
        axis=-2,
    )
    largest = np.argmax(np.stack([m00, m11, m22, trace], axis=-1), axis=-1)
    quat = np.take_along_axis(candidates, largest[..., None, None], axis=-2)[..., 0, :]
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    return np.where(quat[..., 3:4] < 0, -quat, quat)


def rotvecs_to_rotations(rotvec: np.ndarray) -> np.ndarray:
    """Rotation vectors (axis times angle, radians) to rotation matrices: Rodrigues' formula, with its series
    near the identity where sin(a) / a and (1 - cos(a)) / a^2 lose precision."""
    rotvec = np.asarray(rotvec, dtype=float)
    angle = np.linalg.norm(rotvec, axis=-1)[..., None, None]
    small = angle < 1e-4
    safe = np.where(small, 1.0, angle)
    sin_term = np.where(small, 1 - angle**2 / 6, np.sin(safe) / safe)
    cos_term = np.where(small, 0.5 - angle**2 / 24, (1 - np.cos(safe)) / safe**2)
    x, y, z = np.moveaxis(rotvec, -1, 0)
    zero = np.zeros_like(x)
    cross = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2)
    return np.eye(3) + sin_term * cross + cos_term * (cross @ cross)


def rotations_to_rotvecs(rotation: np.ndarray) -> np.ndarray:
    """Rotation matrices to rotation vectors (the shortest turn: angles in [0, pi]), through the quaternion."""
    quat = rotations_to_quaternions(rotation)  # w >= 0: the turn of pi or less
    vector, w = quat[..., :3], quat[..., 3:]
    sin_half = np.linalg.norm(vector, axis=-1, keepdims=True)
    angle = 2 * np.arctan2(sin_half, w)
    small = sin_half < 1e-8
    return vector * np.where(small, 2 / np.where(w > 0, w, 1.0), angle / np.where(small, 1.0, sin_half))


def interpolate_rotations(times: np.ndarray, rotations: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Rotations at `query` times by SLERP between the two neighbouring ones (a constant rate of turn between
    them). `times` must increase; `query` must lie inside them. Matrices read from files with a few digits
    (KITTI's poses) are not quite orthonormal: each is taken as its nearest rotation first, through its
    normalised quaternion, as SciPy's Rotation.from_matrix does."""
    times, query = np.asarray(times, dtype=float), np.asarray(query, dtype=float)
    if len(times) < 2 or np.any(np.diff(times) <= 0):
        raise InputError("rotations are interpolated between two or more at strictly increasing times")
    rotations = quaternions_to_rotations(rotations_to_quaternions(rotations))
    before = np.clip(np.searchsorted(times, query, side="right") - 1, 0, len(times) - 2)
    fraction = (query - times[before]) / (times[before + 1] - times[before])
    start = rotations[before]
    step = rotations_to_rotvecs(np.swapaxes(start, -1, -2) @ rotations[before + 1])
    return start @ rotvecs_to_rotations(fraction[..., None] * step)


def interpolate_poses(times: np.ndarray, poses: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Poses at `query` times: positions linear, rotations by SLERP. `query` must lie inside `times`."""
    positions = np.stack([np.interp(query, times, poses[:, i, 3]) for i in range(3)], axis=-1)
    return make_pose(interpolate_rotations(times, poses[:, :3, :3], query), positions)


def rotation_between(a: np.ndarray | list[float], b: np.ndarray | list[float]) -> np.ndarray:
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
        return rotvecs_to_rotations(np.pi * perpendicular / np.linalg.norm(perpendicular))
    return rotvecs_to_rotations(axis / sin * np.arctan2(sin, cos))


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


@dataclass(frozen=True)
class Plane:
    """n . x + d = 0 with the unit normal n pointing to the side the cameras are on."""

    normal: np.ndarray
    offset: float
    inliers: int

    def height(self, points: np.ndarray) -> np.ndarray:
        return points @ self.normal + self.offset


def fit_ground_plane(
    points: np.ndarray,
    cameras: np.ndarray,
    up: np.ndarray | None = None,
    inlier_fraction: float = 0.02,
    max_tilt_deg: float = 25.0,
    iterations: int = 1000,
    seed: int = 0,
) -> Plane:
    """The ground under the walk: the plane below the cameras that most points lie on.

    The inlier distance scales with each candidate's median camera height, so no unit is assumed; with
    `up`, planes tilted more than max_tilt_deg from it are ignored (walls, cars, a hedge's flank). Without
    `up` the plane with most points wins, which on a walk beside planted beds need not be the ground.
    """
    if len(points) < 3:
        raise InputError("too few reconstructed points low in the images to fit the ground plane")
    rng = np.random.default_rng(seed)
    best, best_count = None, 0
    for _ in range(iterations):
        a, b, c = points[rng.choice(len(points), 3, replace=False)]
        normal = np.cross(b - a, c - a)
        if np.linalg.norm(normal) < 1e-12:
            continue
        normal /= np.linalg.norm(normal)
        offset = -normal @ a
        heights = cameras @ normal + offset
        if np.median(heights) < 0:
            normal, offset, heights = -normal, -offset, -heights
        if np.median(heights) <= 0 or (up is not None and normal @ up < np.cos(np.radians(max_tilt_deg))):
            continue
        count = int(np.sum(np.abs(points @ normal + offset) < inlier_fraction * np.median(heights)))
        if count > best_count:
            best, best_count = (normal, offset), count
    if best is None:
        raise InputError("no ground plane below the camera path fits the reconstructed points")
    normal, offset = best
    heights = cameras @ normal + offset
    inliers = points[np.abs(points @ normal + offset) < inlier_fraction * np.median(heights)]
    centre = inliers.mean(axis=0)
    _, spread, axes = np.linalg.svd(inliers - centre)
    refit = axes[-1] if axes[-1] @ normal > 0 else -axes[-1]
    # Least squares over the inliers makes the plane precise, unless they lie along a line (the edge of a
    # sidewalk), where its normal is undetermined: then the sampled plane's normal is kept.
    if spread[1] > 0.1 * spread[0] and refit @ normal > np.cos(np.radians(max_tilt_deg / 2)):
        normal = refit
    return Plane(normal, float(-normal @ centre), len(inliers))
