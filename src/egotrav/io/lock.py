"""One writer per output folder: an advisory lock (fcntl) on a file inside it, held while a verb writes there.

A second process that wants the same folder gets one sentence naming the folder instead of a dataset
written twice at once. The lock dies with its process, so a killed run never leaves a stale lock behind.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path

from egotrav.errors import InputError

LOCK_NAME = ".egotrav.lock"


@contextlib.contextmanager
def exclusive(folder: str | Path, what: str = "writing", name: str = LOCK_NAME):
    """Hold the folder's lock while inside (the folder is created); one sentence if another process has it.
    A verb that writes one file rather than a folder locks that file alone with its own `name`."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    descriptor = os.open(folder / name, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(f"{folder} is in use by another egotrav process: wait for it to finish, or choose "
                             f"another folder for {what}") from None
        yield folder
    finally:
        os.close(descriptor)  # closing the descriptor releases the lock


def in_use(folder: str | Path) -> bool:
    """Whether another process holds the folder's lock right now (without taking it)."""
    path = Path(folder) / LOCK_NAME
    if not path.is_file():
        return False
    descriptor = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    else:
        fcntl.flock(descriptor, fcntl.LOCK_UN)
        return False
    finally:
        os.close(descriptor)
