"""What the user sees while a long step runs, and keeping compiled libraries' own printing off the terminal.

`Progress` reports a step on the terminal's stderr: a live bar in a terminal; in a log or CI (no terminal)
one plain line every `interval_s` seconds once the step has run that long, so no long step is silent and a
short one (or a quick refusal, which must stay one sentence) prints nothing. It writes to a duplicate of
the stderr it started with, so it still reaches the user while `output_to` sends COLMAP's or GoPro's
parser's own printing to a log file.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # rich is imported only where a terminal shows the bar
    from rich.progress import Progress as Bar
    from rich.progress import TaskID

#: Seconds between plain progress lines when stderr is not a terminal.
PLAIN_INTERVAL_S = 10.0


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
        for fd, copy in zip((1, 2), saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)


class Progress:
    """One step's progress: `phase(label, total)` starts a part of it, `update(done)` / `advance()` count."""

    def __init__(self, stage: str, interval_s: float = PLAIN_INTERVAL_S):
        sys.stderr.flush()
        self.stage, self.interval_s = stage, interval_s
        self._stream = os.fdopen(os.dup(sys.stderr.fileno()), "w", buffering=1)
        self._terminal = self._stream.isatty()
        self._lock = threading.Lock()
        self._label, self._done = stage, 0
        self._total: int | None = None
        self._started = self._last_line = self._phase_started = time.monotonic()
        self.seconds: dict[str, float] = {}  # time spent in each phase so far, for reports and benchmarks
        self._closed = threading.Event()
        self._bar: Bar | None = None
        self._task: TaskID | None = None
        if self._terminal:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn
            from rich.progress import Progress as Bar

            self._bar = Bar(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                console=Console(file=self._stream),
                transient=True,
            )
            self._bar.start()
            self._task = self._bar.add_task(stage, total=None)
        else:
            threading.Thread(target=self._heartbeat, daemon=True).start()

    def phase(self, label: str, total: int | None = None) -> None:
        with self._lock:
            self._close_phase()
            self._label, self._done, self._total = label, 0, total
            if self._bar is not None and self._task is not None:
                self._bar.reset(self._task, total=total, description=f"{self.stage}: {label}")

    def update(self, done: int, total: int | None = None) -> None:
        with self._lock:
            self._done = done
            self._total = total if total is not None else self._total
            if self._bar is not None and self._task is not None:
                self._bar.update(self._task, completed=done, total=self._total)

    def advance(self, count: int = 1) -> None:
        self.update(self._done + count)

    def _heartbeat(self) -> None:
        while not self._closed.wait(1.0):
            now = time.monotonic()
            if now - self._last_line >= self.interval_s:
                with self._lock:
                    if self._closed.is_set():  # closed while this waited for the lock: the stream is gone
                        return
                    count = f" {self._done}/{self._total}" if self._total else (f" {self._done}" if self._done else "")
                    self._stream.write(f"egotrav {self.stage}: {self._label}{count} ({now - self._started:.0f} s)\n")
                self._last_line = now

    def _close_phase(self) -> None:
        now = time.monotonic()
        if self._label != self.stage:
            self.seconds[self._label] = self.seconds.get(self._label, 0.0) + now - self._phase_started
        self._phase_started = now

    def close(self) -> None:
        with self._lock:
            self._close_phase()
            self._label = self.stage
            self._closed.set()  # the heartbeat writes only under the lock, and not once this is set
        if self._bar is not None:
            self._bar.stop()
        self._stream.close()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def tracked(items, label: str, total: int | None = None):
    """Iterate `items` while a Progress counts them (`total` from len(items) when it has one)."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)
    with Progress(label) as progress:
        progress.phase(label, total)
        for item in items:
            yield item
            progress.advance()


#: COLMAP's log counters: "Processed file [12/53]", "Processing image [3/53]".
_COUNTER = re.compile(r"\[(\d+)/(\d+)\]")


@contextlib.contextmanager
def counting_log(path: str | Path, progress: Progress, every_s: float = 0.5):
    """While inside, read the `[i/N]` counters a library appends to its log at `path` into `progress`."""
    path = Path(path)
    stop = threading.Event()
    start = path.stat().st_size if path.is_file() else 0

    def follow() -> None:
        offset = start
        while not stop.wait(every_s):
            if not path.is_file():
                continue
            with path.open("rb") as log:
                log.seek(offset)
                text = log.read().decode("utf-8", "replace")
                offset = log.tell()
            counters = _COUNTER.findall(text)
            if counters:
                done, total = counters[-1]
                progress.update(int(done), int(total))

    watcher = threading.Thread(target=follow, daemon=True)
    watcher.start()
    try:
        yield
    finally:
        stop.set()
        watcher.join()
