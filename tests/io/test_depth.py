"""Depth images in millimetres, KITTI's units and metres; what is not a depth image is one sentence."""

import cv2
import numpy as np
import pytest

from egotrav.errors import InputError
from egotrav.io.depth import read_depth


def test_depth_files_in_millimetres_kitti_units_and_metres(tmp_path):
    millimetres = np.array([[0, 1500], [2500, 65535]], np.uint16)
    cv2.imwrite(str(tmp_path / "mm.png"), millimetres)
    depth = read_depth(tmp_path / "mm.png", 1000)
    assert np.isnan(depth[0, 0]) and depth[0, 1] == pytest.approx(1.5) and depth[1, 0] == pytest.approx(2.5)
    assert read_depth(tmp_path / "mm.png", depth_scale=256)[0, 1] == pytest.approx(1500 / 256)
    np.save(tmp_path / "metres.npy", np.array([[1.25, -1.0]], np.float32))
    metres = read_depth(tmp_path / "metres.npy", 1000)
    assert metres[0, 0] == pytest.approx(1.25) and np.isnan(metres[0, 1])


def test_a_picture_is_not_a_depth_image(tmp_path):
    (tmp_path / "rgb.png").write_bytes(b"not an image")
    with pytest.raises(InputError, match="single-channel depth"):
        read_depth(tmp_path / "rgb.png", 1000)
