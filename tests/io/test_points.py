"""PLY point clouds: what poses writes, annotate reads back; other writers' binary files; damaged files."""

import numpy as np
import pytest

from egotrav.errors import InputError
from egotrav.io.points import read_points, write_ply


def test_written_points_read_back(tmp_path):
    points = np.array([[0.0, 1, 2], [3, -4, 5.5]])
    write_ply(tmp_path / "p.ply", points, np.array([[1, 2, 3], [4, 5, 6]], np.uint8))
    assert np.allclose(read_points(tmp_path / "p.ply"), points)


def test_binary_ply_with_other_properties(tmp_path):
    rows = np.array([(1.0, 2.0, 3.0, 0.5), (np.nan, 0.0, 0.0, 0.1), (4.0, 5.0, 6.0, 0.2)],
                    dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("nx", "<f4")])
    header = ("ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
              "property double z\nproperty float nx\nend_header\n")
    (tmp_path / "b.ply").write_bytes(header.encode() + rows.tobytes())
    assert read_points(tmp_path / "b.ply").tolist() == [[1, 2, 3], [4, 5, 6]]  # the NaN row is dropped
    (tmp_path / "b.ply").write_bytes(header.replace("vertex 3", "vertex 2").encode() + rows.tobytes())
    with pytest.raises(InputError, match="28 bytes after the 2 vertices"):
        read_points(tmp_path / "b.ply")


def test_what_follows_the_vertices_may_be_faces(tmp_path):
    """Only a file of vertices alone is read strictly to its end: another element's rows may follow them."""
    (tmp_path / "mesh.ply").write_text("ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                                       "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                                       "end_header\n1 2 3\n4 5 6\n2 0 1\n")
    assert read_points(tmp_path / "mesh.ply").tolist() == [[1, 2, 3], [4, 5, 6]]


@pytest.mark.parametrize("text, says", [
    ("not a ply", "is not a PLY"),
    ("ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nend_header\n1 2\n3 4\n", "x, y and z"),
    ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n",
     "its header says 3"),
    ("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 a 3\n",
     "fewer or other vertices"),
    ("ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar int x\nend_header\n", "not a plain number"),
    ("ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
     "1 2 3\n4 5 6\n7 8 9\n", "more vertex lines than its header says \\(2\\)"),
    ("ply\nformat wavefront 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
     "1 2 3\n", "neither ascii nor binary"),
])
def test_damaged_point_clouds_are_one_sentence(tmp_path, text, says):
    (tmp_path / "bad.ply").write_text(text)
    with pytest.raises(InputError, match=says):
        read_points(tmp_path / "bad.ply")


def test_a_missing_point_cloud_is_one_sentence(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_points(tmp_path / "none.ply")
