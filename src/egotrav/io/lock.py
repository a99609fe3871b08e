"""One writer per output folder: an advisory lock (fcntl) on a file inside it, held while a verb writes there.

A second process that wants the same folder gets one sentence naming the folder instead of a dataset
written twice at once. The lock dies with its process, so a killed run never leaves a stale lock behind.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
from pathlib import Path

from egotrav.errors import InputError

LOCK_NAME = ".egotrav.lock"


@contextlib.contextmanager
def exclusive(folder: str | Path, what: str = "writing", name: str = LOCK_NAME):
    """Hold the folder's lock while inside (the folder is created); one sentence if another process has it.
    A verb that writes one file rather than a folder locks that file alone with its own `name`."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    descriptor = os.open(folder / name, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)  # a link: not followed
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(
                f"{folder} is in use by another egotrav process: wait for it to finish, or choose "
                f"another folder for {what}"
            ) from None
        yield folder
    finally:
        os.close(descriptor)  # closing the descriptor releases the lock


@contextlib.contextmanager
def claimed(path: str | Path, what: str = "writing", file: bool = False, keep_written: bool = False):
    """`exclusive` for a verb that takes its output before checking its inputs: the folder `path` (or, with
    `file`, the file `path`, by a lock of its own beside it). When the verb refuses (an InputError), a folder
    the claim created goes again with whatever the verb wrote into it, so a refused run leaves nothing behind
    (unless `keep_written`: a verb whose refusal comes with a result to read, or whose next run reuses what it
    wrote). After any other failure, and in a folder that was there before, only the lock file and the empty
    folders the claim made go."""
    path = Path(path)
    folder, name = (path.parent, f".{path.name}.lock") if file else (path, LOCK_NAME)
    made = [p for p in (folder, *folder.parents) if not p.exists()]  # deepest first, as they are removed
    lock_existed = (folder / name).exists()
    try:
        with exclusive(folder, what, name):
            try:
                yield path
            except BaseException as error:  # cleaned up while the lock is still held: no one else writes there
                if made and isinstance(error, InputError) and not keep_written:
                    shutil.rmtree(made[-1])
                elif not lock_existed:
                    (folder / name).unlink(missing_ok=True)
                raise
    except BaseException:
        for created in made:
            try:
                created.rmdir()
            except OSError:  # gone already, or the verb wrote something there: a partial result it answers for
                break
        raise


def in_use(folder: str | Path) -> bool:
    """Whether another process holds the folder's lock right now (without taking it)."""
    path = Path(folder) / LOCK_NAME
    if not path.is_file():
        return False
    descriptor = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    else:
        fcntl.flock(descriptor, fcntl.LOCK_UN)
        return False
    finally:
        os.close(descriptor)


def refuse_in_use(folder: str | Path) -> None:
    """One sentence when another process is writing the dataset folder a verb is about to read: it would read
    samples that are not finished, or not there yet."""
    if in_use(folder):
        raise InputError(
            f"{folder} is in use by another egotrav process (an annotate run writing it, or its review "
            "page): read it once that has finished"
        )
