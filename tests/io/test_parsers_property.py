"""Property tests for every file parser a user's data reaches: whatever the bytes, a parser returns a value
or raises InputError (one sentence), never another exception. Inputs are random text and valid files
damaged the ways real files are: cut short, a token replaced by a nasty one, bytes inserted or deleted."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from egotrav.camera import CameraModel
from egotrav.errors import InputError
from egotrav.io.calibration import Calibration, read_calibration, write_orbslam3
from egotrav.io.dataset import DatasetReader, read_lines
from egotrav.io.trajectory import read_trajectory

DATA = Path(__file__).resolve().parents[2] / "data"
NASTY = ["nan", "inf", "-inf", "1e999", "-0", "0", "-1", "", " ", "\t", "[", "]", "{", "}", ":", ",", "%YAML:1.0",
         "---", "!!opencv-matrix", "\x00", "\xff", "é", "null", "\"", "'", "#", "\n", "\r\n", "..", "/", "P0:"]

EXAMPLES = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _orbslam3_text() -> str:
    camera = CameraModel(fx=300.0, fy=300.0, cx=160.0, cy=120.0, width=320, height=240)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "camera.yaml"
        write_orbslam3(path, Calibration(camera), fps=30.0)
        return path.read_text()


OPENCV = """%YAML:1.0
---
image_width: 320
image_height: 240
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 300., 0., 160., 0., 300., 120., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.01, -0.02, 0., 0., 0. ]
"""
VALID = {
    "orbslam3": _orbslam3_text(),
    "opencv": OPENCV,
    "kitti": (DATA / "kitti06" / "calib.txt").read_text(),
    "intrinsics": (DATA / "kitti_depth" / "intrinsics.txt").read_text(),
}
TUM = "".join(f"{0.1 * i:.1f} {0.5 * i} 0 0 0 0 0 1\n" for i in range(8))
KITTI_POSES = "".join("1 0 0 0 0 1 0 0 0 0 1 " + f"{0.5 * i}\n" for i in range(8))
KITTI_TIMES = "".join(f"{0.1 * i:.1f}\n" for i in range(8))


@st.composite
def damaged(draw, text: str) -> str:
    """`text` with a few edits: cut, a character range deleted, a nasty token inserted or put in its place."""
    for _ in range(draw(st.integers(1, 4))):
        where = draw(st.integers(0, len(text)))
        edit = draw(st.sampled_from(["cut", "delete", "insert", "replace"]))
        if edit == "cut":
            text = text[:where]
        elif edit == "delete":
            text = text[:where] + text[where + draw(st.integers(1, 20)):]
        else:
            token = draw(st.sampled_from(NASTY) | st.text(max_size=6))
            end = where + (draw(st.integers(1, 8)) if edit == "replace" else 0)
            text = text[:where] + token + text[end:]
    return text


def _only_input_errors(write, call) -> None:
    """Write the file(s), call the parser: any outcome but an exception other than InputError passes."""
    with tempfile.TemporaryDirectory() as folder:
        paths = write(Path(folder))
        try:
            call(*paths)
        except InputError as error:
            assert str(error) and "\n" not in str(error).strip()


def _write(name: str, content: str | bytes):
    def write(folder: Path):
        path = folder / name
        (path.write_bytes if isinstance(content, bytes) else path.write_text)(content, **(
            {} if isinstance(content, bytes) else {"encoding": "utf-8", "errors": "surrogateescape"}))
        return (path,)
    return write


@pytest.mark.parametrize("fmt", list(VALID))
@EXAMPLES
@given(data=st.data())
def test_calibration_files_only_raise_input_errors(fmt, data):
    text = data.draw(damaged(VALID[fmt]) | st.text(max_size=300))
    suffix = ".txt" if fmt in ("kitti", "intrinsics") else ".yaml"
    _only_input_errors(_write(f"calib{suffix}", text), lambda path: read_calibration(path, fmt))
    _only_input_errors(_write(f"calib{suffix}", text), lambda path: read_calibration(path))  # format guessed


@EXAMPLES
@given(content=st.binary(max_size=400))
def test_calibration_bytes_only_raise_input_errors(content):
    for fmt in (None, *VALID):
        _only_input_errors(_write("calib.yaml", content), lambda path: read_calibration(path, fmt))


@EXAMPLES
@given(data=st.data())
def test_tum_trajectories_only_raise_input_errors(data):
    text = data.draw(damaged(TUM) | st.text(max_size=300))
    _only_input_errors(_write("t.tum", text), lambda path: read_trajectory(path, "tum"))
    _only_input_errors(_write("t.txt", text), lambda path: read_trajectory(path, "orbslam3"))


@EXAMPLES
@given(data=st.data())
def test_kitti_poses_and_times_only_raise_input_errors(data):
    poses = data.draw(damaged(KITTI_POSES) | st.just(KITTI_POSES))
    times = data.draw(damaged(KITTI_TIMES) | st.just(KITTI_TIMES))

    def write(folder: Path):
        (folder / "poses.txt").write_text(poses, errors="surrogateescape")
        (folder / "times.txt").write_text(times, errors="surrogateescape")
        return folder / "poses.txt", folder / "times.txt"

    _only_input_errors(write, lambda p, t: read_trajectory(p, "kitti", t))


def _manifest_line(sample_id: str) -> str:
    return json.dumps({"id": sample_id, "frame": 0, "timestamp": 0.0, "footsteps": [[1.0, 2.0]]})


@EXAMPLES
@given(data=st.data())
def test_manifests_only_raise_input_errors(data):
    """The annotate writer's tolerant reader and the strict DatasetReader, on damaged manifests whose
    samples' files exist."""
    valid = "".join(_manifest_line(f"frame_{i:06d}") + "\n" for i in range(3))
    text = data.draw(damaged(valid) | st.text(max_size=200))

    def write(folder: Path):
        for sub in ("images", "labels"):
            (folder / sub).mkdir()
            for i in range(3):
                (folder / sub / f"frame_{i:06d}.png").write_bytes(b"")
        (folder / "manifest.jsonl").write_text(text, errors="surrogateescape")
        return (folder,)

    _only_input_errors(write, lambda folder: read_lines(folder / "manifest.jsonl"))
    _only_input_errors(write, lambda folder: DatasetReader(folder))


@EXAMPLES
@given(sample_id=st.text(max_size=30) | st.sampled_from(["../x", "/etc/passwd", ".hidden", "a/b", "..", "", "x" * 300]))
def test_a_manifest_id_is_a_plain_file_name_or_refused(sample_id):
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        (root / "manifest.jsonl").write_text(_manifest_line(sample_id) + "\n", errors="surrogateescape")
        for sub in ("images", "labels"):  # the sample's files, where the name can be a file at all
            (root / sub).mkdir()
            try:
                (root / sub / f"{sample_id}.png").write_bytes(b"")
            except (OSError, ValueError, UnicodeEncodeError):
                pass
        try:
            reader = DatasetReader(root)
        except InputError:
            return
        for sample in reader.samples:  # accepted ids name files inside the dataset, never elsewhere
            assert sample.image.resolve().parent == (root / "images").resolve()
            assert np.all([c not in sample.id for c in "/\\"])
