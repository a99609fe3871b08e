"""Result files written whole or not at all: a temporary file beside the target, flushed to disk, then renamed
over it, so a kill at any moment leaves the old file or the new one, never half of one; and the same for a
folder (`replace_folder`)."""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Callable
from pathlib import Path


def write_file(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Write `path` atomically: `write(temporary)` writes a temporary file in the same folder (its name ends
    in the target's suffix, for writers that choose the format by it), which is synced and renamed over
    `path`. The folder must exist."""
    path = Path(path)
    temporary = path.with_name(f".{path.name}.tmp{path.suffix}")
    try:
        write(temporary)
        _sync(temporary)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    return path


def user_cache() -> Path:
    """egotrav's folder in the user's cache folder: $XDG_CACHE_HOME/egotrav, or ~/.cache/egotrav when that
    variable is unset or empty (an empty one must not put the cache in the working folder)."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "egotrav"


def write_text(path: str | Path, text: str) -> Path:
    """Write `text` to `path` atomically (the folder must exist)."""
    return write_file(path, lambda temporary: temporary.write_text(text))


def append_line(path: str | Path, line: str) -> None:
    """Append one line to a log (a file that only grows) and sync it, so a kill loses at most that line."""
    with open(path, "a") as stream:
        stream.write(line + "\n")
        stream.flush()
        os.fsync(stream.fileno())


def replace_folder(folder: Path, write: Callable[[Path], object]) -> None:
    """Write a folder whole: `write(temporary)` fills FOLDER.tmp/, whose files are synced, and which then
    replaces FOLDER; the old one is FOLDER.old/ until that is done, so a kill at any moment leaves one
    complete folder (`recover_folder` finishes or undoes the swap)."""
    temporary, old = folder.with_name(folder.name + ".tmp"), folder.with_name(folder.name + ".old")
    shutil.rmtree(temporary, ignore_errors=True)
    temporary.mkdir(parents=True)
    write(temporary)
    _sync_files(temporary)
    if folder.exists():
        shutil.rmtree(old, ignore_errors=True)
        folder.rename(old)
    temporary.rename(folder)
    shutil.rmtree(old, ignore_errors=True)


def move_folder(source: Path, target: Path) -> None:
    """Put a folder written elsewhere (by a library writing several files) in place at `target`, which must
    not exist: its files are synced first, so the folder appears complete or not at all."""
    _sync_files(source)
    source.rename(target)


def recover_folder(folder: Path) -> None:
    """Undo a swap a kill interrupted: take FOLDER.old/ back if FOLDER/ is gone, drop a half-written .tmp/."""
    temporary, old = folder.with_name(folder.name + ".tmp"), folder.with_name(folder.name + ".old")
    if not folder.exists() and old.exists():
        old.rename(folder)
    shutil.rmtree(temporary, ignore_errors=True)
    shutil.rmtree(old, ignore_errors=True)


def _sync(path: Path) -> None:
    with open(path, "rb") as stream:
        os.fsync(stream.fileno())


def _sync_files(folder: Path) -> None:
    """Every file under `folder` to disk, before the folder is renamed into place."""
    for path in folder.rglob("*"):
        if path.is_file():
            _sync(path)


def write_json(path: str | Path, value) -> Path:
    """JSON with NaN and infinities written as null (JSON has neither), atomically."""
    return write_text(path, json.dumps(finite(value), indent=2) + "\n")


def read_json(path: str | Path, what: str):
    """A JSON file this project wrote, or one sentence when it is missing, cut short or damaged."""
    from egotrav.errors import InputError

    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{what} {path} does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise InputError(f"{what} {path} is damaged (not JSON): delete it, or rerun with --fresh") from None


def finite(value):
    """The value with every NaN and infinity (inside dicts and lists too) made None: what JSON can hold."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
