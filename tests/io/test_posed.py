import json

import numpy as np
import pytest

from egotrav.annotate.footsteps import for_poses
from egotrav.config import FootstepsConfig
from egotrav.errors import InputError
from egotrav.io.posed import PosedRecording, checked_height
from egotrav.io.recording import Recording
from egotrav.synthetic import SyntheticWalk


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    return SyntheticWalk(duration=2.0, fps=5.0).write(tmp_path_factory.mktemp("walk"))


def as_poses_folder(walk, measured=1.4):
    """The walk's trajectory and camera as an `egotrav poses` folder that measured `measured` metres."""
    (walk / "poses.json").write_text(json.dumps({
        "recording": {"path": str(walk / "images"), "times": str(walk / "times.txt")},
        "scale_source": "imu", "camera_height_m": measured, "checks": {}}))
    return walk


def test_a_trajectory_and_calibration_open_with_the_given_height_and_the_formats_up(walk):
    posed = PosedRecording.open(Recording(path=walk / "images", times=walk / "times.txt",
                                          trajectory=walk / "trajectory.tum", calibration=walk / "camera.yaml"),
                                height=1.36)
    assert (posed.height, posed.height_source) == (1.36, "given")
    assert posed.up == "[0.0, 0.0, 1.0] from the tum convention" and posed.points is None
    assert (posed.camera.width, posed.camera.height) == (posed.source.width, posed.source.height)


def test_a_poses_folder_gives_its_frames_measured_height_and_trusted_alignment(walk):
    posed = PosedRecording.open(poses=as_poses_folder(walk))
    assert posed.recording.path == walk / "images" and posed.recording.trajectory == walk / "trajectory.tum"
    assert posed.height == 1.4 and posed.height_source.startswith("measured by egotrav poses")
    assert np.allclose(posed.track.up, [0, 0, 1]) and posed.up_source == "the poses' gravity alignment"
    with pytest.raises(InputError, match="not both"):
        PosedRecording.open(Recording(path=walk / "images", trajectory=walk / "trajectory.tum"), walk)
    with pytest.raises(InputError, match="28.6% off the 1.40 m"):
        PosedRecording.open(poses=walk, height=1.0)
    assert PosedRecording.open(poses=walk, height=1.0, accept_failed_checks=True).height == 1.0


def test_a_height_far_from_the_measured_one_is_refused_unless_accepted():
    assert checked_height(None, 1.67, False) == 1.67 and checked_height(1.6, 1.67, False) == 1.6
    assert checked_height(1.2, None, False) == 1.2  # no poses folder: nothing to compare with
    with pytest.raises(InputError, match="52.1% off the 1.67 m"):
        checked_height(0.8, 1.67, False)
    assert checked_height(0.8, 1.67, True) == 0.8


def test_up_reaches_the_footsteps_one_way(walk):
    posed = PosedRecording.open(Recording(path=walk / "images", times=walk / "times.txt",
                                          trajectory=walk / "trajectory.tum", calibration=walk / "camera.yaml"),
                                up=(0.0, 0.0, 2.0))
    assert for_poses(FootstepsConfig(height=1.3, up=(0.0, 0.0, 1.0)), posed).height == 1.3  # the same direction
    with pytest.raises(InputError, match="is not the poses' up"):
        for_poses(FootstepsConfig(height=1.3, up=(0.0, -1.0, 0.0)), posed)
    with pytest.raises(InputError, match="camera height is needed"):
        for_poses(FootstepsConfig(), posed)
