"""Work in a process of its own: the chunks of a long recording and the recordings of a campaign."""

import os
import subprocess
import sys
import time

import pytest

from egotrav.camera import CameraModel, check_image_size
from egotrav.errors import InputError
from egotrav.processes import in_own_process


def test_the_work_runs_in_another_process_that_says_why_it_failed():
    assert in_own_process("mapping chunk 000", os.getpid) != os.getpid()  # its memory goes back when it exits
    camera = CameraModel(300.0, 300.0, 320.0, 180.0, width=640, height=360)
    with pytest.raises(InputError, match="calib.yaml"):  # the work's own sentence comes back as it is
        in_own_process("mapping chunk 001", check_image_size, camera, 320, 180, "calib.yaml")
    with pytest.raises(InputError, match=r"^the process mapping chunk 002 died \(out of memory, or killed\): less$"):
        in_own_process("mapping chunk 002", os._exit, 9, hint="less")


KILLED_PARENT = """
from egotrav.processes import in_own_process
in_own_process("waiting", exec, "import os, time; open(%r, 'w').write(str(os.getpid())); time.sleep(600)")
"""


def test_the_process_dies_with_its_parent(tmp_path):
    """A run killed (-9) while a chunk maps leaves no process writing into the chunk's folder."""
    written = tmp_path / "child.pid"
    parent = subprocess.Popen([sys.executable, "-c", KILLED_PARENT % str(written)])
    for _ in range(1200):  # the child starting: up to two minutes on a busy machine
        if written.is_file() and written.read_text():
            break
        time.sleep(0.1)
    child = int(written.read_text())
    assert child != parent.pid
    parent.kill()
    parent.wait()
    for _ in range(600):
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError(f"the child process {child} outlived its parent")
