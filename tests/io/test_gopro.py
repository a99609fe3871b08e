import itertools

import numpy as np
import pytest

from egotrav.errors import InputError
from egotrav.io.gopro import channels_to_camera, gyro_gravity_residual, read_gopro_telemetry
from egotrav.io.imu import ImuSamples

from .test_video import write_plain_video


@pytest.fixture(scope="module")
def telemetry(gopro_video):
    return read_gopro_telemetry(gopro_video)


def test_rates_and_gps_of_the_bundled_walk(telemetry):
    assert telemetry.channel_order == "ZXY"
    assert 190 < telemetry.imu.rate < 205
    assert len(telemetry.frame_times) == 315
    assert telemetry.gps.fix == 3
    assert 17 < (len(telemetry.gps.t) - 1) / (telemetry.gps.t[-1] - telemetry.gps.t[0]) < 19
    assert telemetry.gps.lat.mean() == pytest.approx(33.1267, abs=1e-3)


def test_units_are_si(telemetry):
    # Walking: the mean specific force is gravity's size, and the gyroscope reads a few tenths of rad/s
    # (in deg/s its standard deviation would be near 10).
    assert np.linalg.norm(telemetry.imu.accel.mean(axis=0)) == pytest.approx(9.81, abs=0.3)
    assert 0.05 < telemetry.imu.gyro.std(axis=0).max() < 0.5


def test_accelerometer_points_against_the_gravity_vector(telemetry):
    accel = telemetry.imu.accel.mean(axis=0)
    gravity = telemetry.gravity.mean(axis=0)
    cosine = accel @ gravity / np.linalg.norm(accel) / np.linalg.norm(gravity)
    assert cosine < -0.999
    # Camera looking forward and slightly down: gravity mostly along +y (down), a little along +z.
    assert gravity[1] > 0.95 and 0.05 < gravity[2] < 0.3


def test_gyroscope_axes_explain_the_gravity_vector_best(telemetry):
    ours = gyro_gravity_residual(telemetry.imu, telemetry.gravity_t, telemetry.gravity)
    rivals = []
    for permutation in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            mapping = np.zeros((3, 3))
            mapping[range(3), permutation] = signs
            if np.allclose(mapping, np.eye(3)) or np.linalg.det(mapping) < 0:
                continue
            imu = ImuSamples(telemetry.imu.t, telemetry.imu.accel, telemetry.imu.gyro @ mapping.T)
            rivals.append(gyro_gravity_residual(imu, telemetry.gravity_t, telemetry.gravity))
    assert ours < 0.3
    assert min(rivals) > 3 * ours


def test_channel_order_maps_to_a_rotation():
    mapping = channels_to_camera("ZXY")
    assert np.allclose(mapping, [[0, -1, 0], [-1, 0, 0], [0, 0, -1]])
    assert np.linalg.det(mapping) == pytest.approx(1.0)
    assert np.allclose(channels_to_camera("zXY")[:, 0], -mapping[:, 0])


def test_a_video_without_telemetry_is_refused(tmp_path):
    write_plain_video(tmp_path / "phone.mp4")
    with pytest.raises(InputError, match="no GoPro telemetry"):
        read_gopro_telemetry(tmp_path / "phone.mp4")


def test_stabilisation_turns_imu_and_gravity_by_a_few_degrees(telemetry):
    from egotrav.io.gopro import gravity_of, in_image_axes

    turned = in_image_axes(telemetry)
    assert len(telemetry.image_orientation) == len(telemetry.gravity)
    assert np.allclose(np.linalg.norm(turned.imu.accel, axis=1), np.linalg.norm(telemetry.imu.accel, axis=1))
    angles = np.degrees(np.arccos(np.clip(np.sum(turned.gravity * telemetry.gravity, axis=1), -1, 1)))
    assert 0.1 < angles.mean() < 5
    assert gravity_of(turned)[1] is turned.gravity


def test_axis_order_comes_from_the_file_then_from_gopros_documented_table():
    from egotrav.io.gopro import channel_order_of

    assert channel_order_of("ZXY", "XzY", "GoPro Max", "H19.03.01.30.00") == ("ZXY", "the file's ORIO tag")
    assert channel_order_of(None, "YxZ", "HERO9 Black", "HD9.01")[0] == "YxZ"
    # HERO5 names itself only "Camera": its firmware (HD5...) says which model, GoPro's table the order.
    assert channel_order_of(None, None, "Camera", "HD5.02.02.60.00") == ("ZXY", "GoPro's documented order for the HERO5")
    assert channel_order_of(None, None, "Hero6 Black", "HD6.01.02.01.00")[0] == "YxZ"
    assert channel_order_of(None, None, "HERO7 Black", "")[0] == "YxZ"
    assert np.allclose(channels_to_camera("YxZ"), [[0, 1, 0], [0, 0, -1], [-1, 0, 0]])
    with pytest.raises(InputError, match="writes no ORIO axis order and GoPro documents none"):
        channel_order_of(None, None, "Camera", "XYZ.01")
