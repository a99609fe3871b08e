"""Result files written whole or not at all: a temporary file beside the target, flushed, then renamed over
it, so a kill at any moment leaves the old file or the new one, never half of one."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path


def user_cache() -> Path:
    """egotrav's folder in the user's cache folder: $XDG_CACHE_HOME/egotrav, or ~/.cache/egotrav when that
    variable is unset or empty (an empty one must not put the cache in the working folder)."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "egotrav"


def write_text(path: str | Path, text: str) -> Path:
    """Write `text` to `path` atomically (the folder must exist)."""
    path = Path(path)
    temporary = path.with_name(f".{path.name}.tmp")
    with open(temporary, "w") as stream:
        stream.write(text)
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(temporary, path)
    return path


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
