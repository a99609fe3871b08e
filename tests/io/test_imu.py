import numpy as np

from egotrav.io.imu import ImuSamples, gravity_from_accelerometer, read_imu_csv, write_imu_csv
from egotrav.synthetic import SyntheticWalk


def test_gravity_from_the_accelerometer_of_a_walk_is_within_a_degree():
    walk = SyntheticWalk(duration=4.0)
    imu = walk.imu()
    t, down = gravity_from_accelerometer(imu, window_s=1.0)
    truth = np.einsum("nji,j->ni", walk.rotation(t), [0.0, 0.0, -1.0])  # world down in each camera
    angles = np.degrees(np.arccos(np.clip(np.sum(down * truth, axis=1), -1, 1)))
    assert angles.max() < 1.0


def test_imu_csv_round_trip(tmp_path):
    imu = ImuSamples(np.array([0.0, 0.005]), np.array([[0.1, -9.8, 0.3], [0.2, -9.7, 0.1]]), np.zeros((2, 3)))
    write_imu_csv(tmp_path / "imu.csv", imu)
    assert (tmp_path / "imu.csv").read_text().startswith("t,ax,ay,az,gx,gy,gz\n")
    again = read_imu_csv(tmp_path / "imu.csv")
    assert np.allclose(again.accel, imu.accel) and np.allclose(again.t, imu.t)
