"""The ``cosim`` console script: signals are handled from its first line on.

- Before the command line has been read (Python still importing the package), Ctrl-C or
  SIGTERM ends the process at once with 130: nothing has been written yet, and a
  KeyboardInterrupt raised into an import would print a traceback.
- While the command runs, :func:`cosim.cli.main`'s handlers stop it cleanly (130).
- Once it has finished, late signals are ignored while the interpreter exits, so the exit
  status and the files stay those of the finished command (a SIGTERM then gave 143, a
  Ctrl-C a traceback from an atexit hook).

The window Python itself needs to start, before this module runs, cannot be covered.
"""

from __future__ import annotations

import os
import signal

#: The exit code of an interrupted command (cosim.errors.EXIT_INTERRUPTED, not imported
#: here: this module runs before the package is).
INTERRUPTED = 130


def _before_start(_signum: int, _frame: object) -> None:
    os._exit(INTERRUPTED)


#: OpenBLAS's thread count for a command's process, unless the user sets one. Its matrices
#: are small (the LMIs' and the observers'); on two cores a thread pool only spins: importing
#: numpy took 0.21-0.25 s of CPU with it and 0.11-0.12 s without (2026-12-25).
BLAS_THREADS = "1"


def single_threaded_blas() -> None:
    """OpenBLAS on one thread in this process and its children, unless the environment
    already says how many (``OPENBLAS_NUM_THREADS``); effective only before numpy's import."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", BLAS_THREADS)


def main() -> int:
    """Entry point of the ``cosim`` console script; returns the exit code."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _before_start)
    single_threaded_blas()
    try:
        from cosim.cli import main as run

        return run(console=True)
    finally:  # also after argparse's own exits (--help, --version, a usage error)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
