import cv2
import numpy as np
import pytest

from egotrav.camera import CameraModel
from egotrav.errors import InputError
from egotrav.io.calibration import Calibration, read_calibration, write_orbslam3

ORBSLAM3_V1_FISHEYE = """%YAML:1.0
---
File.version: "1.0"
Camera.type: "KannalaBrandt8"
Camera1.fx: 190.978477
Camera1.fy: 190.973307
Camera1.cx: 254.931706
Camera1.cy: 256.897442
Camera1.k1: 0.003482389402
Camera1.k2: 0.000715034845
Camera1.k3: -0.002053236141
Camera1.k4: 0.000202936736
Camera.width: 512
Camera.height: 512
Camera.fps: 20
IMU.T_b_c1: !!opencv-matrix
   rows: 4
   cols: 4
   dt: f
   data: [-0.99952504, 0.00750192, -0.02989013, 0.04557484,
           0.02961534, -0.03439736, -0.99896935, -0.07116180,
          -0.00852233, -0.99938008, 0.03415885, -0.04468125,
           0.0, 0.0, 0.0, 1.0]
"""

ORBSLAM3_V0_PINHOLE = """%YAML:1.0
Camera.type: "PinHole"
Camera.fx: 458.654
Camera.fy: 457.296
Camera.cx: 367.215
Camera.cy: 248.375
Camera.k1: -0.28340811
Camera.k2: 0.07395907
Camera.p1: 0.00019359
Camera.p2: 1.76187114e-05
Camera.width: 752
Camera.height: 480
Tbc: !!opencv-matrix
   rows: 4
   cols: 4
   dt: f
   data: [1.0, 0.0, 0.0, 0.1, 0.0, 1.0, 0.0, 0.2, 0.0, 0.0, 1.0, 0.3, 0.0, 0.0, 0.0, 1.0]
"""


def test_orbslam3_v1_kannala_brandt(tmp_path):
    path = tmp_path / "euroc_fisheye.yaml"
    path.write_text(ORBSLAM3_V1_FISHEYE)
    calibration = read_calibration(path)
    camera = calibration.camera
    assert camera.model == "kannala_brandt"
    assert (camera.fx, camera.cy, camera.width, camera.height) == (190.978477, 256.897442, 512, 512)
    assert camera.distortion == pytest.approx((0.003482389402, 0.000715034845, -0.002053236141, 0.000202936736))
    assert calibration.body_from_camera[0, 3] == pytest.approx(0.04557484)


def test_orbslam3_v0_pinhole_with_tbc(tmp_path):
    path = tmp_path / "euroc.yaml"
    path.write_text(ORBSLAM3_V0_PINHOLE)
    calibration = read_calibration(path, "orbslam3")
    assert calibration.camera.model == "radtan"
    assert calibration.camera.distortion == pytest.approx((-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05))
    assert calibration.body_from_camera[:3, 3] == pytest.approx([0.1, 0.2, 0.3])


def test_opencv_yaml_written_by_opencv(tmp_path):
    path = tmp_path / "opencv.yaml"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("image_width", 848)
    storage.write("image_height", 480)
    storage.write("camera_matrix", np.array([[420.0, 0, 424.5], [0, 421.0, 239.5], [0, 0, 1]]))
    storage.write("distortion_coefficients", np.array([[-0.25, 0.06, 0.001, -0.002, -0.005]]))
    storage.release()
    camera = read_calibration(path).camera
    assert camera.model == "radtan"
    assert (camera.fx, camera.fy, camera.cx, camera.cy) == (420.0, 421.0, 424.5, 239.5)
    assert camera.distortion == pytest.approx((-0.25, 0.06, 0.001, -0.002, -0.005))
    assert (camera.width, camera.height) == (848, 480)


def test_opencv_fisheye_model_reads_as_kannala_brandt(tmp_path):
    path = tmp_path / "fisheye.yaml"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("distortion_model", "fisheye")
    storage.write("camera_matrix", np.array([[300.0, 0, 424], [0, 300.0, 240], [0, 0, 1]]))
    storage.write("distortion_coefficients", np.array([0.05, -0.01, 0.003, -0.0007]))
    storage.release()
    assert read_calibration(path, "opencv").camera.model == "kannala_brandt"


def test_kitti_calib_picks_the_camera_and_its_baseline(kitti_dir):
    left = read_calibration(kitti_dir / "calib.txt", "kitti", 0)
    assert left.camera.fx == pytest.approx(707.0912)
    assert left.camera.cx == pytest.approx(601.8873)
    assert np.allclose(left.body_from_camera, np.eye(4))
    right = read_calibration(kitti_dir / "calib.txt", "kitti", 1)
    # P1's fourth column is -fx * baseline: the right grey camera sits 0.537 m to the right of camera 0.
    assert right.body_from_camera[0, 3] == pytest.approx(379.8145 / 707.0912, rel=1e-6)
    with pytest.raises(InputError, match="cameras 0 to 3"):
        read_calibration(kitti_dir / "calib.txt", "kitti", 4)


@pytest.mark.parametrize("camera", [
    CameraModel(400, 401, 320, 240, "radtan", (-0.2, 0.05, 0.001, 0.002, -0.01), 640, 480),
    CameraModel(300, 300, 424, 240, "kannala_brandt", (0.05, -0.01, 0.003, -0.0007), 848, 480),
    CameraModel(500, 500, 300, 200, width=600, height=400),
])
def test_orbslam3_writer_round_trips(tmp_path, camera):
    body_from_camera = np.eye(4)
    body_from_camera[:3, 3] = [0.01, -0.02, 0.03]
    path = tmp_path / "camera.yaml"
    write_orbslam3(path, Calibration(camera, body_from_camera), fps=29.97)
    again = read_calibration(path)
    assert again.camera == camera
    assert np.allclose(again.body_from_camera, body_from_camera)


def test_bad_calibrations_get_one_sentence(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_calibration(tmp_path / "missing.yaml")
    (tmp_path / "junk.txt").write_text("hello: world\n")
    with pytest.raises(InputError, match="not a calibration egotrav knows"):
        read_calibration(tmp_path / "junk.txt")
    (tmp_path / "double_sphere.yaml").write_text('%YAML:1.0\nCamera.type: "DoubleSphere"\nCamera.fx: 1.0\n')
    with pytest.raises(InputError, match="not supported"):
        read_calibration(tmp_path / "double_sphere.yaml")
    (tmp_path / "no_cy.yaml").write_text('%YAML:1.0\nCamera.fx: 1.0\nCamera.fy: 1.0\nCamera.cx: 1.0\n')
    with pytest.raises(InputError, match="has no Camera.cy"):
        read_calibration(tmp_path / "no_cy.yaml")


def test_writer_takes_numpy_numbers(tmp_path):
    camera = CameraModel(np.float64(374.5), np.float64(374.5), np.float64(424.0), np.float64(240.0), "kannala_brandt",
                         tuple(np.array([0.05, -0.001, 0.0, 0.0])), 848, 480)
    write_orbslam3(tmp_path / "camera.yaml", Calibration(camera), fps=np.float64(29.97))
    assert read_calibration(tmp_path / "camera.yaml").camera == camera


def test_plain_intrinsics_and_orfd_calibrations(data_dir, tmp_path):
    kitti = read_calibration(data_dir / "kitti_depth" / "intrinsics.txt")
    assert (kitti.camera.fx, kitti.camera.cy) == (707.0493, 180.5066) and kitti.source.startswith("intrinsics")
    orfd = read_calibration(data_dir / "orfd" / "calib.txt")
    assert orfd.camera.fx == pytest.approx(1487.752825) and orfd.camera.cy == pytest.approx(376.483801)
    (tmp_path / "three.txt").write_text("# fx fy cx\n700 700 600\n")
    with pytest.raises(InputError, match="not a calibration egotrav knows"):
        read_calibration(tmp_path / "three.txt")


#: What ORB-SLAM3 1.0's Settings reader (src/Settings.cc: readCamera1, readImageInfo, readORB, readViewer)
#: requires of a monocular file, and the type its readParameter<> demands: "string", "int" (node.isInt()), or
#: "real" (isReal() or isInt()). KannalaBrandt8 needs k1..k4; a distorted PinHole k1, k2, p1, p2 (k3 optional).
ORBSLAM3_REQUIRED = {
    "Camera.type": "string", "Camera1.fx": "real", "Camera1.fy": "real", "Camera1.cx": "real", "Camera1.cy": "real",
    "Camera.width": "int", "Camera.height": "int", "Camera.fps": "int", "Camera.RGB": "int",
    "ORBextractor.nFeatures": "int", "ORBextractor.scaleFactor": "real", "ORBextractor.nLevels": "int",
    "ORBextractor.iniThFAST": "int", "ORBextractor.minThFAST": "int",
    **{f"Viewer.{key}": "real" for key in ("KeyFrameSize", "KeyFrameLineWidth", "GraphLineWidth", "PointSize",
                                          "CameraSize", "CameraLineWidth", "ViewpointX", "ViewpointY", "ViewpointZ",
                                          "ViewpointF")},
}
DISTORTION_REQUIRED = {"KannalaBrandt8": ("k1", "k2", "k3", "k4"), "PinHole": ("k1", "k2", "p1", "p2")}


@pytest.mark.parametrize("camera", [
    CameraModel(374.5, 374.5, 424.0, 240.0, "kannala_brandt", (0.057, -0.001, 0.0, 0.0), 848, 480),
    CameraModel(400, 401, 320, 240, "radtan", (-0.2, 0.05, 0.001, 0.002, -0.01), 640, 480),
    CameraModel(707.0912, 707.0912, 601.8873, 183.1104, width=1226, height=370),
])
def test_camera_yaml_has_every_key_orbslam3_requires(tmp_path, camera):
    path = tmp_path / "camera.yaml"
    write_orbslam3(path, Calibration(camera), fps=29.97002997)
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert storage.getNode("File.version").string() == "1.0"  # what makes ORB-SLAM3 use its Settings reader
    kind = storage.getNode("Camera.type").string()
    required = dict(ORBSLAM3_REQUIRED)
    if camera.model != "pinhole":
        required.update({f"Camera1.{k}": "real" for k in DISTORTION_REQUIRED[kind]})
    for key, kind_of_value in required.items():
        node = storage.getNode(key)
        assert not node.empty(), key
        assert {"string": node.isString(), "int": node.isInt(), "real": node.isReal() or node.isInt()}[kind_of_value], key
    assert storage.getNode("Camera.fps").real() == 30  # 29.97 is read as an integer there
    storage.release()


@pytest.mark.parametrize("change, says", [
    (("image_width: 848", "image_width: 1e999"), "positive whole pixels"),
    (("rows: 3\n   cols: 3", "rows: 3\n   cols: 4"), "camera_matrix is not a whole matrix"),
    (("rows: 3\n   cols: 3", "rows: 1\n   cols: 9"), "must be a 3 x 3 matrix"),
])
def test_damaged_opencv_values_found_by_fuzzing_are_one_sentence(tmp_path, change, says):
    """Found by the property tests: an infinite image size overflowed int(), and some damaged matrices made
    OpenCV's FileNode.mat() abort the process; matrices are now read element by element."""
    good = ("%YAML:1.0\n---\nimage_width: 848\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n"
            "   cols: 3\n   dt: d\n   data: [ 300., 0., 424., 0., 300., 240., 0., 0., 1. ]\n")
    (tmp_path / "calib.yaml").write_text(good)
    assert read_calibration(tmp_path / "calib.yaml", "opencv").camera.width == 848
    (tmp_path / "calib.yaml").write_text(good.replace(*change))
    with pytest.raises(InputError, match=says):
        read_calibration(tmp_path / "calib.yaml", "opencv")
