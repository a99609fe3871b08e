"""Keeping compiled libraries' own printing (GoPro's parser, COLMAP's logs) off the user's terminal."""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path


@contextlib.contextmanager
def output_to(path: str | Path = os.devnull):
    """Send everything written to file descriptors 1 and 2 (C and C++ code included) to `path`."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with open(path, "a") as sink:
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
    try:
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)


def progress_bar(label: str, rate: bool = False):
    """A transient progress bar on stderr (count, optional rate, time left), silent when stderr is not a
    terminal, so logs and CI output stay free of redraw lines."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    console = Console(stderr=True)
    columns = [TextColumn(label), BarColumn(), MofNCompleteColumn()]
    if rate:
        columns.append(TextColumn("{task.speed} frames/s"))
    columns.append(TimeRemainingColumn())
    return Progress(*columns, console=console, transient=True, disable=not console.is_terminal)


def tracked(items, label: str, total: int | None = None):
    """Iterate `items` under progress_bar."""
    with progress_bar(label) as bar:
        yield from bar.track(items, total=total)
