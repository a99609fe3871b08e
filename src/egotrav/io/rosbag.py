"""Images, depth, poses and IMU samples from ROS 1 (.bag) and ROS 2 (folder with metadata.yaml) bags, and a
mapping run written as a ROS 2 bag (MCAP), with no ROS install.

A recording (camera images, IMU, the sensors' mounting) can be written too, as the synthetic walks do.

Uses the rosbags library, which reads both generations and knows the standard message types.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from egotrav.errors import InputError
from egotrav.files import move_folder
from egotrav.geometry import make_pose, quaternions_to_rotations, rotations_to_quaternions
from egotrav.io.depth import depth_in_metres
from egotrav.io.imu import ImuSamples
from egotrav.io.trajectory import Trajectory
from egotrav.io.video import Frame

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
#: Depth image encodings: 16-bit integers (depth_scale units per metre) or 32-bit floats in metres.
DEPTH_ENCODINGS = {"16UC1": "u2", "mono16": "u2", "32FC1": "f4"}
POSE_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped")


def is_bag(path: Path) -> bool:
    return (path.is_file() and path.suffix == ".bag") or (path.is_dir() and (path / "metadata.yaml").is_file())


TF_TYPE = "tf2_msgs/msg/TFMessage"


def _messages(path: Path, topic: str, types: tuple[str, ...]):
    from rosbags.highlevel import AnyReader

    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as error:  # rosbags raises its own error classes per format
        raise InputError(f"{path} is not a readable ROS bag ({error})") from None
    try:
        connections = [c for c in reader.connections if c.topic == topic]
        if not connections:
            topics = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
            raise InputError(f"{path} has no topic {topic} (its topics: {topics})")
        if connections[0].msgtype not in types:
            raise InputError(f"{topic} in {path} holds {connections[0].msgtype}, not {' or '.join(types)}")
        for connection, _, raw in reader.messages(connections=connections):
            yield connection.msgtype, reader.deserialize(raw, connection.msgtype)
    finally:
        reader.close()


def _stamp(message) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


def _image(msgtype: str, message, where: str) -> np.ndarray:
    """The BGR image of a message; `where` names it (image N of TOPIC in BAG) in the sentence of a bad one."""
    if msgtype.endswith("CompressedImage"):
        image = cv2.imdecode(np.asarray(message.data, dtype=np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            raise InputError(f"{where} is a compressed image that could not be decoded")
        return image
    channels = {"mono8": 1, "bgr8": 3, "rgb8": 3, "bgra8": 4, "rgba8": 4}
    if message.encoding not in channels:
        raise InputError(f"image encoding {message.encoding!r} is not supported ({', '.join(channels)})")
    height, width, step, row = message.height, message.width, message.step, message.width * channels[message.encoding]
    if height < 1 or width < 1 or step < row or len(message.data) < height * step:
        raise InputError(
            f"{where} is not a whole {message.encoding} image: {width}x{height} pixels need rows (step) "
            f"of at least {row} bytes and {height} of them, but its step is {step} and it holds "
            f"{len(message.data)} bytes"
        )
    rows = np.asarray(message.data[: height * step], dtype=np.uint8).reshape(height, step)
    pixels = rows[:, :row].reshape(height, width, -1)
    convert = {
        "mono8": cv2.COLOR_GRAY2BGR,
        "rgb8": cv2.COLOR_RGB2BGR,
        "bgra8": cv2.COLOR_BGRA2BGR,
        "rgba8": cv2.COLOR_RGBA2BGR,
    }
    return cv2.cvtColor(pixels, convert[message.encoding]) if message.encoding in convert else pixels.copy()


class BagFrames:
    """Frames of one image topic; timestamps from each message's header stamp."""

    def __init__(self, path: str | Path, topic: str):
        self.path, self.topic = Path(path), topic
        self.height: int | None = None  # the first image's, which every later one must have
        self.width: int | None = None
        first = next(iter(self), None)
        if first is None or first.image is None:
            raise InputError(f"{topic} in {path} holds no images")
        self.height, self.width = first.image.shape[:2]
        self.fps = None

    def __iter__(self) -> Iterator[Frame]:
        for index, (msgtype, message) in enumerate(_messages(self.path, self.topic, IMAGE_TYPES)):
            image = _image(msgtype, message, f"image {index} of {self.topic} in {self.path}")
            if self.width is not None and image.shape[:2] != (self.height, self.width):
                raise InputError(
                    f"image {index} of {self.topic} in {self.path} is {image.shape[1]}x{image.shape[0]}, "
                    f"but the first is {self.width}x{self.height}: one topic's images must be one size"
                )
            yield Frame(index, _stamp(message), image)

    def timestamps(self) -> np.ndarray:
        return np.array([_stamp(m) for _, m in _messages(self.path, self.topic, IMAGE_TYPES)])


def header_frame(path: str | Path, topic: str, types: tuple[str, ...]) -> str:
    """The frame_id in the header of a topic's first message (an image's optical frame, an IMU's link)."""
    for _, message in _messages(Path(path), topic, types):
        return message.header.frame_id
    raise InputError(f"{topic} in {path} holds no messages")


def static_transform(path: str | Path, target: str, source: str) -> np.ndarray | None:
    """The fixed 4 x 4 transform taking `source` frame coordinates into the `target` frame, composed along the
    bag's /tf_static tree, or None when the bag has no /tf_static linking the two frames."""
    edges: dict[str, list[tuple[str, np.ndarray]]] = {}
    try:
        messages = list(_messages(Path(path), "/tf_static", (TF_TYPE,)))
    except InputError:
        return None
    for _, message in messages:
        for stamped in message.transforms:
            t, q = stamped.transform.translation, stamped.transform.rotation
            parent_from_child = np.eye(4)
            parent_from_child[:3, :3] = quaternions_to_rotations(np.array([q.x, q.y, q.z, q.w]))
            parent_from_child[:3, 3] = [t.x, t.y, t.z]
            parent, child = stamped.header.frame_id, stamped.child_frame_id
            edges.setdefault(child, []).append((parent, parent_from_child))
            edges.setdefault(parent, []).append((child, np.linalg.inv(parent_from_child)))
    reached = {source: np.eye(4)}  # frame -> frame_from_source
    queue = [source]
    while queue:
        frame = queue.pop(0)
        for neighbour, neighbour_from_frame in edges.get(frame, []):
            if neighbour not in reached:
                reached[neighbour] = neighbour_from_frame @ reached[frame]
                queue.append(neighbour)
    return reached.get(target)


def read_bag_imu(path: str | Path, topic: str) -> ImuSamples:
    """sensor_msgs/Imu messages of one topic, in the IMU's own frame (its header frame_id)."""
    rows, frame_id = [], ""
    for _, message in _messages(Path(path), topic, ("sensor_msgs/msg/Imu",)):
        a, w = message.linear_acceleration, message.angular_velocity
        rows.append((_stamp(message), a.x, a.y, a.z, w.x, w.y, w.z))
        frame_id = message.header.frame_id
    if not rows:
        raise InputError(f"{topic} in {path} holds no IMU messages")
    table = np.array(rows)
    return ImuSamples(table[:, 0], table[:, 1:4], table[:, 4:7], frame=f"IMU frame {frame_id!r}")


def _depth(message, depth_scale: float, topic: str) -> np.ndarray:
    """A depth image message as metres (float32, NaN unknown)."""
    if message.encoding not in DEPTH_ENCODINGS:
        raise InputError(f"depth on {topic} is {message.encoding!r}; supported: {', '.join(DEPTH_ENCODINGS)}")
    dtype = np.dtype(DEPTH_ENCODINGS[message.encoding]).newbyteorder(">" if message.is_bigendian else "<")
    data = np.asarray(message.data, dtype=np.uint8)
    if message.step < message.width * dtype.itemsize or data.size != message.height * message.step:
        raise InputError(
            f"a depth image on {topic} holds {data.size} bytes, not {message.height} rows of "
            f"{message.width} {message.encoding} pixels"
        )
    rows = data.reshape(message.height, message.step)
    raw = np.ascontiguousarray(rows[:, : message.width * dtype.itemsize]).view(dtype)
    return depth_in_metres(raw.astype(dtype.newbyteorder("=")), depth_scale, f"depth on {topic}")


class BagRGBD:
    """Colour frames of one topic, each paired with the depth image of another whose header stamp is nearest,
    within `tolerance` seconds; a colour frame with no depth that near is left out and counted in `skipped`.
    Each item is (stamp, BGR image, depth in metres). Both topics are read in one pass, side by side."""

    def __init__(self, path: str | Path, rgb_topic: str, depth_topic: str, depth_scale: float, tolerance: float):
        self.path, self.rgb_topic, self.depth_topic = Path(path), rgb_topic, depth_topic
        self.depth_scale, self.tolerance, self.skipped = depth_scale, tolerance, 0
        self.frame_id = header_frame(self.path, rgb_topic, IMAGE_TYPES)  # checks the colour topic
        header_frame(self.path, depth_topic, ("sensor_msgs/msg/Image",))  # and the depth topic, before any work

    def __iter__(self) -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
        self.skipped = 0
        depths = ((_stamp(m), m) for _, m in _messages(self.path, self.depth_topic, ("sensor_msgs/msg/Image",)))
        current = next(depths, None)
        following = next(depths, None)
        for index, (msgtype, message) in enumerate(_messages(self.path, self.rgb_topic, IMAGE_TYPES)):
            stamp = _stamp(message)
            while (
                following is not None and current is not None and abs(following[0] - stamp) <= abs(current[0] - stamp)
            ):
                current, following = following, next(depths, None)
            if current is None or abs(current[0] - stamp) > self.tolerance:
                self.skipped += 1
                continue
            where = f"image {index} of {self.rgb_topic} in {self.path}"
            yield stamp, _image(msgtype, message, where), _depth(current[1], self.depth_scale, self.depth_topic)


def read_bag_trajectory(path: str | Path, topic: str, camera_frame: str) -> Trajectory:
    """The camera's trajectory from a topic of nav_msgs/Odometry (the pose of its child_frame_id, carried to
    the camera by the bag's /tf_static) or of geometry_msgs/PoseStamped (taken as the camera's own pose)."""
    times: list[float] = []
    poses: list[np.ndarray] = []
    child = None
    for msgtype, message in _messages(Path(path), topic, POSE_TYPES):
        pose = message.pose if msgtype.endswith("PoseStamped") else message.pose.pose
        if msgtype.endswith("Odometry"):
            child = message.child_frame_id
        q, t = pose.orientation, pose.position
        if not times or _stamp(message) > times[-1]:  # a repeated stamp adds nothing
            times.append(_stamp(message))
            poses.append(make_pose(quaternions_to_rotations(np.array([q.x, q.y, q.z, q.w])), np.array([t.x, t.y, t.z])))
    if not times:
        raise InputError(f"{topic} in {path} holds no poses")
    trajectory = Trajectory(np.array(times), np.array(poses), source=f"{topic} in {path}")
    if child is None or child.lstrip("/") == camera_frame.lstrip("/"):
        return trajectory
    body_from_camera = static_transform(path, child, camera_frame)
    if body_from_camera is None:
        raise InputError(
            f"{topic} in {path} tracks {child!r}, and no /tf_static in the bag links it to the "
            f"camera's frame {camera_frame!r}"
        )
    return trajectory.with_body_from_camera(body_from_camera)


def _time(store, stamp: float):
    nanoseconds = int(round(stamp * 1e9))
    return store.types["builtin_interfaces/msg/Time"](sec=nanoseconds // 10**9, nanosec=nanoseconds % 10**9)


class MapBagWriter:
    """A mapping run as a ROS 2 bag in MCAP storage, in the standard message definitions (so it opens in
    Foxglove and RViz as it is): each frame's traversability as sensor_msgs/Image (mono8, 255 x p, as the
    PNGs of `egotrav predict`), the camera's pose in the map on /tf, and traversability layers as
    nav_msgs/OccupancyGrid (100 x (1 - p), -1 unknown). Written into a temporary folder beside `path`,
    which becomes `path` only on `close`; `discard` (or an error inside `with`) leaves nothing."""

    def __init__(self, path: str | Path):
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.path = Path(path)
        if self.path.exists():
            raise InputError(f"{self.path} exists: a ROS 2 bag is written into a new folder")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._folder = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
        self.store = get_typestore(Stores.ROS2_HUMBLE)
        self._writer = Writer(self._folder / "bag", version=8, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections: dict[str, object] = {}

    def _write(self, topic: str, message, stamp: float) -> None:
        msgtype = message.__msgtype__
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=self.store)
        self._writer.write(
            self._connections[topic], int(round(stamp * 1e9)), self.store.serialize_cdr(message, msgtype)
        )

    def _header(self, stamp: float, frame_id: str):
        return self.store.types["std_msgs/msg/Header"](stamp=_time(self.store, stamp), frame_id=frame_id)

    def image(self, topic: str, stamp: float, frame_id: str, traversability: np.ndarray) -> None:
        """One H x W traversability image in [0, 1]."""
        pixels = np.round(255 * np.clip(traversability, 0, 1)).astype(np.uint8)
        height, width = pixels.shape
        self._write(
            topic,
            self.store.types["sensor_msgs/msg/Image"](
                header=self._header(stamp, frame_id),
                height=height,
                width=width,
                encoding="mono8",
                is_bigendian=0,
                step=width,
                data=pixels.ravel(),
            ),
            stamp,
        )

    def colour_image(self, topic: str, stamp: float, frame_id: str, image: np.ndarray) -> None:
        """One BGR camera image as sensor_msgs/CompressedImage (JPEG, quality 95: a long recording stays small)."""
        ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 95])
        self._write(
            topic,
            self.store.types["sensor_msgs/msg/CompressedImage"](
                header=self._header(stamp, frame_id), format="jpeg", data=data.ravel()
            ),
            stamp,
        )

    def imu(self, topic: str, samples: ImuSamples, frame_id: str) -> None:
        """IMU samples as sensor_msgs/Imu (no orientation: its covariance's first entry -1, as the message says)."""
        types = self.store.types
        vector, unknown = types["geometry_msgs/msg/Vector3"], np.zeros(9)
        identity = types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
        for t, a, w in zip(samples.t, samples.accel, samples.gyro, strict=True):
            self._write(
                topic,
                types["sensor_msgs/msg/Imu"](
                    header=self._header(t, frame_id),
                    orientation=identity,
                    orientation_covariance=np.array([-1.0, *unknown[1:]]),
                    angular_velocity=vector(x=w[0], y=w[1], z=w[2]),
                    angular_velocity_covariance=unknown,
                    linear_acceleration=vector(x=a[0], y=a[1], z=a[2]),
                    linear_acceleration_covariance=unknown,
                ),
                t,
            )

    def transform(
        self, stamp: float, parent: str, child: str, parent_from_child: np.ndarray, topic: str = "/tf"
    ) -> None:
        """One transform on /tf (where the camera was in the map when a frame was taken), or on /tf_static
        (how a sensor is mounted)."""
        types = self.store.types
        x, y, z, w = rotations_to_quaternions(parent_from_child[:3, :3])
        t = parent_from_child[:3, 3]
        stamped = types["geometry_msgs/msg/TransformStamped"](
            header=self._header(stamp, parent),
            child_frame_id=child,
            transform=types["geometry_msgs/msg/Transform"](
                translation=types["geometry_msgs/msg/Vector3"](x=float(t[0]), y=float(t[1]), z=float(t[2])),
                rotation=types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
            ),
        )
        self._write(topic, types[TF_TYPE](transforms=[stamped]), stamp)

    def occupancy(
        self,
        topic: str,
        stamp: float,
        frame_id: str,
        traversability: np.ndarray,
        known: np.ndarray,
        resolution: float,
        corner: np.ndarray,
    ) -> None:
        """A layer in [0, 1] whose rows run along y and columns along x (OccupancyGrid's order); `corner` is
        the world x, y of the first cell's outer corner."""
        types = self.store.types
        values = np.where(known, np.round(100 * (1 - np.clip(traversability, 0, 1))), -1).astype(np.int8)
        rows, columns = values.shape
        origin = types["geometry_msgs/msg/Pose"](
            position=types["geometry_msgs/msg/Point"](x=float(corner[0]), y=float(corner[1]), z=0.0),
            orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        )
        info = types["nav_msgs/msg/MapMetaData"](
            map_load_time=_time(self.store, stamp),
            resolution=float(resolution),
            width=columns,
            height=rows,
            origin=origin,
        )
        self._write(
            topic,
            types["nav_msgs/msg/OccupancyGrid"](header=self._header(stamp, frame_id), info=info, data=values.ravel()),
            stamp,
        )

    def close(self) -> Path:
        self._writer.close()
        move_folder(self._folder / "bag", self.path)
        self._folder.rmdir()
        return self.path

    def discard(self) -> None:
        shutil.rmtree(self._folder, ignore_errors=True)

    def __enter__(self) -> MapBagWriter:
        return self

    def __exit__(self, kind, error, trace) -> None:
        if kind is None:
            self.close()
        else:
            self.discard()
