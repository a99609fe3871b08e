"""The same recording gives byte-identical poses, footsteps and labels run after run, quiet or beside a busy
CPU: a comparison between two settings means something only when one setting gives one result."""

import subprocess
import sys
from contextlib import contextmanager

from egotrav.annotate.footsteps import run_footsteps
from egotrav.annotate.pipeline import run_annotate
from egotrav.config import FootstepsConfig, PosesConfig, load_profile
from egotrav.io.recording import Recording
from egotrav.poses.pipeline import run_poses
from egotrav.io.posed import PosedRecording

from ..conftest import BAG_TOPICS, poses_command
from .test_pipeline import errors_against_truth


@contextmanager
def busy_cpu(processes: int = 1):
    """A CPU-bound process beside the work (and beside the suite's other worker): COLMAP's threads then
    finish in another order than on a quiet machine. Before the fix, two runs of the walk beside two busy
    processes gave trajectories that differed from the first in 317 values."""
    load = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(processes)]
    try:
        yield
    finally:
        for process in load:
            process.kill()
            process.wait()


def labels_of(poses, out, frames):
    posed = PosedRecording.open(poses=poses)
    out.mkdir()
    run_footsteps(posed, out / "footsteps.jsonl", FootstepsConfig(horizon=3.0))
    summary = run_annotate(posed, out / "data", load_profile("urban"), select=f"list:{frames}")
    assert summary.written == 2
    return {path.relative_to(out).as_posix(): path.read_bytes()
            for path in [out / "footsteps.jsonl", *sorted((out / "data").glob("labels/*.png")),
                         *sorted((out / "data").glob("masks/*.png"))]}


def test_the_global_mapper_takes_over_when_the_incremental_one_cannot_start_and_repeats(kitti_dir, tmp_path):
    # Six keyframes of a straight drive: the incremental mapper finds no initial pair, GLOMAP maps them.
    recording = Recording(path=kitti_dir / "image_0", times=kitti_dir / "times.txt")
    config, calib = PosesConfig(min_keyframes=3, retry_keyframe_factor=1), kitti_dir / "calib.txt"
    first = run_poses(recording, tmp_path / "first", config, calib=calib, height=1.65)
    assert first.total_keyframes == 6 and first.registered_keyframes == 6
    assert first.mapper == "global" and "not acceptable" in first.mapper_reason
    assert first.keyframe_retry is None
    assert errors_against_truth(tmp_path / "first", kitti_dir)[2] < 0.01  # the shape; six frames give a weaker scale (5 %)
    with busy_cpu():
        run_poses(recording, tmp_path / "again", config, calib=calib, height=1.65)
    for name in ("trajectory.tum", "points.ply"):
        assert (tmp_path / "first" / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name


def test_poses_footsteps_and_labels_repeat_beside_a_busy_cpu(bag_poses, walk_bag, tmp_path):
    # The walk's first seconds as a bag: the incremental mapper, the lens estimate, the IMU's scale and
    # gravity, as on the GoPro walk, in a fifth of its time.
    first, _ = bag_poses  # the session's run, made beside whatever else the suite runs
    with busy_cpu():
        poses_command(tmp_path / "again", walk_bag, *BAG_TOPICS)
    for name in ("trajectory.tum", "camera.yaml", "points.ply"):
        assert (first / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name
    (tmp_path / "frames.txt").write_text("30\n75\n")
    expected = labels_of(first, tmp_path / "first", tmp_path / "frames.txt")
    with busy_cpu():
        again = labels_of(tmp_path / "again", tmp_path / "second", tmp_path / "frames.txt")
    assert again.keys() == expected.keys() and len(expected) == 5
    assert [name for name in expected if again[name] != expected[name]] == []
