"""A verb's claim on its output: held while it runs, and gone again with the folders it made when the verb
fails, so a refused run leaves nothing behind."""

import pytest

from egotrav.errors import InputError
from egotrav.io.lock import LOCK_NAME, claimed, exclusive, in_use


def test_a_refused_run_leaves_neither_folder_nor_lock(tmp_path):
    with pytest.raises(InputError, match="bad input"):
        with claimed(tmp_path / "new" / "out"):
            assert in_use(tmp_path / "new" / "out")
            raise InputError("bad input")
    assert not (tmp_path / "new").exists()
    (tmp_path / "existing").mkdir()
    with pytest.raises(InputError):
        with claimed(tmp_path / "existing" / "model.onnx", file=True):
            assert (tmp_path / "existing" / ".model.onnx.lock").is_file()
            raise InputError("bad input")
    assert (tmp_path / "existing").is_dir() and not list((tmp_path / "existing").iterdir())


def test_a_refusal_half_way_removes_the_folder_it_made_with_what_it_wrote(tmp_path):
    with pytest.raises(InputError):
        with claimed(tmp_path / "new" / "out"):
            (tmp_path / "new" / "out" / "half.png").write_bytes(b"")
            raise InputError("refused half way")
    assert not (tmp_path / "new").exists()


def test_what_a_failed_verb_wrote_elsewhere_stays_and_a_finished_verb_keeps_its_lock(tmp_path):
    """In a folder that was there before, after a failure other than a refusal, or with keep_written,
    what the verb wrote stays (the next run reuses or replaces it, or it is a failed result to read)."""
    (tmp_path / "existing").mkdir()
    for folder, failure, keep in ((tmp_path / "existing", InputError, False), (tmp_path / "bug", RuntimeError, False),
                                       (tmp_path / "kept", InputError, True)):
        with pytest.raises(failure):
            with claimed(folder, keep_written=keep):
                (folder / "half.png").write_bytes(b"")
                raise failure("stopped half way")
        assert sorted(p.name for p in folder.iterdir()) == ["half.png"]
    with claimed(tmp_path / "done") as folder:
        (folder / "result.json").write_text("{}")
    assert sorted(p.name for p in (tmp_path / "done").iterdir()) == [LOCK_NAME, "result.json"]
    assert not in_use(tmp_path / "done")


def test_a_claim_on_a_held_folder_is_one_sentence_and_leaves_the_holders_lock(tmp_path):
    with exclusive(tmp_path / "out"):
        with pytest.raises(InputError, match="in use by another egotrav process"):
            with claimed(tmp_path / "out"):
                pass
        assert (tmp_path / "out" / LOCK_NAME).is_file() and in_use(tmp_path / "out")


def test_a_lock_file_that_is_a_link_is_not_followed(tmp_path):
    """A shared folder's .egotrav.lock linking elsewhere would have the lock create a file there."""
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / LOCK_NAME).symlink_to(tmp_path / "elsewhere")
    with pytest.raises(OSError):
        with exclusive(tmp_path / "out"):
            pass
    assert not (tmp_path / "elsewhere").exists()
