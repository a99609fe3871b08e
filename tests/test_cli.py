"""The command line as a user meets it: help on every verb, real runs, and one sentence for bad input."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from egotrav.synthetic import SyntheticWalk

from .io.test_video import write_plain_video

VERBS = ["poses", "footsteps", "annotate", "campaign", "prompt", "train", "predict", "export", "evaluate", "telemetry", "demo",
         "map", "navigate", "benchmark"]


def egotrav(*args) -> subprocess.CompletedProcess:
    """`egotrav ARGS` through the real entry point in this process (a fresh interpreter costs 3-10 s of
    imports on a 2-core machine): its exit status, stdout and stderr, taken at the file descriptors so that
    what libraries print from C counts too."""
    import os
    import tempfile

    from egotrav.cli import main

    saved_argv, args = sys.argv, [str(arg) for arg in args]
    sys.argv = ["egotrav", *args]
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        sys.stdout.flush(), sys.stderr.flush()
        saved = os.dup(1), os.dup(2)
        saved_streams = sys.stdout, sys.stderr
        os.dup2(out.fileno(), 1), os.dup2(err.fileno(), 2)
        sys.stdout, sys.stderr = out, err
        try:
            main()
            status = 0
        except SystemExit as stop:
            status = stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 1)
        finally:
            out.flush(), err.flush()
            sys.stdout, sys.stderr = saved_streams
            os.dup2(saved[0], 1), os.dup2(saved[1], 2)
            os.close(saved[0]), os.close(saved[1])
            sys.argv = saved_argv
        out.seek(0), err.seek(0)
        return subprocess.CompletedProcess(args, status, out.read(), err.read())


def egotrav_process(*args) -> subprocess.CompletedProcess:
    """`egotrav ARGS` in a fresh interpreter, as a user runs it."""
    return subprocess.run([sys.executable, "-m", "egotrav.cli", *map(str, args)], capture_output=True, text=True)


def test_every_verb_has_help():
    """In this process (a fresh one per verb took 2.4 s each); test_the_version_and_help_in_a_fresh_process
    runs one as a user does."""
    from typer.testing import CliRunner

    from egotrav.cli import app

    for verb in VERBS:
        result = CliRunner().invoke(app, [verb, "--help"], terminal_width=200)
        assert result.exit_code == 0 and "--out" in result.output, verb
    result = CliRunner().invoke(app, ["labels", "convert", "--help"], terminal_width=200)
    assert result.exit_code == 0 and "--classes" in result.output


def test_the_version_and_help_in_a_fresh_process():
    from egotrav import __version__

    version = egotrav_process("--version")
    assert version.returncode == 0 and version.stdout.strip() == f"egotrav {__version__}"
    help_ = egotrav_process("poses", "--help")
    assert help_.returncode == 0 and "--out" in help_.stdout and "--height" in help_.stdout


def test_footsteps_on_kitti(kitti_dir, tmp_path):
    result = egotrav("footsteps", "--frames", kitti_dir / "image_0", "--trajectory", kitti_dir / "poses.txt",
                     "--trajectory-format", "kitti", "--times", kitti_dir / "times.txt", "--calib", kitti_dir / "calib.txt",
                     "--calib-format", "kitti", "--camera", 0, "--height", 1.65, "--horizon", 3, "--up", "0,-1,0",
                     "--prompts", 3, "--out", tmp_path / "footsteps.jsonl", "--overlays", tmp_path / "overlays")
    assert result.returncode == 0, result.stderr
    records = [json.loads(line) for line in (tmp_path / "footsteps.jsonl").read_text().splitlines()]
    assert len(records) == 11 and len(records[0]["prompts"]) == 3
    assert len(list((tmp_path / "overlays").glob("*.png"))) == 11


@pytest.fixture(scope="module")
def walk_folder(tmp_path_factory):
    return SyntheticWalk(duration=0.5).write(tmp_path_factory.mktemp("walk"))


def footsteps_args(folder, **changes):
    args = {"--frames": folder / "images", "--trajectory": folder / "trajectory.tum", "--calib": folder / "camera.yaml",
            "--times": folder / "times.txt", "--height": 1.36, "--out": folder / "out.jsonl"}
    args.update(changes)
    return [item for key, value in args.items() if value is not None for item in (key, value)]


#: A progress line that a long step prints every 10 s when stderr is not a terminal.
PROGRESS = re.compile(r"^egotrav [\w ]+: .*\(\d+ s\)$")


def assert_one_sentence(result, *words):
    """Exit status 2, no traceback, and one sentence on stderr besides the progress lines of a long run."""
    assert result.returncode == 2
    assert "Traceback" not in result.stderr + result.stdout
    lines = [line for line in result.stderr.splitlines() if line.strip() and not PROGRESS.match(line)]
    assert len(lines) == 1, result.stderr
    for word in words:
        assert word in lines[0]


def test_bad_input_ends_in_one_sentence(walk_folder, tmp_path, gopro_video):
    nan = tmp_path / "nan.tum"
    nan.write_text("0 0 0 0 0 0 0 1\n0.1 nan 0 0 0 0 0 1\n")
    assert_one_sentence(egotrav("footsteps", *footsteps_args(walk_folder, **{"--trajectory": nan})), "non-finite")
    assert_one_sentence(egotrav("footsteps", *footsteps_args(walk_folder, **{"--frames": tmp_path / "nothing"})),
                        "does not exist")
    assert_one_sentence(egotrav("footsteps", *footsteps_args(walk_folder, **{"--height": None})), "--height")
    assert_one_sentence(egotrav("footsteps", *footsteps_args(walk_folder, **{"--height": -1})), "--height", "greater than 0")
    small = SyntheticWalk(duration=0.2, width=160, height=120).write(tmp_path / "small")
    assert_one_sentence(egotrav("footsteps", *footsteps_args(walk_folder, **{"--calib": small / "camera.yaml"})),
                        "160x120", "320x240")
    (tmp_path / "notes.mp4").write_text("hello")
    assert_one_sentence(egotrav("telemetry", tmp_path / "notes.mp4", "--out", tmp_path / "t"), "not a readable video")
    truncated = tmp_path / "truncated.mp4"
    truncated.write_bytes(gopro_video.read_bytes()[:2_000_000])
    assert_one_sentence(egotrav("telemetry", truncated, "--out", tmp_path / "t"), "truncated")
    write_plain_video(tmp_path / "phone.mp4")
    assert_one_sentence(egotrav("telemetry", tmp_path / "phone.mp4", "--out", tmp_path / "t"), "no GoPro telemetry")


def test_telemetry_prints_a_summary(gopro_video, tmp_path):
    result = egotrav("telemetry", gopro_video, "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    assert "imu rate hz" in result.stdout and "3D" in result.stdout
    summary = json.loads((tmp_path / "telemetry.json").read_text())
    assert np.isclose(summary["fps"], 29.97)


def test_prompt_writes_a_mask(data_dir, tmp_path):
    image = data_dir / "gopro_max_walk/labels/images/frame_200.png"
    result = egotrav("prompt", image, "--points", "424,470;430,330;427,400", "--out", tmp_path / "mask.png")
    assert result.returncode == 0, result.stderr
    import cv2

    mask = cv2.imread(str(tmp_path / "mask.png"), cv2.IMREAD_GRAYSCALE)
    assert set(np.unique(mask)) == {0, 255} and mask[470, 424] == 255


