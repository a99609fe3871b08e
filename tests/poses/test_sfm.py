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


def test_the_judge_never_takes_one_reconstruction_for_another():
    """The judge remembers each reconstruction's badness. Keyed by id(), a reconstruction made after another
    was freed could take its id, and with it the freed one's badness: under load, the walk's global
    reconstruction (disagreement 0.22) was once judged with an incremental one's (inf), so the incremental one
    was kept and the recording failed its ground check, with every COLMAP output byte-identical to a passing
    run. CPython reuses a freed object's memory at once: judged by id(), the second result here got the first's
    badness."""
    import dataclasses

    import numpy as np

    from egotrav.camera import CameraModel
    from egotrav.poses.sfm import SfmResult, _Judge

    judge = _Judge(enough=1, badness=lambda result: float(result.reprojection_error))
    camera = CameraModel(100.0, 100.0, 50.0, 50.0, width=100, height=100)
    kept = SfmResult([], np.zeros((0, 4, 4)), camera, np.zeros((0, 3)), np.zeros((0, 3), np.uint8),
                     np.zeros(0, bool), reprojection_error=float("inf"), registered=1, total=1)
    for error in (5.0, 4.0, 3.0, 2.0, 0.5):  # each attempt's result dropped before the next is made
        result = dataclasses.replace(kept, reprojection_error=error)
        assert judge.badness(result) == error
        assert judge.acceptable(result) == (error <= 1.0)
        del result
    assert judge.badness(kept) == float("inf")
