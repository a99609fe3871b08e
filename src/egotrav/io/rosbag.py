"""Images and IMU samples from ROS 1 (.bag) and ROS 2 (folder with metadata.yaml) bags, with no ROS install.

Uses the rosbags library, which reads both generations and knows the standard message types.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from egotrav.errors import InputError
from egotrav.io.imu import ImuSamples
from egotrav.io.video import Frame

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")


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
        raise InputError(f"{where} is not a whole {message.encoding} image: {width}x{height} pixels need rows (step) "
                         f"of at least {row} bytes and {height} of them, but its step is {step} and it holds "
                         f"{len(message.data)} bytes")
    pixels = np.asarray(message.data[: height * step], dtype=np.uint8).reshape(height, step)
    pixels = pixels[:, :row].reshape(height, width, -1)
    convert = {"mono8": cv2.COLOR_GRAY2BGR, "rgb8": cv2.COLOR_RGB2BGR, "bgra8": cv2.COLOR_BGRA2BGR, "rgba8": cv2.COLOR_RGBA2BGR}
    return cv2.cvtColor(pixels, convert[message.encoding]) if message.encoding in convert else pixels.copy()


class BagFrames:
    """Frames of one image topic; timestamps from each message's header stamp."""

    def __init__(self, path: str | Path, topic: str):
        self.path, self.topic = Path(path), topic
        self.height = self.width = None  # the first image's, which every later one must have
        first = next(iter(self), None)
        if first is None:
            raise InputError(f"{topic} in {path} holds no images")
        self.height, self.width = first.image.shape[:2]
        self.fps = None

    def __iter__(self) -> Iterator[Frame]:
        for index, (msgtype, message) in enumerate(_messages(self.path, self.topic, IMAGE_TYPES)):
            image = _image(msgtype, message, f"image {index} of {self.topic} in {self.path}")
            if self.width is not None and image.shape[:2] != (self.height, self.width):
                raise InputError(f"image {index} of {self.topic} in {self.path} is {image.shape[1]}x{image.shape[0]}, "
                                 f"but the first is {self.width}x{self.height}: one topic's images must be one size")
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
            parent_from_child[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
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
