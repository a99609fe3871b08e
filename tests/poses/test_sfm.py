"""COLMAP's log: everything goes to stderr (which reconstruct sends to colmap.log in the output folder), no
file to the system's temporary folder, not even after a bundle adjustment turns glog's logtostderr off."""

import os
import subprocess
import sys

LOG_TWICE = """
import os, pycolmap
import egotrav.poses.sfm
pycolmap.bundle_adjustment(pycolmap.Reconstruction(), pycolmap.BundleAdjustmentOptions())
pycolmap.logging.warning("after the bundle adjustment")
"""


def test_colmap_writes_no_log_file(tmp_path):
    env = {**os.environ, "TMPDIR": str(tmp_path), "PYTHONPATH": os.pathsep.join(sys.path)}
    result = subprocess.run([sys.executable, "-c", LOG_TWICE], cwd=tmp_path, env=env, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert "Global bundle adjustment" in result.stderr and "after the bundle adjustment" in result.stderr
    assert not list(tmp_path.iterdir())
