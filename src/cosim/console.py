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


def main() -> int:
    """Entry point of the ``cosim`` console script; returns the exit code."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _before_start)
    try:
        from cosim.cli import main as run  # imports no numpy yet
        from cosim.cli import single_threaded_blas

        single_threaded_blas()
        return run(console=True)
    finally:  # also after argparse's own exits (--help, --version, a usage error)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
