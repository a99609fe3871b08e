"""`egotrav map` on a robot: the pipelined loop makes the map the sequential one makes, a ROS 2 bag of the
same RGB-D frames and poses maps as their folder does, and the run is written as a ROS 2 bag (MCAP) of
standard messages that rosbags reads back."""

import shutil

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from egotrav.config import MapConfig, PlanConfig
from egotrav.deploy.mapfile import MapFile
from egotrav.deploy.navigate import GRID_TOPIC, IMAGE_TOPIC, run_map
from egotrav.geometry import make_pose
from egotrav.errors import InputError
from egotrav.io.recording import Recording

from .bags import CAMERA_FRAME, DEPTH, ODOM, POSE, RGB, write_rgbd_bag
from .test_runtime_static import onnx  # noqa: F401 (a fixture: a small exported model with a varied output)

FRAMES = 3
CONFIG = MapConfig(depth_scale=256, size=30, resolution=0.1)


@pytest.fixture(scope="module")
def walk(data_dir, tmp_path_factory):
    """The bundled KITTI RGB-D frame three times, the camera 0.8 m further forward and turned 3 degrees more
    each time: a folder with its TUM trajectory, its traversability images, and its calibration."""
    root = tmp_path_factory.mktemp("walk")
    source = data_dir / "kitti_depth"
    poses = [make_pose(Rotation.from_euler("y", 3 * k, degrees=True).as_matrix(), [0.0, 0.0, 0.8 * k])
             for k in range(FRAMES)]
    for sub in ("rgb", "depth", "traversability"):
        (root / sub).mkdir()
        for k in range(FRAMES):
            shutil.copy(source / sub / "0000000005.png", root / sub / f"{k:06d}.png")
    lines = []
    for k, pose in enumerate(poses):
        x, y, z, w = Rotation.from_matrix(pose[:3, :3]).as_quat()
        lines.append(f"{0.1 * k} {pose[0, 3]} {pose[1, 3]} {pose[2, 3]} {x} {y} {z} {w}")
    (root / "trajectory.tum").write_text("\n".join(lines) + "\n")
    shutil.copy(source / "intrinsics.txt", root / "intrinsics.txt")
    return root, poses


def folder_input(root):
    return Recording(path=root, trajectory=root / "trajectory.tum", calibration=root / "intrinsics.txt")


def layers(folder):
    return MapFile.read(folder).layers


def assert_same_map(first, second, exact=True):
    a, b = layers(first), layers(second)
    assert set(a) == set(b)
    for name in a:
        if exact:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
        else:
            np.testing.assert_allclose(a[name], b[name], atol=1e-4, err_msg=name)
    assert np.isfinite(a["elevation"]).sum() > 1000  # the frames did reach the map


def test_the_pipelined_loop_makes_the_sequential_map(walk, onnx, tmp_path):  # noqa: F811
    root, _ = walk
    summaries = {}
    for pipeline in (True, False):
        config = CONFIG.model_copy(update={"pipeline": pipeline})
        summaries[pipeline] = run_map(folder_input(root), tmp_path / str(pipeline), config, model=onnx,
                                      backend="onnxruntime")
    assert_same_map(tmp_path / "True", tmp_path / "False")
    for pipeline, summary in summaries.items():
        assert summary.frames == FRAMES and summary.pipeline is pipeline
        assert 0 < summary.loop_hz < 1000  # no frame goes through the estimator and the map in a millisecond
    # In sequence each interval between map updates holds a whole estimate, so with 3 frames the median
    # interval is at least half the median estimate.
    assert summaries[False].loop_hz <= 2 * summaries[False].estimator_hz
    semantic = layers(tmp_path / "True")["semantic"]
    assert semantic.std() > 0.01  # the model's varied output did reach the semantic layer


@pytest.mark.parametrize("poses", ["PoseStamped", "Odometry and /tf_static"])
def test_a_bag_of_the_frames_maps_as_their_folder(walk, tmp_path, poses):
    root, camera_poses = walk
    odometry = poses.startswith("Odometry")
    bag = write_rgbd_bag(root, tmp_path / "bag", camera_poses, odometry=odometry, depth_offset_s=0.004)
    run_map(folder_input(root), tmp_path / "folder", CONFIG, traversability=root / "traversability")
    summary = run_map(Recording(path=bag, image_topic=RGB, depth_topic=DEPTH, pose_topic=ODOM if odometry else POSE,
                                calibration=root / "intrinsics.txt"),
                      tmp_path / "from_bag", CONFIG, traversability=root / "traversability")
    assert summary.frames == FRAMES
    assert summary.left_out_frames == {"without depth": 0, "outside the poses": 0}
    assert_same_map(tmp_path / "folder", tmp_path / "from_bag", exact=not odometry)


def test_frames_without_depth_near_in_time_are_left_out_and_counted(walk, tmp_path):
    root, camera_poses = walk
    bag = write_rgbd_bag(root, tmp_path / "bag", camera_poses, depth_offset_s=0.05)  # beyond sync_tolerance
    with pytest.raises(InputError, match="gave no RGB-D frame"):
        run_map(Recording(path=bag, image_topic=RGB, depth_topic=DEPTH, pose_topic=POSE,
                          calibration=root / "intrinsics.txt"), tmp_path / "map", CONFIG)
    summary = run_map(Recording(path=bag, image_topic=RGB, depth_topic=DEPTH, pose_topic=POSE,
                                calibration=root / "intrinsics.txt"), tmp_path / "map",
                      CONFIG.model_copy(update={"sync_tolerance": 0.06}))
    assert summary.frames == FRAMES and summary.left_out_frames["without depth"] == 0


def test_the_run_is_written_as_a_ros2_mcap_bag_of_standard_messages(walk, tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    root, camera_poses = walk
    bag = write_rgbd_bag(root, tmp_path / "in", camera_poses)
    summary = run_map(Recording(path=bag, image_topic=RGB, depth_topic=DEPTH, pose_topic=POSE,
                                calibration=root / "intrinsics.txt"), tmp_path / "map", CONFIG,
                      traversability=root / "traversability", bag_out=tmp_path / "run")
    assert summary.bag == str(tmp_path / "run")
    assert [p.suffix for p in (tmp_path / "run").iterdir() if p.name != "metadata.yaml"] == [".mcap"]
    assert "storage_identifier: mcap" in (tmp_path / "run" / "metadata.yaml").read_text()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left
    saved = MapFile.read(tmp_path / "map")
    store = get_typestore(Stores.ROS2_HUMBLE)
    with AnyReader([tmp_path / "run"]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {IMAGE_TOPIC: "sensor_msgs/msg/Image", "/tf": "tf2_msgs/msg/TFMessage",
                         **{GRID_TOPIC.format(name): "nav_msgs/msg/OccupancyGrid"
                            for name in ("geometric", "semantic", "combined")}}
        for connection in reader.connections:  # the definitions written are ROS 2's own
            assert connection.msgdef.data == store.generate_msgdef(connection.msgtype, ros_version=2)[0]
        messages = {}
        for connection, stamp, raw in reader.messages():
            messages.setdefault(connection.topic, []).append((stamp, reader.deserialize(raw, connection.msgtype)))
    images = messages[IMAGE_TOPIC]
    assert len(images) == FRAMES
    expected = np.asarray(__import__("cv2").imread(str(root / "traversability" / "000000.png"), 0))
    for k, (stamp, image) in enumerate(images):
        assert (image.encoding, image.height, image.width, image.header.frame_id) == ("mono8", *expected.shape, CAMERA_FRAME)
        assert stamp == image.header.stamp.sec * 10**9 + image.header.stamp.nanosec
        np.testing.assert_array_equal(np.asarray(image.data).reshape(expected.shape), expected)  # 255 x p, as read
    # /tf: the camera in the map, the first level at the origin and the last where the map's robot is
    transforms = [message.transforms[0] for _, message in messages["/tf"]]
    assert [(t.header.frame_id, t.child_frame_id) for t in transforms] == [("map", CAMERA_FRAME)] * FRAMES
    assert (transforms[0].transform.translation.x, transforms[0].transform.translation.y) == (0, 0)
    last = transforms[-1].transform.translation
    assert (last.x, last.y) == pytest.approx(tuple(saved.robot[:2]))
    cells = saved.grid.cells
    for name in ("geometric", "semantic"):
        (_, grid), = messages[GRID_TOPIC.format(name)]
        assert (grid.info.width, grid.info.height, grid.header.frame_id) == (cells, cells, "map")
        assert grid.info.resolution == pytest.approx(0.1)
        corner = saved.grid.bounds[0]
        assert (grid.info.origin.position.x, grid.info.origin.position.y) == pytest.approx(tuple(corner))
        data = np.asarray(grid.data, np.int8).reshape(cells, cells).T  # back to rows along x
        known = data >= 0
        assert 0 < known.mean() < 1 and data.max() <= 100
        np.testing.assert_array_equal(data[known], np.round(100 * (1 - saved[name][known])).astype(np.int8))
    (_, combined), = messages[GRID_TOPIC.format("combined")]
    combined = np.asarray(combined.data, np.int8).reshape(cells, cells).T
    plan = PlanConfig()
    worst = np.flatnonzero(combined.ravel() == 100)  # obstacles, or nothing traversable
    assert worst.size and np.all((saved["geometric"].ravel()[worst] < plan.geometric_limit)
                                 | (saved["semantic"].ravel()[worst] == 0))


def test_an_existing_bag_folder_is_refused_before_any_work(walk, tmp_path):
    root, _ = walk
    (tmp_path / "run").mkdir()
    with pytest.raises(InputError, match="exists"):
        run_map(folder_input(root), tmp_path / "map", CONFIG, bag_out=tmp_path / "run")
    assert not (tmp_path / "map").exists()
