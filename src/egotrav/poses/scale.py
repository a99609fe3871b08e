"""Gravity and metric scale for a structure-from-motion trajectory, which has neither.

Every estimator works on plain arrays, so each is tested on the synthetic walk with exact answers:
- up from the camera track alone (a walker moves nearly level), and how level the track stays on the
  ground plane (egotrav.geometry.fit_ground_plane);
- `height`: a known camera height over the fitted plane;
- `gps`: a horizontal similarity fit of the trajectory to the GPS track;
- `imu`: the accelerometer against the trajectory's motion, solving for scale, keyframe velocities and the
  accelerometer bias in one linear least-squares problem (the visual-inertial alignment of VINS-Mono).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from egotrav.errors import InputError
from egotrav.geometry import Plane, gps_to_local, interpolate_rotations, rotations_to_rotvecs, rotvecs_to_rotations
from egotrav.io.imu import ImuSamples

GRAVITY = 9.81


def track_up(times: np.ndarray, world_from_camera: np.ndarray, prior_weight: float, span_s: float = 1.0) -> np.ndarray:
    """The world's up from the camera track alone, for a recording without gravity data.

    A walker or a car moves nearly level, so up is the direction its motion avoids: the smallest
    eigenvector of the scatter of the unit displacements over `span_s` (long enough to average a walker's
    bob and sway over a step or two; at most a quarter of the clip). A straight track leaves the roll about
    itself free; the cameras' own image-up axis (-y, averaged), made perpendicular to the main motion so
    that a camera pitched down does not tilt the answer, settles it with weight `prior_weight` and gives the
    sign. Measured: 0.05 degrees on the synthetic walk (exact), 1.3 against GoPro's gravity vector on the
    bundled walk, 2.4 on kitti_turn (its road climbs a metre); the ground plane, sought within
    max_ground_tilt_deg of it, then refines it.
    """
    image_up = -world_from_camera[:, :3, 1].mean(axis=0)
    positions, times = world_from_camera[:, :3, 3], np.asarray(times, float)
    span_s = min(span_s, (times[-1] - times[0]) / 4)  # a short clip still gives several displacements
    later = np.maximum(np.arange(len(times)) + 1, np.searchsorted(times, times + span_s))
    steps = positions[later[later < len(times)]] - positions[: int(np.sum(later < len(times)))]
    lengths = np.linalg.norm(steps, axis=1)
    moving = lengths > 1e-9 * max(float(lengths.max(initial=0.0)), 1e-300)
    if moving.sum() < 2:
        raise InputError("the camera barely moves, so the track cannot tell which way is up: pass --up")
    directions = steps[moving] / lengths[moving, None]
    scatter = directions.T @ directions / len(directions)
    ahead = np.linalg.eigh(scatter)[1][:, -1]
    prior = image_up - (image_up @ ahead) * ahead
    prior /= np.linalg.norm(prior)
    up = np.linalg.eigh(scatter + prior_weight * (np.eye(3) - np.outer(prior, prior)))[1][:, 0]
    return up if up @ image_up > 0 else -up


def track_slope_deg(positions: np.ndarray, heights: np.ndarray) -> float:
    """How steeply the cameras climb or sink against the ground plane: the least-squares slope of their
    height over the distance travelled, in degrees (a walker or a car on the fitted ground: about 0)."""
    travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(positions, axis=0), axis=1))])
    if len(travelled) < 3 or travelled[-1] <= 0:
        return 0.0
    slope = np.polyfit(travelled, heights, 1)[0]
    return float(np.degrees(np.arctan(abs(slope))))


def camera_from_imu(
    times: np.ndarray, world_from_camera: np.ndarray, imu: ImuSamples, span_s: float = 1.0, min_turn_deg: float = 2.0
) -> tuple[np.ndarray, float]:
    """The rotation taking an IMU's axes to the camera's, from its gyroscope against the video's turning, and
    the mean angle (degrees) per interval that it leaves unexplained.

    Over each interval of about `span_s` between keyframes the camera turns by R_k^T R_j (the
    reconstruction) and the IMU by the product of its gyroscope's small turns; the two rotation vectors
    differ by the fixed mounting rotation, found by Kabsch. A recording that turns less than `min_turn_deg`
    (rms) about a second axis does not determine it: one sentence.
    """
    vision, inertial = turn_pairs(times, world_from_camera, imu, span_s)
    second_axis = np.degrees(np.linalg.svd(vision, compute_uv=False)[1]) / np.sqrt(len(vision))
    if second_axis < min_turn_deg:
        raise InputError(
            f"the recording turns too little ({second_axis:.1f} degrees rms about its second axis) to "
            "find how its IMU is mounted from the gyroscope: give the bag a /tf_static linking the IMU's "
            "frame to the camera's"
        )
    u, _, vt = np.linalg.svd(vision.T @ inertial)
    rotation = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    return rotation, rotation_residual_deg(vision, inertial, rotation)


def turn_pairs(
    times: np.ndarray, world_from_camera: np.ndarray, imu: ImuSamples, span_s: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Rotation vectors of the camera's turn (in its own axes) and of the gyroscope's (in the IMU's) over each
    interval of about `span_s` seconds between keyframes: N x 3 each."""
    vision, inertial = [], []
    for k in range(len(times)):
        j = int(np.searchsorted(times, times[k] + span_s))
        if j >= len(times):
            break
        relative = world_from_camera[k, :3, :3].T @ world_from_camera[j, :3, :3]
        vision.append(rotations_to_rotvecs(relative))
        inertial.append(rotations_to_rotvecs(gyro_turn(imu, times[k], times[j])))
    if len(vision) < 3:
        raise InputError("the IMU samples do not cover the trajectory")
    return np.array(vision), np.array(inertial)


def gyro_turn(imu: ImuSamples, start: float, end: float) -> np.ndarray:
    """The body's turn from `start` to `end`: the product of the gyroscope's small turns (trapezoid rule)."""
    window = (imu.t >= start) & (imu.t <= end)
    if window.sum() < 1:
        raise InputError(f"the IMU has no samples between {start:.3f} and {end:.3f} s")
    t = np.concatenate([[start], imu.t[window], [end]])
    rates = np.vstack([imu.gyro[window][:1], imu.gyro[window], imu.gyro[window][-1:]])
    turn = np.eye(3)
    for step in rotvecs_to_rotations(0.5 * (rates[1:] + rates[:-1]) * np.diff(t)[:, None]):
        turn = turn @ step
    return turn


def rotation_residual_deg(vision: np.ndarray, inertial: np.ndarray, camera_from_imu_rotation: np.ndarray) -> float:
    """Mean angle (degrees) between the video's rotation vectors and the IMU's turned into camera axes."""
    return float(np.degrees(np.linalg.norm(vision - inertial @ camera_from_imu_rotation.T, axis=1).mean()))


def height_spread(
    cameras: np.ndarray,
    points: np.ndarray,
    plane: Plane,
    windows: int,
    band: float = 0.3,
    reach: float = 2.0,
    min_points: int = 20,
) -> float | None:
    """How much the camera's height above the ground under it varies along the track: the cameras split
    into `windows` runs of consecutive keyframes, each run's median height above the local ground (the
    median height of the ground `points` nearest, across the ground, to one of its cameras), and the largest
    of those heights over the smallest, less 1. The height is the walker's (or the car's) and does not
    change, so a spread says the reconstruction's scale does: a map whose scale changes along the track
    gives a path of the wrong length that its one height scale, and every other check, let through (a
    stretch along the track alone, heights kept, does not show here). Ground points are those
    within `band` camera heights of the plane and within `reach` camera heights of the track; a run with
    fewer than `min_points` of them is left out. None when fewer than two runs are measured."""
    heights = plane.height(cameras)
    median = float(np.median(heights))
    point_heights = plane.height(points)
    low = np.abs(point_heights) <= band * median
    ground, ground_heights = points[low], point_heights[low]
    if not len(ground):
        return None
    if len(ground) > 20000:  # a regular subsample: the medians need no more, and the distances stay small
        every = len(ground) // 20000 + 1
        ground, ground_heights = ground[::every], ground_heights[::every]

    def across(x: np.ndarray) -> np.ndarray:  # positions in the ground plane
        return x - np.outer(x @ plane.normal, plane.normal)

    flat_cameras, nearest, distance = across(cameras), [], []
    for block in np.array_split(across(ground), max(1, len(ground) // 2048)):
        gaps = np.linalg.norm(block[:, None, :] - flat_cameras[None, :, :], axis=2)
        nearest.append(gaps.argmin(axis=1))
        distance.append(gaps.min(axis=1))
    closest, near = np.concatenate(nearest), np.concatenate(distance) <= reach * median
    local = []
    for run in np.array_split(np.arange(len(cameras)), windows):
        mine = near & np.isin(closest, run)
        if len(run) and mine.sum() >= min_points:
            local.append(float(np.median(heights[run])) - float(np.median(ground_heights[mine])))
    if len(local) < 2 or min(local) <= 0:
        return None
    return max(local) / min(local) - 1


def height_excursion(times: np.ndarray, heights: np.ndarray, window_s: float) -> float | None:
    """The farthest one keyframe's camera height above the ground strays from the median height of the
    keyframes within window_s / 2 of it, as a fraction of the track's median height. A walker's camera
    bobs by centimetres and climbs a stair or a slope smoothly, which the running median follows; a stretch
    of keyframes the mapper folded away from the rest (seen on a 20 s chunk: ten cameras 2.6 m below the
    others, the path 20 % long, every other check passing) stands out by whole camera heights. None with
    fewer than three keyframes or a track at or below the ground."""
    median = float(np.median(heights)) if len(heights) >= 3 else 0.0
    if median <= 0:
        return None
    order = np.argsort(times)
    times, heights = times[order], heights[order]
    first = np.searchsorted(times, times - window_s / 2)
    last = np.searchsorted(times, times + window_s / 2, side="right")
    local = np.array([np.median(heights[a:b]) for a, b in zip(first, last, strict=True)])
    return float(np.max(np.abs(heights - local)) / median)


def scale_from_height(height: float, plane: Plane, cameras: np.ndarray) -> float:
    """Metres per unit: the known camera height over the cameras' median height above the plane."""
    return height / float(np.median(plane.height(cameras)))


def similarity(source: np.ndarray, target: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Umeyama's least-squares similarity target ~ s R source + t for point sets of any dimension (2D:
    a track against GPS; 3D: two chunks' shared keyframes): (s, R, t)."""
    mean_s, mean_t = source.mean(axis=0), target.mean(axis=0)
    centred_s, centred_t = source - mean_s, target - mean_t
    u, d, vt = np.linalg.svd(centred_t.T @ centred_s / len(source))
    sign = np.diag([1.0] * (source.shape[1] - 1) + [np.sign(np.linalg.det(u) * np.linalg.det(vt))])
    rotation = u @ sign @ vt
    scale = float(np.trace(np.diag(d) @ sign) / np.mean(np.sum(centred_s**2, axis=1)))
    return scale, rotation, mean_t - scale * rotation @ mean_s


def scale_from_gps(
    times: np.ndarray, positions: np.ndarray, gps_t: np.ndarray, lat: np.ndarray, lon: np.ndarray
) -> float:
    """Metres per unit from the horizontal shape of the path (positions in a z-up world) against GPS."""
    inside = (times >= gps_t[0]) & (times <= gps_t[-1])
    if inside.sum() < 3:
        raise InputError("the GPS track does not overlap the trajectory in time")
    local = gps_to_local(lat, lon)
    target = np.column_stack([np.interp(times[inside], gps_t, local[:, i]) for i in range(2)])
    return similarity(positions[inside, :2], target)[0]


@dataclass(frozen=True)
class ImuScale:
    scale: float
    accel_bias: np.ndarray  # camera axes, m/s^2
    residual: float  # RMS of the alignment equations, m (positions) and m/s (velocities) together
    intervals: int


def scale_from_imu(times: np.ndarray, world_from_camera: np.ndarray, imu: ImuSamples) -> ImuScale:
    """Metres per unit by aligning the accelerometer with the trajectory (z-up world, gravity -z).

    Between keyframes k and k+1 (dt apart), with a(t) = R(t) (f(t) - b) the world acceleration from the
    specific force f, rotations R SLERPed between keyframes, and gravity g:
        s (p[k+1] - p[k]) - v[k] dt = g dt^2 / 2 + double integral of a
        v[k+1] - v[k]               = g dt       + integral of a
    which is linear in the scale s, the velocities v and the bias b.
    """
    inside = (imu.t >= times[0]) & (imu.t <= times[-1])
    if inside.sum() < 10 or len(times) < 3:
        raise InputError("the IMU samples do not cover the trajectory")
    t = imu.t[inside]
    rotations = interpolate_rotations(times, world_from_camera[:, :3, :3], t)
    world_force = np.einsum("nij,nj->ni", rotations, imu.accel[inside])
    positions = world_from_camera[:, :3, 3]
    gravity = np.array([0.0, 0.0, -GRAVITY])
    count = len(times)
    unknowns = 1 + 3 * count + 3  # scale, velocities, bias
    rows, rhs = [], []
    for k in range(count - 1):
        window = (t >= times[k]) & (t <= times[k + 1])
        if window.sum() < 2:
            continue
        tau = np.concatenate([[times[k]], t[window], [times[k + 1]]])
        force = np.vstack([world_force[window][:1], world_force[window], world_force[window][-1:]])
        rot = np.concatenate([rotations[window][:1], rotations[window], rotations[window][-1:]])
        dt = times[k + 1] - times[k]
        single, double = _integrals(tau, force)
        rot_single, rot_double = _integrals(tau, rot.reshape(len(rot), 9))
        rot_single, rot_double = rot_single.reshape(3, 3), rot_double.reshape(3, 3)
        # Position equation.
        block = np.zeros((3, unknowns))
        block[:, 0] = positions[k + 1] - positions[k]
        block[:, 1 + 3 * k : 4 + 3 * k] = -dt * np.eye(3)
        block[:, -3:] = rot_double  # + double integral of R b moves to the left
        rows.append(block)
        rhs.append(0.5 * gravity * dt**2 + double)
        # Velocity equation.
        block = np.zeros((3, unknowns))
        block[:, 1 + 3 * (k + 1) : 4 + 3 * (k + 1)] = np.eye(3)
        block[:, 1 + 3 * k : 4 + 3 * k] = -np.eye(3)
        block[:, -3:] = rot_single
        rows.append(block)
        rhs.append(gravity * dt + single)
    system, target = np.vstack(rows), np.concatenate(rhs)
    solution, *_ = np.linalg.lstsq(system, target, rcond=None)
    residual = float(np.sqrt(np.mean((system @ solution - target) ** 2)))
    if solution[0] <= 0:
        raise InputError("the IMU alignment gave a negative scale: the IMU and the video do not agree")
    return ImuScale(float(solution[0]), solution[-3:], residual, len(rows) // 2)


def _integrals(tau: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Trapezoid integral of values over tau, and the integral of that running integral (both from tau[0])."""
    steps = np.diff(tau)[:, None]
    running = np.vstack([np.zeros(values.shape[1]), np.cumsum(0.5 * (values[1:] + values[:-1]) * steps, axis=0)])
    double = np.sum(0.5 * (running[1:] + running[:-1]) * steps, axis=0)
    return running[-1], double
