"""A ROS 2 bag of the bundled walk as a robot would record it: images, an IMU mounted at an angle to the
camera, optionally the /tf_static that says how, and header stamps on an epoch clock."""

from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from egotrav.io.gopro import in_image_axes, read_gopro_telemetry
from egotrav.io.video import VideoFrames

EPOCH = 1.7e9  # a bag's clock: seconds since 1970
#: camera_from_imu of the bag's IMU: turned as IMUs are on robots, x forward and z up against the camera's axes.
MOUNT = Rotation.from_euler("xyz", [90, 0, -90], degrees=True).as_matrix()


def write_walk_bag(video: Path, path: Path, tf_static: bool, size=(424, 240), seconds: float = float("inf")) -> Path:
    """The walk's first `seconds` (all of it by default) as a bag at `path`."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    header_type, time_type = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    image_type, imu_type = types["sensor_msgs/msg/Image"], types["sensor_msgs/msg/Imu"]
    vector, quaternion = types["geometry_msgs/msg/Vector3"], types["geometry_msgs/msg/Quaternion"]

    def header(t, frame):
        return header_type(stamp=time_type(sec=int(t), nanosec=int(round((t % 1) * 1e9))), frame_id=frame)

    telemetry = in_image_axes(read_gopro_telemetry(video))
    accel, gyro = telemetry.imu.accel @ MOUNT, telemetry.imu.gyro @ MOUNT  # each row R^T v: the IMU's axes
    with Writer(path, version=8) as writer:
        images = writer.add_connection("/camera/image_raw", image_type.__msgtype__, typestore=store)
        imu = writer.add_connection("/imu/data", imu_type.__msgtype__, typestore=store)
        if tf_static:
            tf_type, stamped, transform = (types[n] for n in ("tf2_msgs/msg/TFMessage", "geometry_msgs/msg/TransformStamped",
                                                              "geometry_msgs/msg/Transform"))
            x, y, z, w = Rotation.from_matrix(MOUNT).as_quat()
            message = tf_type(transforms=[stamped(header=header(EPOCH, "camera_optical"), child_frame_id="imu_link",
                                                  transform=transform(translation=vector(x=0.01, y=0.0, z=0.02),
                                                                      rotation=quaternion(x=x, y=y, z=z, w=w)))])
            connection = writer.add_connection("/tf_static", tf_type.__msgtype__, typestore=store)
            writer.write(connection, int(EPOCH * 1e9), store.serialize_cdr(message, tf_type.__msgtype__))
        kept = telemetry.imu.t < seconds
        for t, a, g in zip(telemetry.imu.t[kept], accel[kept], gyro[kept]):
            message = imu_type(header=header(EPOCH + t, "imu_link"), orientation=quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                               orientation_covariance=np.zeros(9), angular_velocity=vector(x=g[0], y=g[1], z=g[2]),
                               angular_velocity_covariance=np.zeros(9),
                               linear_acceleration=vector(x=a[0], y=a[1], z=a[2]),
                               linear_acceleration_covariance=np.zeros(9))
            writer.write(imu, int((EPOCH + t) * 1e9), store.serialize_cdr(message, imu_type.__msgtype__))
        for frame in VideoFrames(video):
            if frame.timestamp >= seconds:
                break
            pixels = cv2.resize(frame.image, size, interpolation=cv2.INTER_AREA)
            message = image_type(header=header(EPOCH + frame.timestamp, "camera_optical"), height=size[1], width=size[0],
                                 encoding="bgr8", is_bigendian=0, step=3 * size[0], data=pixels.ravel())
            writer.write(images, int((EPOCH + frame.timestamp) * 1e9), store.serialize_cdr(message, image_type.__msgtype__))
    return path
