"""Work done in a process of its own, which exits after it.

COLMAP does not give all its memory back within a process: the walk's 5 s clip mapped 6 times in one
process peaked at 302, then 384, 414, 427 and 505 MB, and its 8x copy in 20 s chunks at 707 MB against 544
for 4x. So each chunk of a long recording, and each recording of a campaign, is mapped in a fresh process:
the peak stays that of one, however many come after it."""

from __future__ import annotations

import ctypes
import multiprocessing
import signal
import sys
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from egotrav.errors import InputError


def in_own_process(what: str, function, *args, hint: str = ""):
    """`function(*args)` in a spawned process that dies with this one (a killed run leaves nothing being
    written behind it). Its exceptions come back as they are; when the process itself dies, one sentence
    naming `what` ("mapping chunk 002") and, after a colon, `hint`."""
    context = multiprocessing.get_context("spawn")  # not fork: Ray, torch or COLMAP may hold threads here
    with ProcessPoolExecutor(1, mp_context=context, initializer=_die_with_parent) as pool:
        try:
            return pool.submit(function, *args).result()
        except BrokenProcessPool:
            raise InputError(
                f"the process {what} died (out of memory, or killed)" + (f": {hint}" if hint else "")
            ) from None


def _die_with_parent() -> None:
    """Linux: the kernel kills this process when its parent exits (prctl PR_SET_PDEATHSIG)."""
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)
