"""Camera trajectories: TUM text (read and write), ORB-SLAM3 trajectories, KITTI poses + times.

A trajectory holds camera-to-world poses `T_wc` with timestamps in seconds and the world's up direction,
which the footsteps need to move each camera position down to the ground.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from egotrav.errors import InputError
from egotrav.files import write_text
from egotrav.geometry import interpolate_poses, make_pose, quaternions_to_rotations, rotations_to_quaternions

FORMATS = ("tum", "kitti", "orbslam3")
#: ORB-SLAM3's EuRoC-style writers store nanoseconds; no recording in seconds reaches this value.
_NANOSECONDS_ABOVE = 1e12


def parse_up(text: str) -> np.ndarray:
    """`--up x,y,z` to a unit vector."""
    try:
        up = np.array([float(v) for v in text.split(",")])
    except ValueError:
        up = np.array([])
    if up.shape != (3,) or not np.all(np.isfinite(up)) or np.linalg.norm(up) == 0:
        raise InputError(f"--up must be three numbers x,y,z that are not all zero, got {text!r}")
    return up / np.linalg.norm(up)


@dataclass(frozen=True)
class Trajectory:
    """Timestamps (N, seconds, strictly increasing), poses T_wc (N x 4 x 4) and the world's up (3,)."""

    timestamps: np.ndarray
    poses: np.ndarray
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    source: str = ""

    def __post_init__(self) -> None:
        name = self.source or "the trajectory"
        if len(self.timestamps) == 0:
            raise InputError(f"{name} holds no poses")
        if len(self.timestamps) != len(self.poses):
            raise InputError(f"{name} has {len(self.timestamps)} timestamps but {len(self.poses)} poses")
        bad = np.flatnonzero(~np.isfinite(self.timestamps) | ~np.isfinite(self.poses).all(axis=(1, 2)))
        if bad.size:
            raise InputError(f"{name} has non-finite values (NaN or inf) in pose {bad[0] + 1}")
        steps = np.diff(self.timestamps)
        if np.any(steps == 0):
            i = int(np.flatnonzero(steps == 0)[0])
            raise InputError(f"{name} has the timestamp {self.timestamps[i]} twice (poses {i + 1} and {i + 2})")
        if np.any(steps < 0):
            i = int(np.flatnonzero(steps < 0)[0])
            raise InputError(f"{name} is not sorted by time: pose {i + 2} comes before pose {i + 1}")

    @property
    def positions(self) -> np.ndarray:
        return self.poses[:, :3, 3]

    def covers(self, times: ArrayLike) -> np.ndarray:
        """Which query times lie inside the trajectory's time span (where interpolation is allowed)."""
        times = np.asarray(times, dtype=float)
        return (times >= self.timestamps[0]) & (times <= self.timestamps[-1])

    def interpolate(self, times: ArrayLike) -> np.ndarray:
        """Poses at the given times (linear position, SLERP rotation); refuses to extrapolate."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        if not np.all(self.covers(times)):
            outside = times[~self.covers(times)][0]
            raise InputError(
                f"time {outside:.6f} s is outside the trajectory ({self.timestamps[0]:.6f} to "
                f"{self.timestamps[-1]:.6f} s); egotrav does not extrapolate poses"
            )
        if len(self.timestamps) == 1:
            return np.repeat(self.poses, len(times), axis=0)
        return interpolate_poses(self.timestamps, self.poses, times)

    def with_body_from_camera(self, body_from_camera: np.ndarray) -> Trajectory:
        """The trajectory of a camera mounted on the tracked body (T_wc = T_wb T_bc)."""
        return Trajectory(self.timestamps, self.poses @ body_from_camera, self.up, self.source)


def up_from_gravity(
    trajectory: Trajectory, times: np.ndarray, gravity_in_camera: np.ndarray
) -> tuple[np.ndarray, float]:
    """The world's up direction from gravity measured in the camera (e.g. GoPro's GRAV), and its spread.

    Each sample gives up = -R_wc(t) g_c(t); the samples inside the trajectory are averaged. The spread (the
    mean angle in degrees between a sample and the average) says how well trajectory and gravity agree: a
    few degrees from walking dynamics, tens of degrees for clocks or axes that do not match.
    """
    inside = trajectory.covers(times)
    if not np.any(inside):
        raise InputError("the gravity samples do not overlap the trajectory in time")
    rotations = trajectory.interpolate(np.asarray(times)[inside])[:, :3, :3]
    ups = -np.einsum("nij,nj->ni", rotations, gravity_in_camera[inside])
    ups /= np.linalg.norm(ups, axis=1, keepdims=True)
    up = ups.mean(axis=0)
    up /= np.linalg.norm(up)
    spread = float(np.degrees(np.arccos(np.clip(ups @ up, -1.0, 1.0))).mean())
    return up, spread


def read_trajectory(
    path: str | Path, fmt: str = "tum", times: str | Path | None = None, up: np.ndarray | None = None
) -> Trajectory:
    """Read any supported format; `times` is KITTI's times.txt (required there, unused elsewhere).

    Without `up`, the world's up is z (ORB-SLAM3's inertial world, TUM) or -y (KITTI's first camera).
    """
    if fmt == "tum":
        return read_tum(path, up)
    if fmt == "orbslam3":
        return read_orbslam3(path, up)
    if fmt == "kitti":
        if times is None:
            raise InputError("a KITTI trajectory needs its times.txt: pass --times")
        return read_kitti(path, times, up)
    raise InputError(f"unknown trajectory format {fmt!r}; use one of {', '.join(FORMATS)}")


def _rows(path: str | Path, width: int, what: str) -> np.ndarray:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{what} file {path} does not exist")
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise InputError(f"{path} is not a text file of {what} lines") from None
    rows = []
    for number, line in enumerate(lines, start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            values = [float(v) for v in line.replace(",", " ").split()]
        except ValueError:
            raise InputError(f"{path} line {number} holds something that is not a number") from None
        if len(values) != width:
            raise InputError(f"{path} line {number} has {len(values)} numbers, a {what} line has {width}")
        rows.append(values)
    if not rows:
        raise InputError(f"{path} holds no {what} lines")
    return np.array(rows)


def read_tum(path: str | Path, up: np.ndarray | None = None) -> Trajectory:
    """TUM: `t tx ty tz qx qy qz qw` per line, camera-to-world, '#' comments allowed."""
    rows = _rows(path, 8, "TUM trajectory")
    quat = rows[:, 4:8]
    norms = np.linalg.norm(quat, axis=1)
    if np.any(~np.isfinite(norms)) or np.any(norms < 1e-6):
        bad = int(np.flatnonzero(~np.isfinite(norms) | (norms < 1e-6))[0])
        raise InputError(f"{path} has an invalid quaternion (NaN or zero) in pose {bad + 1}")
    rotations = quaternions_to_rotations(quat)  # normalised there
    up = np.array([0.0, 0.0, 1.0]) if up is None else up
    return Trajectory(rows[:, 0], make_pose(rotations, rows[:, 1:4]), up, str(path))


def read_orbslam3(path: str | Path, up: np.ndarray | None = None) -> Trajectory:
    """ORB-SLAM3 KeyFrameTrajectory.txt / CameraTrajectory.txt (TUM layout; nanoseconds become seconds).

    In ORB-SLAM3's inertial modes these poses are the IMU body's; pair them with the calibration's
    `IMU.T_b_c1` to get the camera (the footsteps command does this for --trajectory-format orbslam3).
    """
    trajectory = read_tum(path, up)
    if trajectory.timestamps[0] > _NANOSECONDS_ABOVE:
        trajectory = Trajectory(trajectory.timestamps * 1e-9, trajectory.poses, trajectory.up, trajectory.source)
    return trajectory


def read_kitti(poses_path: str | Path, times_path: str | Path | None, up: np.ndarray | None = None) -> Trajectory:
    """KITTI odometry: one row-major 3 x 4 camera-0-to-world pose per line, timestamps in times.txt (None:
    the frame numbers, for uses that pair poses with frames by order).

    KITTI's world is its first camera frame (y down), so its up is (0, -1, 0): pass that as `up`.
    """
    rows = _rows(poses_path, 12, "KITTI pose")
    times = np.arange(len(rows), dtype=float) if times_path is None else _rows(times_path, 1, "timestamp")[:, 0]
    if len(times) != len(rows):
        raise InputError(f"{poses_path} has {len(rows)} poses but {times_path} has {len(times)} timestamps")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :] = rows.reshape(-1, 3, 4)
    up = np.array([0.0, -1.0, 0.0]) if up is None else up
    return Trajectory(times, poses, up, str(poses_path))


def write_tum(path: str | Path, trajectory: Trajectory) -> None:
    """Write TUM text with full float precision, so a write-read round trip is exact to 1e-12."""
    quat = rotations_to_quaternions(trajectory.poses[:, :3, :3])
    lines = ["# timestamp tx ty tz qx qy qz qw (camera-to-world, metres, seconds)"]
    for t, position, q in zip(trajectory.timestamps, trajectory.positions, quat, strict=True):
        lines.append(" ".join(repr(float(v)) for v in (t, *position, *q)))
    write_text(path, "\n".join(lines) + "\n")
