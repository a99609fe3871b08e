"""egotrav telemetry: a GoPro's and a bag's motion data written as CSV, a summary and a picture."""

import numpy as np

from egotrav.io.imu import read_imu_csv
from egotrav.telemetry import run_bag_telemetry, run_telemetry

from .io.test_rosbag import write_bag


def test_run_telemetry_writes_the_files(gopro_video, tmp_path):
    summary = run_telemetry(gopro_video, tmp_path)
    assert (tmp_path / "imu.csv").read_text().splitlines()[0] == "t,ax,ay,az,gx,gy,gz"
    assert (tmp_path / "gps.csv").read_text().splitlines()[0] == "t,lat,lon,alt,speed"
    assert (tmp_path / "frames.csv").read_text().splitlines()[:2] == ["index,t", "0,0.000000000"]
    assert len(read_imu_csv(tmp_path / "imu.csv").t) == summary.imu_samples == 2082
    assert summary.gps_fix == "3D"
    assert 10 < summary.gps_path_m < 16  # 10.5 s at a walking pace
    assert (tmp_path / "telemetry.png").stat().st_size > 10_000


def test_bag_telemetry_writes_imu_and_frames(tmp_path):
    write_bag(tmp_path / "walk", 2)
    summary = run_bag_telemetry(tmp_path / "walk", tmp_path / "out", "/imu", "/camera/image")
    assert summary.imu_samples == 5 and summary.frames == 3
    assert np.allclose(read_imu_csv(tmp_path / "out/imu.csv").gyro[:, 0], [0, 0.1, 0.2, 0.3, 0.4])
    assert (tmp_path / "out/frames.csv").read_text().splitlines()[0] == "index,t"
