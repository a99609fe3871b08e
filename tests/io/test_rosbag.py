"""Bags written here with the same library (rosbags), ROS 1 and ROS 2, with images and IMU."""

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from egotrav.errors import InputError
from egotrav.io.rosbag import read_bag_imu
from egotrav.io.recording import Recording

IMAGES = [np.random.default_rng(i).integers(0, 255, (6, 8, 3), dtype=np.uint8) for i in range(3)]


def messages(store, changes: dict | None = None):
    """The bag's messages; `changes` maps an image's index to fields of its message to replace."""
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    Image, Imu = store.types["sensor_msgs/msg/Image"], store.types["sensor_msgs/msg/Imu"]
    Vector3, Quaternion = store.types["geometry_msgs/msg/Vector3"], store.types["geometry_msgs/msg/Quaternion"]

    def header(t, frame):
        stamp = Time(sec=int(t), nanosec=int(round((t % 1) * 1e9)))
        ros1 = {"seq": 0} if "seq" in Header.__dataclass_fields__ else {}  # ROS 1 headers carry a sequence number
        return Header(stamp=stamp, frame_id=frame, **ros1)

    for index, rgb in enumerate(IMAGES):
        t = 100.0 + 0.1 * index
        fields = {"height": 6, "width": 8, "encoding": "rgb8", "is_bigendian": 0, "step": 24, "data": rgb.ravel(),
                  **(changes or {}).get(index, {})}
        yield "/camera/image", Image.__msgtype__, t, Image(header=header(t, "camera"), **fields)
    for index in range(5):
        t = 100.0 + 0.05 * index
        yield "/imu", Imu.__msgtype__, t, Imu(
            header=header(t, "imu_link"), orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=np.zeros(9), angular_velocity=Vector3(x=0.1 * index, y=0.0, z=0.0),
            angular_velocity_covariance=np.zeros(9), linear_acceleration=Vector3(x=0.0, y=0.0, z=9.81),
            linear_acceleration_covariance=np.zeros(9))


def write_bag(path, generation, changes: dict | None = None):
    if generation == 2:
        from rosbags.rosbag2 import Writer
        store, serialize = get_typestore(Stores.ROS2_HUMBLE), "serialize_cdr"
        writer = Writer(path, version=8)
    else:
        from rosbags.rosbag1 import Writer
        store, serialize = get_typestore(Stores.ROS1_NOETIC), "serialize_ros1"
        writer = Writer(path)
    with writer:
        connections = {}
        for topic, msgtype, t, message in messages(store, changes):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(connections[topic], int(t * 1e9), getattr(store, serialize)(message, msgtype))


@pytest.mark.parametrize("generation", [1, 2])
def test_images_and_imu_from_a_bag(tmp_path, generation):
    bag = tmp_path / ("walk.bag" if generation == 1 else "walk")
    write_bag(bag, generation)
    frames = Recording(path=bag, image_topic="/camera/image").frames()
    assert (frames.width, frames.height) == (8, 6)
    decoded = list(frames)
    assert [f.index for f in decoded] == [0, 1, 2]
    assert np.allclose([f.timestamp for f in decoded], [100.0, 100.1, 100.2])
    assert np.array_equal(decoded[1].image[..., ::-1], IMAGES[1])  # BGR out, RGB in
    imu = read_bag_imu(bag, "/imu")
    assert np.allclose(imu.gyro[:, 0], [0, 0.1, 0.2, 0.3, 0.4])
    assert np.allclose(imu.accel[:, 2], 9.81)
    assert "imu_link" in imu.frame


def test_bag_errors_name_the_topics(tmp_path):
    write_bag(tmp_path / "walk", 2)
    with pytest.raises(InputError, match="--image-topic"):
        Recording(path=tmp_path / "walk").frames()
    with pytest.raises(InputError, match=r"no topic /cam \(its topics: /camera/image, /imu\)"):
        Recording(path=tmp_path / "walk", image_topic="/cam").frames()
    with pytest.raises(InputError, match="not sensor_msgs/msg/Imu"):
        read_bag_imu(tmp_path / "walk", "/camera/image")


def test_epoch_stamps_keep_their_nanoseconds_in_imu_csv(tmp_path):
    from egotrav.io.imu import ImuSamples, read_imu_csv, write_imu_csv

    t = 1_700_000_000.0 + np.array([0.0, 0.005, 0.010])
    write_imu_csv(tmp_path / "imu.csv", ImuSamples(t, np.zeros((3, 3)), np.zeros((3, 3))))
    assert np.allclose(np.diff(read_imu_csv(tmp_path / "imu.csv").t), 0.005, atol=1e-6)


def test_static_transforms_compose_along_the_tree(tmp_path):
    from rosbags.rosbag2 import Writer
    from scipy.spatial.transform import Rotation

    from egotrav.io.rosbag import static_transform

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    tf, stamped, transform = (types[n] for n in ("tf2_msgs/msg/TFMessage", "geometry_msgs/msg/TransformStamped",
                                                 "geometry_msgs/msg/Transform"))
    vector, quaternion = types["geometry_msgs/msg/Vector3"], types["geometry_msgs/msg/Quaternion"]
    header, time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    turns = {("base", "camera"): Rotation.from_euler("z", 30, degrees=True),
             ("base", "imu"): Rotation.from_euler("x", 90, degrees=True)}
    message = tf(transforms=[
        stamped(header=header(stamp=time(sec=0, nanosec=0), frame_id=parent), child_frame_id=child,
                transform=transform(translation=vector(x=1.0, y=0.0, z=0.0),
                                    rotation=quaternion(**dict(zip("xyzw", turn.as_quat())))))
        for (parent, child), turn in turns.items()])
    with Writer(tmp_path / "tf", version=8) as writer:
        connection = writer.add_connection("/tf_static", tf.__msgtype__, typestore=store)
        writer.write(connection, 0, store.serialize_cdr(message, tf.__msgtype__))
    camera_from_imu = static_transform(tmp_path / "tf", "camera", "imu")
    expected = (turns[("base", "camera")].inv() * turns[("base", "imu")]).as_matrix()
    assert np.allclose(camera_from_imu[:3, :3], expected)
    assert np.allclose(camera_from_imu[:3, 3], 0.0)  # both one metre along the base's x
    assert static_transform(tmp_path / "tf", "camera", "gps") is None


def write_rgbd(path, depths: list[tuple[float, str, int, np.ndarray]], rgb_stamps: list[float]):
    """A ROS 2 bag of 6 x 8 colour frames at `rgb_stamps` and depth images (stamp, encoding, is_bigendian,
    values) on /depth."""
    from rosbags.rosbag2 import Writer

    store = get_typestore(Stores.ROS2_HUMBLE)
    Header, Time, Image = (store.types[n] for n in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time",
                                                    "sensor_msgs/msg/Image"))

    def image(t, encoding, bigendian, data, width=8):
        header = Header(stamp=Time(sec=int(t), nanosec=int(round((t % 1) * 1e9))), frame_id="camera")
        return Image(header=header, height=6, width=width, encoding=encoding, is_bigendian=bigendian,
                     step=data.size // 6, data=data.ravel())

    with Writer(path, version=8) as writer:
        rgb = writer.add_connection("/rgb", Image.__msgtype__, typestore=store)
        depth = writer.add_connection("/depth", Image.__msgtype__, typestore=store)
        messages = [(t, rgb, image(t, "bgr8", 0, IMAGES[0])) for t in rgb_stamps]
        messages += [(t, depth, image(t, encoding, bigendian, values.view(np.uint8)))
                     for t, encoding, bigendian, values in depths]
        for t, connection, message in sorted(messages, key=lambda m: m[0]):
            writer.write(connection, int(t * 1e9), store.serialize_cdr(message, Image.__msgtype__))
    return path


def test_depth_from_a_bag_is_metres_in_each_encoding_paired_by_the_nearest_stamp(tmp_path):
    from egotrav.io.rosbag import BagRGBD

    millimetres = np.arange(48, dtype=np.uint16).reshape(6, 8) * 100
    depths = [(100.0, "16UC1", 0, millimetres.astype("<u2")), (100.1, "32FC1", 0, (millimetres / 1000).astype("<f4")),
              (100.2, "16UC1", 1, millimetres.astype(">u2"))]
    bag = write_rgbd(tmp_path / "bag", depths, [100.004, 100.098, 100.21, 100.5])
    source = BagRGBD(bag, "/rgb", "/depth", depth_scale=1000, tolerance=0.02)
    frames = list(source)
    assert [round(stamp, 3) for stamp, _, _ in frames] == [100.004, 100.098, 100.21]
    assert source.skipped == 1  # 100.5 has no depth within 0.02 s
    expected = np.where(millimetres > 0, millimetres / 1000, np.nan)
    for _, image, depth in frames:
        assert image.shape == (6, 8, 3)
        np.testing.assert_allclose(depth, expected, rtol=1e-6)  # NaN where 0


def test_bad_rgbd_and_poses_in_a_bag_are_one_sentence(tmp_path):
    from egotrav.io.rosbag import BagRGBD, read_bag_trajectory

    bag = write_rgbd(tmp_path / "bag", [(100.0, "8UC1", 0, np.zeros((6, 8), np.uint8))], [100.0])
    with pytest.raises(InputError, match="'8UC1'; supported: 16UC1"):
        list(BagRGBD(bag, "/rgb", "/depth", 1000, 0.02))
    short = write_rgbd(tmp_path / "short", [(100.0, "16UC1", 0, np.zeros((5, 8), np.uint16))], [100.0])
    with pytest.raises(InputError, match="holds 80 bytes, not 6 rows of 8 16UC1 pixels"):
        list(BagRGBD(short, "/rgb", "/depth", 1000, 0.02))
    with pytest.raises(InputError, match="no topic /odom"):
        read_bag_trajectory(bag, "/odom", "camera")
    with pytest.raises(InputError, match="holds sensor_msgs/msg/Image, not nav_msgs/msg/Odometry"):
        read_bag_trajectory(bag, "/rgb", "camera")


@pytest.mark.parametrize("index", [0, 1])
def test_an_image_message_that_is_not_a_whole_image_is_one_sentence(tmp_path, index):
    """First or mid-run: a step shorter than a row, data shorter than its rows, another size than the first."""
    for name, changes in {"step": {"step": 20}, "data": {"data": IMAGES[0].ravel()[:100]},
                          "size": {"width": 4, "step": 12, "data": IMAGES[0][:, :4].ravel()}}.items():
        bag = tmp_path / name
        write_bag(bag, 2, {index: changes})
        named = max(index, 1) if name == "size" else index  # a first image of another size: the second differs
        with pytest.raises(InputError, match=f"image {named} of /camera/image in {bag}") as refusal:
            list(Recording(path=bag, image_topic="/camera/image").frames())
        assert name != "step" or "step is 20" in str(refusal.value)
