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


def mapped(registered: int, disagreement: float):
    import numpy as np

    from egotrav.camera import CameraModel
    from egotrav.poses.sfm import SfmResult

    camera = CameraModel(100.0, 100.0, 50.0, 50.0, width=100, height=100)
    return SfmResult([], np.zeros((0, 4, 4)), camera, np.zeros((0, 3)), np.zeros((0, 3), np.uint8), np.zeros(0, bool),
                     reprojection_error=disagreement, registered=registered, total=10)


def reconstruct_with(monkeypatch, tmp_path, incremental, denser_incremental=None):
    """reconstruct's choices with COLMAP's mappings stood in for: the incremental result on the keyframes
    (then `denser_incremental` on denser ones), the global one always acceptable. Returns the result and the
    keyframe sets mapped."""
    from egotrav.config import PosesConfig
    from egotrav.logs import Progress
    from egotrav.poses import sfm

    mapped_sets = []

    def mappings(images, names, work, config, size, calibration, badness, progress, mapper, earlier=None):
        mapped_sets.append(len(names))
        result = incremental if len(mapped_sets) == 1 else denser_incremental
        return sfm._Judge(8, badness), {"incremental": result}, 0

    monkeypatch.setattr(sfm, "_mappings", mappings)
    monkeypatch.setattr(sfm, "_global", lambda *args: mapped(10, 0.4))
    with Progress("test") as progress:
        result = sfm.reconstruct(tmp_path, [f"{i}.png" for i in range(10)], tmp_path / "work", PosesConfig(), 100,
                                 100, None, lambda r: r.reprojection_error, progress,
                                 denser=lambda: (tmp_path, [f"{i}.png" for i in range(20)]))
    return result, mapped_sets


def test_a_reconstruction_that_registers_all_but_disagrees_goes_to_the_global_mapper_without_denser_keyframes(
        monkeypatch, tmp_path):
    # The 4x walk's last 20 s chunk: incremental 60/60 at a disagreement of 1.71; denser, 119/119 at 1.61 after
    # 1580 s; the global mapper 0.44 in 95 s. Denser keyframes help a mapping that does not register.
    result, mapped_sets = reconstruct_with(monkeypatch, tmp_path, mapped(10, 1.7))
    assert mapped_sets == [10] and result.mapper == "global" and result.keyframe_retry is None


def test_a_reconstruction_that_registers_too_few_is_retried_on_denser_keyframes_first(monkeypatch, tmp_path):
    result, mapped_sets = reconstruct_with(monkeypatch, tmp_path, mapped(5, 0.2), mapped(20, 0.3))
    assert mapped_sets == [10, 20] and result.mapper == "incremental"
    assert result.keyframe_retry.startswith("incremental 5/10")
