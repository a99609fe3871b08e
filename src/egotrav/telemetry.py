"""`egotrav telemetry`: a recording's own motion data as CSV files, a summary and a picture.

A GoPro MP4's GPMF track (IMU in OpenCV camera axes, gravity, orientation, image orientation, GPS, all on
the video clock), or a ROS bag's IMU topic in the IMU's own axes. The readers live in egotrav.io; this
module only writes what they read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egotrav.errors import InputError
from egotrav.geometry import gps_to_local
from egotrav.io.chapters import ChapterFrames, chapters_beside
from egotrav.io.gopro import GoProTelemetry, gyro_gravity_residual, read_gopro_telemetry, read_recording_telemetry
from egotrav.io.imu import timed_columns, write_csv, write_imu_csv
from egotrav.io.rosbag import BagFrames, is_bag, read_bag_imu
from egotrav.results import StageReport
from egotrav.viz import plot_telemetry


class TelemetryReport(StageReport):
    """telemetry.json of a GoPro recording: the numbers a person checks first (duration, frame rate, IMU rate,
    the IMU's axes, gravity, GPS fix and distance walked); the GPS entries after `gps_samples` only with GPS."""

    duration_s: float
    frames: int
    fps: float
    imu_samples: int
    imu_rate_hz: float
    camera: str
    imu_axes: str
    gravity_samples: int
    mean_gravity_camera: list[float] | None
    gyro_gravity_residual: float | None
    gps_samples: int
    gps_rate_hz: float | None = None
    gps_fix: str | None = None
    gps_dop: float | None = None
    gps_path_m: float | None = None
    gps_mean_speed_mps: float | None = None


class BagTelemetryReport(StageReport):
    """telemetry.json of a ROS bag: its IMU's samples, rate, axes and duration, and (given an image topic) its
    frames and their rate."""

    imu_samples: int
    imu_rate_hz: float
    imu_axes: str
    duration_s: float
    frames: int | None = None
    fps: float | None = None


def write_telemetry(telemetry: GoProTelemetry, out: str | Path) -> TelemetryReport:
    """Write imu.csv, gps.csv, frames.csv, gravity.csv, orientation.csv (CORI) and image_orientation.csv
    (IORI), all in the camera's own axes; return the summary numbers."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_imu_csv(out / "imu.csv", telemetry.imu)
    frames = np.column_stack([np.arange(len(telemetry.frame_times)), telemetry.frame_times])
    write_csv(out / "frames.csv", "index,t", frames, ["%d", *timed_columns(0)])
    if len(telemetry.gravity):
        write_csv(
            out / "gravity.csv", "t,x,y,z", np.column_stack([telemetry.gravity_t, telemetry.gravity]), timed_columns(3)
        )
    for name, t, quaternions in (
        ("orientation", telemetry.orientation_t, telemetry.orientation),
        ("image_orientation", telemetry.image_orientation_t, telemetry.image_orientation),
    ):
        if len(quaternions):
            write_csv(out / f"{name}.csv", "t,qw,qx,qy,qz", np.column_stack([t, quaternions]), timed_columns(4))
    gps = telemetry.gps
    rows = np.column_stack([gps.t, gps.lat, gps.lon, gps.alt, gps.speed]) if gps else np.zeros((0, 5))
    write_csv(out / "gps.csv", "t,lat,lon,alt,speed", rows, "%.9f")
    return summarise(telemetry)


def summarise(telemetry: GoProTelemetry) -> TelemetryReport:
    """The numbers a person checks first: duration, frame rate, IMU rate, GPS fix and distance walked."""
    imu, gps = telemetry.imu, telemetry.gps
    summary = {
        "duration_s": float(telemetry.frame_times[-1] - telemetry.frame_times[0])
        if len(telemetry.frame_times)
        else 0.0,
        "frames": int(len(telemetry.frame_times)),
        "fps": round(telemetry.fps, 3),
        "imu_samples": int(len(imu.t)),
        "imu_rate_hz": round(imu.rate, 1),
        "camera": telemetry.camera_name,
        "imu_axes": f"OpenCV camera axes from channel order {telemetry.channel_order} "
        f"({telemetry.channel_order_source})",
        "gravity_samples": int(len(telemetry.gravity)),
        "mean_gravity_camera": [round(float(v), 4) for v in telemetry.gravity.mean(axis=0)]
        if len(telemetry.gravity)
        else None,
        "gyro_gravity_residual": round(gyro_gravity_residual(imu, telemetry.gravity_t, telemetry.gravity), 3)
        if len(telemetry.gravity) > 2
        else None,
        "gps_samples": 0,
    }
    if gps is not None:
        local = gps_to_local(gps.lat, gps.lon)
        summary.update(
            {
                "gps_samples": int(len(gps.t)),
                "gps_rate_hz": round((len(gps.t) - 1) / (gps.t[-1] - gps.t[0]), 1) if len(gps.t) > 1 else 0.0,
                "gps_fix": {0: "none", 2: "2D", 3: "3D"}.get(gps.fix, str(gps.fix)),
                "gps_dop": round(gps.dop, 2),
                "gps_path_m": round(float(np.sum(np.linalg.norm(np.diff(local, axis=0), axis=1))), 2),
                "gps_mean_speed_mps": round(float(np.mean(gps.speed)), 2),
            }
        )
    return TelemetryReport(**summary)


def run_telemetry(
    video: str | Path, out: str | Path, imu_topic: str | None = None, image_topic: str | None = None
) -> TelemetryReport | BagTelemetryReport:
    """The telemetry stage: CSV files, a summary (telemetry.json) and a picture (telemetry.png) in `out`; given
    one chapter of a GoPro recording, every chapter's, joined on the recording's clock. A ROS bag's IMU topic
    (and image topic for frames.csv) are read instead (see run_bag_telemetry)."""
    if is_bag(Path(video)):
        if imu_topic is None:
            raise InputError(f"{video} is a ROS bag: say which IMU topic to read", "imu_topic")
        return run_bag_telemetry(video, out, imu_topic, image_topic)
    out = Path(out)
    files = chapters_beside(Path(video))
    telemetry = read_recording_telemetry(ChapterFrames(files)) if len(files) > 1 else read_gopro_telemetry(video)
    summary = write_telemetry(telemetry, out)
    plot_telemetry(telemetry, out / "telemetry.png")
    summary.write(out / "telemetry.json")
    return summary


def run_bag_telemetry(
    bag: str | Path, out: str | Path, imu_topic: str, image_topic: str | None = None
) -> BagTelemetryReport:
    """imu.csv (in the IMU's own axes) and, given an image topic, frames.csv from a bag; returns a summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    imu = read_bag_imu(bag, imu_topic)
    write_imu_csv(out / "imu.csv", imu)
    summary: dict = {
        "imu_samples": int(len(imu.t)),
        "imu_rate_hz": round(imu.rate, 1),
        "imu_axes": imu.frame,
        "duration_s": round(float(imu.t[-1] - imu.t[0]), 3),
    }
    if image_topic is not None:
        times = BagFrames(bag, image_topic).timestamps()
        write_csv(
            out / "frames.csv", "index,t", np.column_stack([np.arange(len(times)), times]), ["%d", *timed_columns(0)]
        )
        summary.update(
            {
                "frames": int(len(times)),
                "fps": round((len(times) - 1) / (times[-1] - times[0]), 3) if len(times) > 1 else 0.0,
            }
        )
    report = BagTelemetryReport(**summary)
    report.write(out / "telemetry.json")
    return report
