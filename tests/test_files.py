"""The one atomic writer: a failed write keeps the old file and leaves nothing behind; the new file is synced
before it is renamed into place, under a temporary name that keeps the target's suffix."""

import os

import numpy as np
import pytest

from egotrav import files
from egotrav.files import write_file, write_text


def test_a_writer_that_fails_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = write_text(tmp_path / "result.json", "old")

    def failing(temporary):
        temporary.write_text("half")
        raise OSError("disk full")

    with pytest.raises(OSError):
        write_file(target, failing)
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["result.json"]


def test_the_new_file_is_synced_under_a_name_with_its_suffix_then_renamed(tmp_path, monkeypatch):
    synced, names = [], []
    monkeypatch.setattr(files.os, "fsync", lambda fd: synced.append(os.readlink(f"/proc/self/fd/{fd}")))
    write_file(tmp_path / "map.npz", lambda temporary: (names.append(temporary.name), np.savez(temporary, a=np.ones(2))))
    assert names[0].endswith(".npz") and names[0] != "map.npz"
    assert synced == [str(tmp_path / names[0])]
    assert np.load(tmp_path / "map.npz")["a"].tolist() == [1, 1]
