"""Worker processes of the package (sweep pools, figure writers): how they meet signals.

The parent handles Ctrl-C and SIGTERM and stops its workers (:func:`stop_workers`); a worker
ignores SIGINT (a terminal sends it to the whole process group), exits on SIGTERM at once,
removing the temporary file of a result it was writing (a figure half rendered would
otherwise stay in the output folder as ``.NAME.png.*.tmp``), and on Linux dies with its
parent, even when the parent was killed by SIGKILL, so no worker lives on with PPID 1 holding
the parent's stdout and stderr open.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from typing import TYPE_CHECKING, Any

from cosim.data.output import remove_partial_files

if TYPE_CHECKING:
    from concurrent.futures import ProcessPoolExecutor


def default_workers() -> int:
    """Cores available to this process (a pool's default size)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def init_worker(parent: int) -> None:
    """The initializer of a worker process of ``parent`` (its pid)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stopped)
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before the prctl
        os._exit(1)


def _stopped(signum: int, _frame: Any) -> None:
    """A worker's SIGTERM: no partial file left, no cleanup that could wait on anything."""
    remove_partial_files()
    os._exit(128 + signum)


def stop_workers(pool: ProcessPoolExecutor, grace: float = 2.0) -> None:
    """Stop the pool's workers now (SIGTERM, SIGKILL after ``grace`` s) and shut it down:
    an interrupted caller never waits for running jobs, and never hangs on its workers."""
    # the stdlib has no public handle; a pool already shut down holds None there
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + grace
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join(1.0)
    pool.shutdown(wait=False, cancel_futures=True)
