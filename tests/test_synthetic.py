import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from egotrav.geometry import transform_points
from egotrav.synthetic import CLASSES, SIDEWALK_TOP, CityBlockLoop, SyntheticWalk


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


@pytest.fixture(scope="module")
def corner():
    """The long loop's first corner: a 90-degree left turn at 86.5 s, in a 5 s piece."""
    return CityBlockLoop(start=84.0, duration=5.0)


def test_the_city_block_loop_is_ten_minutes_and_closes():
    loop = CityBlockLoop(sway=0.0)  # the sway adds 0.4 % to the path
    assert 600 <= loop.lap_seconds < 610 and CityBlockLoop().duration >= 600
    points = loop.position(np.linspace(0, loop.lap_seconds, 200_001))
    steps = np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1)
    assert np.isclose(steps.sum(), loop.path_length, rtol=1e-5)
    assert np.linalg.norm(points[-1, :2] - points[0, :2]) < 0.05
    assert steps.max() < 2 * loop.speed * loop.lap_seconds / 200_000  # no jump where the pieces meet


def test_loop_gyroscope_integrates_to_the_turn_and_accelerometer_follows_the_path(corner):
    imu = corner.imu()
    assert imu.rate == pytest.approx(200.0)
    rotation = Rotation.identity()
    for i in range(len(imu.t) - 1):
        rotation = rotation * Rotation.from_rotvec(0.5 * (imu.gyro[i] + imu.gyro[i + 1]) * (imu.t[i + 1] - imu.t[i]))
    ends = corner.rotation(imu.t[[0, -1]])
    truth = Rotation.from_matrix(ends[0].T @ ends[1])
    assert truth.magnitude() > np.radians(80)  # the piece holds the turn
    assert (rotation.inv() * truth).magnitude() < 0.01
    for index in (100, 500, 900):  # on the straight, in the turn, after it
        t, h = imu.t[index], 1e-3
        positions = corner.position(np.array([t - h, t, t + h]))
        acceleration = (positions[0] - 2 * positions[1] + positions[2]) / h**2
        expected = corner.rotation(np.array([t]))[0].T @ (acceleration + [0, 0, 9.81])
        assert np.allclose(imu.accel[index], expected, atol=1e-3)
    assert np.linalg.norm(imu.accel, axis=1).mean() == pytest.approx(9.81, abs=0.2)


def test_loop_frames_see_the_ground_where_it_is_and_the_facade_close_on_the_left(corner):
    for t in corner.frame_times[::10]:
        frame = corner.render(t)
        pose = corner.poses(np.array([t]))[0]
        ground = np.isin(frame.semantic, [CLASSES.index(n) for n in ("sidewalk", "road", "crosswalk")])
        v, u = np.nonzero(ground)
        rays = corner.camera.unproject(np.stack([u, v], 1).astype(float))
        world = transform_points(pose, rays * frame.depth[v, u, None])
        assert np.all(np.isclose(world[:, 2], SIDEWALK_TOP, atol=1e-6) | np.isclose(world[:, 2], 0.0, atol=1e-6))
        if t < 86:  # before the turn, the facade runs 1.5 m to the walker's left
            near_building = np.nonzero((frame.semantic == CLASSES.index("building")) & (frame.depth < 4))[1]
            assert len(near_building) > 1000 and near_building.mean() < corner.width / 4


def test_write_as_video_gives_the_frames_and_the_imu(tmp_path):
    from egotrav.io.imu import read_imu_csv
    from egotrav.io.video import VideoFrames

    piece = CityBlockLoop(start=10.0, duration=0.5)
    folder = piece.write(tmp_path, video=True)
    video = VideoFrames(folder / "walk.mp4")
    assert len(video.timestamps()) == 5 and (video.width, video.height) == (piece.width, piece.height)
    assert not (folder / "images").exists()
    assert np.allclose(read_imu_csv(folder / "imu.csv").t[:2], [10.0, 10.005])


def test_write_bag_gives_what_poses_reads(tmp_path):
    from egotrav.io.recording import Recording
    from egotrav.io.rosbag import header_frame, read_bag_imu, static_transform

    piece = CityBlockLoop(start=86.0, duration=0.5)
    bag = piece.write_bag(tmp_path / "walk")
    frames = Recording(path=bag, image_topic="/camera/image/compressed").frames()
    assert np.allclose(frames.timestamps(), piece.frame_times)
    first = next(iter(frames)).image
    assert first.shape == (piece.height, piece.width, 3)
    assert np.abs(first.astype(float) - piece.render(86.0).rgb).mean() < 3  # JPEG at quality 95
    imu, truth = read_bag_imu(bag, "/imu/data"), piece.imu()
    assert np.allclose(imu.t, truth.t) and np.allclose(imu.accel, truth.accel) and np.allclose(imu.gyro, truth.gyro)
    camera = header_frame(bag, "/camera/image/compressed", ("sensor_msgs/msg/CompressedImage",))
    assert np.allclose(static_transform(bag, camera, "imu_link"), np.eye(4))
