"""The peak memory of a process and all its descendants (chunk processes, Ray's workers), sampled in a thread
while the work runs: what the machine must hold, where one process's ru_maxrss sees only itself."""

from __future__ import annotations

import threading

import psutil


class PeakMemory:
    """With it: `peak`, the largest sum in bytes over the process `pid` (this one when None) and its
    descendants, sampled every `every_s`. The sum is of resident memory, or with `pss` of proportional set
    size (shared pages split between the processes that map them, so libraries count once)."""

    def __init__(self, pid: int | None = None, every_s: float = 0.5, pss: bool = False):
        self.pid, self.every_s, self.pss = pid, every_s, pss
        self.peak, self._stop = 0, threading.Event()

    def _sample(self) -> None:
        try:
            root = psutil.Process(self.pid)
        except psutil.Error:  # gone before the first sample
            return
        while not self._stop.wait(self.every_s):
            total = 0
            try:
                processes = [root, *root.children(recursive=True)]
            except psutil.Error:  # the root is gone
                continue
            for process in processes:
                try:
                    total += process.memory_full_info().pss if self.pss else process.memory_info().rss
                except psutil.Error:  # gone between the listing and the reading
                    pass
            self.peak = max(self.peak, total)

    def __enter__(self) -> PeakMemory:
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
