import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from egotrav.geometry import transform_points
from egotrav.synthetic import CLASSES, SIDEWALK_TOP, SyntheticWalk


@pytest.fixture(scope="module")
def walk():
    return SyntheticWalk(duration=2.0)


def test_rendered_depth_puts_ground_pixels_on_the_ground(walk):
    frame = walk.render(1.0)
    pose = walk.poses(np.array([1.0]))[0]
    v, u = np.nonzero(np.isin(frame.semantic, [CLASSES.index("sidewalk"), CLASSES.index("road"), CLASSES.index("grass")]))
    rays = walk.camera.unproject(np.stack([u, v], 1).astype(float))
    world = transform_points(pose, rays * frame.depth[v, u, None])
    heights = world[:, 2]
    on_sidewalk = frame.semantic[v, u] == CLASSES.index("sidewalk")
    assert np.allclose(heights[on_sidewalk], SIDEWALK_TOP, atol=1e-6)
    assert np.allclose(heights[~on_sidewalk], 0.0, atol=1e-6)


def test_every_class_but_void_is_visible_and_traversability_follows_class(walk):
    frame = walk.render(6.0 / 1.3)  # near the crosswalk
    seen = set(np.unique(frame.semantic))
    assert {CLASSES.index(n) for n in ("road", "sidewalk", "grass", "kerb", "building", "void")} <= seen
    assert set(np.unique(frame.traversability[frame.semantic == CLASSES.index("sidewalk")])) == {1.0}
    assert set(np.unique(frame.traversability[frame.semantic == CLASSES.index("road")])) == {0.0}


def test_imu_agrees_with_the_poses(walk):
    imu = walk.imu()
    # Gyroscope: body rates integrate to the relative rotation between two poses.
    start, end = 40, 80
    rotation = Rotation.identity()
    for i in range(start, end):
        rotation = rotation * Rotation.from_rotvec(0.5 * (imu.gyro[i] + imu.gyro[i + 1]) * (imu.t[i + 1] - imu.t[i]))
    truth = Rotation.from_matrix(walk.rotation(imu.t[start:start + 1])[0].T @ walk.rotation(imu.t[end:end + 1])[0])
    assert (rotation.inv() * truth).magnitude() < 1e-4
    # Accelerometer: double finite differences of position, plus gravity, rotated into the camera.
    t, h = imu.t[100], 1e-3
    positions = walk.position(np.array([t - h, t, t + h]))
    acceleration = (positions[0] - 2 * positions[1] + positions[2]) / h**2
    expected = walk.rotation(np.array([t]))[0].T @ (acceleration + [0, 0, 9.81])
    assert np.allclose(imu.accel[100], expected, atol=1e-4)


def test_write_produces_readable_files(tmp_path):
    from egotrav.io.calibration import read_calibration
    from egotrav.io.imu import read_imu_csv
    from egotrav.io.trajectory import read_tum

    walk = SyntheticWalk(duration=0.3)
    folder = walk.write(tmp_path)
    assert len(list((folder / "images").glob("*.png"))) == 3
    assert read_calibration(folder / "camera.yaml").camera == walk.camera
    assert np.allclose(read_tum(folder / "trajectory.tum").poses, walk.trajectory().poses, atol=1e-12)
    assert len(read_imu_csv(folder / "imu.csv").t) == 60
