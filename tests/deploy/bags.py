"""ROS 2 bags of RGB-D frames as a robot records them: colour and 16-bit depth images on their own topics,
and the camera's poses, either as PoseStamped or as a base's odometry with /tf_static to the camera."""

from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

EPOCH = 1.7e9
RGB, DEPTH, POSE, ODOM = "/camera/color/image_raw", "/camera/depth/image_raw", "/camera/pose", "/odom"
CAMERA_FRAME = "camera_color_optical_frame"
#: base_from_camera of the odometry's bag: the optical frame (z forward, y down) on a base (x forward, z up).
MOUNT = np.array([[0.0, 0.0, 1.0, 0.1], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.5], [0.0, 0.0, 0.0, 1.0]])


def write_rgbd_bag(folder: Path, path: Path, camera_poses: list[np.ndarray] | None = None, odometry: bool = False,
                   depth_offset_s: float = 0.0, tf_static: bool = True) -> Path:
    """The rgb/ and depth/ images of `folder` (name order) as a bag, frame k at EPOCH + 0.1 k s (depth
    `depth_offset_s` later), with `camera_poses` (world_from_camera, one per frame) where given: as
    PoseStamped, or with `odometry` as the base's Odometry and (`tf_static`) the base's link to the camera."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    header_type, time_type = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    image_type = types["sensor_msgs/msg/Image"]
    point, quaternion = types["geometry_msgs/msg/Point"], types["geometry_msgs/msg/Quaternion"]
    pose_type = types["geometry_msgs/msg/Pose"]

    def header(t, frame):
        nanoseconds = int(round(t * 1e9))
        return header_type(stamp=time_type(sec=nanoseconds // 10**9, nanosec=nanoseconds % 10**9), frame_id=frame)

    def pose(matrix):
        x, y, z, w = Rotation.from_matrix(matrix[:3, :3]).as_quat()
        return pose_type(position=point(x=matrix[0, 3], y=matrix[1, 3], z=matrix[2, 3]),
                         orientation=quaternion(x=x, y=y, z=z, w=w))

    with Writer(path, version=8) as writer:
        connections = {}

        def write(topic, message, t):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, message.__msgtype__, typestore=store)
            writer.write(connections[topic], int(round(t * 1e9)), store.serialize_cdr(message, message.__msgtype__))

        if odometry and tf_static:
            tf, stamped = types["tf2_msgs/msg/TFMessage"], types["geometry_msgs/msg/TransformStamped"]
            transform, vector = types["geometry_msgs/msg/Transform"], types["geometry_msgs/msg/Vector3"]
            x, y, z, w = Rotation.from_matrix(MOUNT[:3, :3]).as_quat()
            write("/tf_static", tf(transforms=[stamped(
                header=header(EPOCH, "base_link"), child_frame_id=CAMERA_FRAME,
                transform=transform(translation=vector(x=MOUNT[0, 3], y=MOUNT[1, 3], z=MOUNT[2, 3]),
                                    rotation=quaternion(x=x, y=y, z=z, w=w)))]), EPOCH)
        for k, rgb in enumerate(sorted((folder / "rgb").glob("*.png"))):
            t = EPOCH + 0.1 * k
            image = cv2.imread(str(rgb), cv2.IMREAD_COLOR)
            depth = cv2.imread(str(folder / "depth" / rgb.name), cv2.IMREAD_UNCHANGED)
            height, width = depth.shape
            write(RGB, image_type(header=header(t, CAMERA_FRAME), height=height, width=width, encoding="bgr8",
                                  is_bigendian=0, step=3 * width, data=image.ravel()), t)
            write(DEPTH, image_type(header=header(t + depth_offset_s, CAMERA_FRAME), height=height, width=width,
                                    encoding="16UC1", is_bigendian=0, step=2 * width,
                                    data=depth.astype("<u2").view(np.uint8).ravel()), t + depth_offset_s)
            if camera_poses is None:
                continue
            if odometry:
                odom = types["nav_msgs/msg/Odometry"]
                covariance = types["geometry_msgs/msg/PoseWithCovariance"]
                twist = types["geometry_msgs/msg/TwistWithCovariance"]
                vector = types["geometry_msgs/msg/Vector3"]
                still = types["geometry_msgs/msg/Twist"](linear=vector(x=0.0, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=0.0))
                write(ODOM, odom(header=header(t, "odom"), child_frame_id="base_link",
                                 pose=covariance(pose=pose(camera_poses[k] @ np.linalg.inv(MOUNT)), covariance=np.zeros(36)),
                                 twist=twist(twist=still, covariance=np.zeros(36))), t)
            else:
                write(POSE, types["geometry_msgs/msg/PoseStamped"](header=header(t, "world"), pose=pose(camera_poses[k])), t)
    return path
