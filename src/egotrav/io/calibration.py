"""Calibration files: ORB-SLAM3 settings YAML (0.x and 1.0 styles), OpenCV YAML, KITTI calib.txt, and the
plain pinhole files that RGB-D datasets ship (a `fx fy cx cy` line; ORFD's `cam_K:` row).

ORB-SLAM3 and OpenCV both write OpenCV FileStorage YAML (`%YAML:1.0`, `!!opencv-matrix`), which the
standard YAML parser rejects, so both are read with OpenCV's own reader.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from egotrav.camera import CameraModel
from egotrav.errors import InputError
from egotrav.files import write_text

FORMATS = ("orbslam3", "opencv", "kitti", "intrinsics", "orfd")


@dataclass(frozen=True)
class Calibration:
    """A camera model and its pose in the body frame that a trajectory tracks.

    `body_from_camera` is identity when the trajectory is the camera's own; ORB-SLAM3's inertial modes
    track the IMU body (its `IMU.T_b_c1` / `Tbc`), and KITTI's poses track camera 0 (P1..P3 sit on a
    stereo baseline from it).
    """

    camera: CameraModel
    body_from_camera: np.ndarray = field(default_factory=lambda: np.eye(4))
    source: str = ""


def read_calibration(path: str | Path, fmt: str | None = None, camera_index: int = 0) -> Calibration:
    """Read a calibration file; `fmt` is one of FORMATS or None to tell from the content."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"calibration file {path} does not exist")
    fmt = fmt or _guess_format(path)
    if fmt not in FORMATS:
        raise InputError(f"unknown calibration format {fmt!r}; use one of {', '.join(FORMATS)}")
    try:
        return _read(path, fmt, camera_index)
    except InputError as error:  # a camera that cannot be (zero focal length...): say which file holds it
        raise InputError(str(error) if str(path) in str(error) else f"{path}: {error}") from None
    except np.linalg.LinAlgError:
        raise InputError(f"{path} holds a projection matrix that cannot be inverted") from None


def _read(path: Path, fmt: str, camera_index: int) -> Calibration:
    if fmt == "kitti":
        return read_kitti_calib(path, camera_index)
    if fmt == "intrinsics":
        return read_intrinsics(path)
    if fmt == "orfd":
        return read_orfd_calib(path)
    storage = _open_storage(path)
    try:
        return read_orbslam3(storage, path) if fmt == "orbslam3" else read_opencv(storage, path)
    except cv2.error:  # a key of the wrong kind: a matrix cut short, a scalar where a map belongs
        raise InputError(
            f"{path} is damaged: one of its values is not of the kind its key needs (a matrix cut short?)"
        ) from None
    finally:
        storage.release()


def _guess_format(path: Path) -> str:
    text = path.read_text(errors="replace")
    if text.lstrip().startswith("P0:") or "\nP0:" in text:
        return "kitti"
    if "camera_matrix" in text:
        return "opencv"
    if "Camera.fx" in text or "Camera1.fx" in text:
        return "orbslam3"
    if "cam_K:" in text:
        return "orfd"
    if len(_number_lines(text)[:1]) == 1 and len(_number_lines(text)[0]) == 4:
        return "intrinsics"
    raise InputError(
        f"{path} is not a calibration egotrav knows (ORB-SLAM3 settings, OpenCV YAML, KITTI calib.txt, "
        "a 'fx fy cx cy' line, ORFD cam_K)"
    )


def _text(path: Path) -> str:
    """A calibration file's text, or one sentence for a binary file."""
    try:
        return Path(path).read_text()
    except UnicodeDecodeError:
        raise InputError(f"{path} is not a text file: give a calibration file") from None


def _number_lines(text: str) -> list[list[float]]:
    """The lines of a text file that hold only numbers, comments (#) left out."""
    rows = []
    for line in text.splitlines():
        line = line.split("#")[0].strip()
        try:
            rows.append([float(v) for v in line.split()] if line else None)
        except ValueError:
            rows.append(None)
    return [row for row in rows if row]


def _keyed_rows(path: Path) -> dict[str, np.ndarray]:
    """`key: n n n ...` rows (KITTI calib.txt, ORFD calib files)."""
    rows = {}
    for line in _text(path).splitlines():
        key, _, values = line.partition(":")
        if values.strip():
            try:
                rows[key.strip()] = np.array([float(v) for v in values.split()])
            except ValueError:
                raise InputError(f"{path}: the row {key.strip()} holds something that is not a number") from None
    return rows


def _open_storage(path: Path) -> cv2.FileStorage:
    try:
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except cv2.error as error:
        raise InputError(f"{path} is not valid OpenCV YAML ({str(error).strip().splitlines()[-1]})") from None
    except SystemError:  # what OpenCV's parser raises for a tab or an unclosed bracket
        raise InputError(f"{path} is not valid OpenCV YAML (a syntax error: a tab, or an unclosed bracket?)") from None
    if not storage.isOpened():
        raise InputError(f"{path} could not be opened as OpenCV YAML")
    if not storage.root().isMap():
        storage.release()
        raise InputError(f"{path} holds no keys (OpenCV YAML calibrations are maps of named values)")
    return storage


def _number(storage: cv2.FileStorage, key: str, path: Path, default: float | None = None) -> float:
    node = storage.getNode(key)
    if node.empty():
        if default is None:
            raise InputError(f"{path} has no {key}")
        return default
    return float(node.real())


def _matrix(node: cv2.FileNode, what: str, path: Path, shape: tuple[int, int] | None = None) -> np.ndarray:
    """An `!!opencv-matrix` (rows, cols, data) or `!!opencv-nd-matrix` (sizes, data) read element by element:
    OpenCV's own FileNode.mat() aborts the whole process on some damaged matrices, where this is one
    sentence. `shape`: the one it must have."""

    def whole(value: cv2.FileNode) -> int | None:
        number = value.real() if not value.empty() and (value.isInt() or value.isReal()) else None
        return int(number) if number is not None and math.isfinite(number) and number == int(number) else None

    dims, data = None, None
    if node.isMap():
        data, sizes = node.getNode("data"), node.getNode("sizes")
        if sizes.isSeq():
            dims = [whole(sizes.at(i)) for i in range(sizes.size())]
        else:
            dims = [whole(node.getNode("rows")), whole(node.getNode("cols"))]
    sizes_found = [d for d in dims or [] if d is not None and d >= 1]
    if (
        data is None
        or not data.isSeq()
        or not dims
        or len(sizes_found) != len(dims)
        or data.size() != math.prod(sizes_found)
        or not all(data.at(i).isInt() or data.at(i).isReal() for i in range(data.size()))
    ):
        raise InputError(f"{path}: {what} is not a whole matrix (its sizes, and that many numbers in data)")
    matrix = np.array([data.at(i).real() for i in range(data.size())], dtype=float).reshape(sizes_found)
    if shape is not None and matrix.shape != shape:
        raise InputError(f"{path}: {what} must be a {shape[0]} x {shape[1]} matrix, not {' x '.join(map(str, dims))}")
    return matrix


def _size(storage: cv2.FileStorage, width_key: str, height_key: str, path: Path) -> tuple[int | None, int | None]:
    width, height = storage.getNode(width_key), storage.getNode(height_key)
    if width.empty() or height.empty():
        return None, None
    values = width.real(), height.real()
    if not all(math.isfinite(value) for value in values):  # CameraModel refuses the other bad sizes
        raise InputError(f"{path}: the image size must be positive whole pixels, not {values[0]:g}x{values[1]:g}")
    return int(values[0]), int(values[1])


def read_orbslam3(storage: cv2.FileStorage, path: Path) -> Calibration:
    """ORB-SLAM3 settings: the 1.0 style (`File.version: "1.0"`, `Camera1.fx`) or the 0.x style (`Camera.fx`)."""
    version = storage.getNode("File.version")
    prefix = "Camera1." if (not version.empty() and version.string() == "1.0") else "Camera."
    camera_type = storage.getNode("Camera.type")
    kind = camera_type.string() if not camera_type.empty() else "PinHole"
    if kind not in ("PinHole", "KannalaBrandt8"):
        raise InputError(f"{path}: camera type {kind!r} is not supported (PinHole or KannalaBrandt8)")
    intrinsics = [_number(storage, prefix + name, path) for name in ("fx", "fy", "cx", "cy")]
    if kind == "KannalaBrandt8":
        model, distortion = "kannala_brandt", tuple(_number(storage, f"{prefix}k{i}", path) for i in range(1, 5))
    else:
        distortion = tuple(_number(storage, prefix + n, path, 0.0) for n in ("k1", "k2", "p1", "p2", "k3"))
        if distortion[4] == 0.0:
            distortion = distortion[:4]
        model = "radtan" if any(distortion) else "pinhole"
        distortion = distortion if model == "radtan" else ()
    width, height = _size(storage, "Camera.width", "Camera.height", path)
    transform = storage.getNode("IMU.T_b_c1" if prefix == "Camera1." else "Tbc")
    body_from_camera = np.eye(4) if transform.empty() else _matrix(transform, "the IMU-camera transform", path, (4, 4))
    fx, fy, cx, cy = intrinsics
    camera = CameraModel(fx, fy, cx, cy, model=model, distortion=distortion, width=width, height=height)
    return Calibration(camera, body_from_camera, f"orbslam3:{path}")


def read_opencv(storage: cv2.FileStorage, path: Path) -> Calibration:
    """OpenCV calibration output: `camera_matrix`, `distortion_coefficients`, `image_width`/`image_height`.

    `distortion_model: fisheye` (OpenCV's cv::fisheye, four coefficients) reads as Kannala-Brandt.
    """
    matrix_node = storage.getNode("camera_matrix")
    if matrix_node.empty():
        raise InputError(f"{path} has no camera_matrix")
    matrix = _matrix(matrix_node, "camera_matrix", path, (3, 3))
    coefficients_node = storage.getNode("distortion_coefficients")
    coefficients = (
        () if coefficients_node.empty() else tuple(_matrix(coefficients_node, "distortion_coefficients", path).ravel())
    )
    model_node = storage.getNode("distortion_model")
    fisheye = not model_node.empty() and model_node.string().lower() in ("fisheye", "equidistant", "kannala_brandt")
    if fisheye:
        model = "kannala_brandt"
    elif len(coefficients) > 5 and any(coefficients[5:]):
        raise InputError(f"{path}: the rational distortion model (k4..k6) is not supported; use k1 k2 p1 p2 k3")
    else:
        coefficients = coefficients[:5]
        model = "radtan" if any(coefficients) else "pinhole"
        coefficients = coefficients if model == "radtan" else ()
    width, height = _size(storage, "image_width", "image_height", path)
    try:
        camera = CameraModel(matrix[0, 0], matrix[1, 1], matrix[0, 2], matrix[1, 2], model, coefficients, width, height)
    except ValueError as error:
        raise InputError(f"{path}: {error}") from None
    return Calibration(camera, np.eye(4), f"opencv:{path}")


def read_kitti_calib(path: Path, camera_index: int = 0) -> Calibration:
    """KITTI odometry calib.txt: rectified projection matrices P0..P3 (`--camera` picks one).

    P_i = K [I | K^-1 p_i] maps camera-0 coordinates into camera i, so camera i's centre is at -K^-1 p_i
    in camera 0's frame; that offset becomes `body_from_camera`, camera 0 being what KITTI's poses track.
    """
    if camera_index not in range(4):
        raise InputError(f"KITTI has cameras 0 to 3, not {camera_index}")
    rows = _keyed_rows(path)
    key = f"P{camera_index}"
    if key not in rows or rows[key].size != 12:
        raise InputError(f"{path} has no 12-number row {key}")
    projection = rows[key].reshape(3, 4)
    intrinsics = projection[:, :3]
    camera = CameraModel(intrinsics[0, 0], intrinsics[1, 1], intrinsics[0, 2], intrinsics[1, 2])
    offset = np.linalg.solve(intrinsics, projection[:, 3])  # camera_i = camera_0 + offset
    body_from_camera = np.eye(4)
    body_from_camera[:3, 3] = -offset
    return Calibration(camera, body_from_camera, f"kitti:{path}:P{camera_index}")


def read_intrinsics(path: Path) -> Calibration:
    """A pinhole camera from the first line of four numbers, fx fy cx cy (the bundled KITTI depth frame's)."""
    rows = _number_lines(_text(path))
    if not rows or len(rows[0]) != 4:
        raise InputError(f"{path} holds no line of four numbers fx fy cx cy")
    fx, fy, cx, cy = rows[0]
    return Calibration(CameraModel(fx, fy, cx, cy), np.eye(4), f"intrinsics:{path}")


def read_orfd_calib(path: Path) -> Calibration:
    """ORFD's per-frame calibration: `cam_K:` is the row-major 3 x 3 intrinsic matrix of the rectified image."""
    rows = _keyed_rows(path)
    if "cam_K" not in rows or rows["cam_K"].size != 9:
        raise InputError(f"{path} has no 9-number row cam_K")
    k = rows["cam_K"].reshape(3, 3)
    camera = CameraModel(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]))
    return Calibration(camera, np.eye(4), f"orfd:{path}")


#: ORB-SLAM3's own monocular example values for the settings its 1.0 reader requires beside the camera
#: (Settings::readORB and Settings::readViewer in src/Settings.cc; the viewer's are required while it runs).
ORBSLAM3_DEFAULTS = {
    "ORBextractor.nFeatures": 1000,
    "ORBextractor.scaleFactor": 1.2,
    "ORBextractor.nLevels": 8,
    "ORBextractor.iniThFAST": 20,
    "ORBextractor.minThFAST": 7,
    "Viewer.KeyFrameSize": 0.05,
    "Viewer.KeyFrameLineWidth": 1.0,
    "Viewer.GraphLineWidth": 0.9,
    "Viewer.PointSize": 2.0,
    "Viewer.CameraSize": 0.08,
    "Viewer.CameraLineWidth": 3.0,
    "Viewer.ViewpointX": 0.0,
    "Viewer.ViewpointY": -0.7,
    "Viewer.ViewpointZ": -1.8,
    "Viewer.ViewpointF": 500.0,
}


def write_orbslam3(path: str | Path, calibration: Calibration, fps: float) -> None:
    """Write ORB-SLAM3 1.0 settings (PinHole or KannalaBrandt8) that its Settings reader loads as they are:
    the integers it reads as integers (image size, a frame rate rounded to whole frames per second), the
    distortion its camera type needs, and its example ORB extractor and viewer values. read_orbslam3 reads
    it back."""
    camera = calibration.camera
    if camera.width is None or camera.height is None:
        raise InputError("ORB-SLAM3 settings need the image size: the camera has none")
    kind = "KannalaBrandt8" if camera.model == "kannala_brandt" else "PinHole"
    names = ("k1", "k2", "k3", "k4") if camera.model == "kannala_brandt" else ("k1", "k2", "p1", "p2", "k3")
    lines = ["%YAML:1.0", "---", 'File.version: "1.0"', f'Camera.type: "{kind}"']
    lines += [
        f"Camera1.{name}: {float(value)!r}"
        for name, value in zip(("fx", "fy", "cx", "cy"), (camera.fx, camera.fy, camera.cx, camera.cy), strict=True)
    ]
    lines += [f"Camera1.{name}: {float(value)!r}" for name, value in zip(names, camera.distortion, strict=False)]
    lines += [
        f"Camera.width: {int(camera.width)}",
        f"Camera.height: {int(camera.height)}",
        f"Camera.fps: {max(1, round(fps))}",
        "Camera.RGB: 0  # 0: BGR frames, as OpenCV reads images",
    ]
    lines += [f"{key}: {value!r}" for key, value in ORBSLAM3_DEFAULTS.items()]
    if not np.allclose(calibration.body_from_camera, np.eye(4)):
        data = ", ".join(repr(float(v)) for v in calibration.body_from_camera.ravel())
        lines += ["IMU.T_b_c1: !!opencv-matrix", "   rows: 4", "   cols: 4", "   dt: d", f"   data: [{data}]"]
    write_text(path, "\n".join(lines) + "\n")
