"""IMU samples and their CSV form (`t,ax,ay,az,gx,gy,gz`: seconds, m/s^2, rad/s)."""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egotrav.files import write_text

IMU_HEADER = "t,ax,ay,az,gx,gy,gz"


def write_csv(path: str | Path, header: str, rows: np.ndarray, formats) -> None:
    """A numeric table as CSV with a header line, written atomically."""
    text = io.StringIO()
    np.savetxt(text, rows, delimiter=",", header=header, comments="", fmt=formats)
    write_text(path, text.getvalue())


def timed_columns(values: int) -> list[str]:
    """CSV column formats for a time in seconds and `values` numbers: nanoseconds kept even on an epoch clock
    (a bag's 1.7e9 s), nine significant digits for the rest."""
    return ["%.9f"] + ["%.9g"] * values


@dataclass(frozen=True)
class ImuSamples:
    """Timestamps (N, s), specific force (N x 3, m/s^2) and angular rate (N x 3, rad/s) in `frame` axes.

    Specific force is what an accelerometer reads: at rest it points up, away from gravity.
    """

    t: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    frame: str = "camera (OpenCV: x right, y down, z forward)"

    @property
    def rate(self) -> float:
        """Mean sample rate in Hz."""
        return (len(self.t) - 1) / (self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0


def write_imu_csv(path: str | Path, imu: ImuSamples) -> None:
    write_csv(path, IMU_HEADER, np.column_stack([imu.t, imu.accel, imu.gyro]), timed_columns(6))


def read_imu_csv(path: str | Path) -> ImuSamples:
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return ImuSamples(table[:, 0], table[:, 1:4], table[:, 4:7])


def gravity_from_accelerometer(imu: ImuSamples, window_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Gravity's direction in the IMU's axes over time: the specific force averaged over `window_s`, negated.

    Walking accelerations average out over a step or two while gravity does not; for cameras that write
    no gravity vector of their own (GoPro before HERO8, most IMUs). Returns (times, unit vectors).
    """
    rate = imu.rate
    width = max(1, int(round(window_s * rate)))
    kernel = np.ones(width) / width
    smooth = np.column_stack([np.convolve(imu.accel[:, i], kernel, mode="same") for i in range(3)])
    valid = slice(width // 2, len(imu.t) - width // 2) if len(imu.t) > width else slice(None)
    down = -smooth[valid]
    return imu.t[valid], down / np.linalg.norm(down, axis=1, keepdims=True)
