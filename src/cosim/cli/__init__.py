"""The ``cosim`` command line. Each subcommand is a thin layer over the package's API.

Every command is one module of this package, listed once in :data:`COMMANDS`, and built one
way: the module's ``HELP`` and ``DESCRIPTION``, its ``arguments(parser)`` and its
``run(args) -> exit code``. The domain packages hold no argparse.

- :mod:`cosim.cli.options` — the options several commands share (``--fmu-dir``,
  ``--params``, ``--no-figures``) and what they resolve to.
- :mod:`cosim.cli.design`, :mod:`cosim.cli.build`, :mod:`cosim.cli.run`,
  :mod:`cosim.cli.table2` — the paper's pipeline: design, build, one scenario, Table 2.
- :mod:`cosim.cli.export_ssp`, :mod:`cosim.cli.export_container` — a scenario for other
  masters and tools.
- :mod:`cosim.cli.hil`, :mod:`cosim.cli.rig_emulator`, :mod:`cosim.cli.replay` — the
  observer on a rig's samples, live or recorded.
- :mod:`cosim.cli.sweep`, :mod:`cosim.cli.robustness`, :mod:`cosim.cli.closedloop`,
  :mod:`cosim.cli.fullcar` — the studies.
- :mod:`cosim.cli.identify` — parameters from a recording;
- :mod:`cosim.cli.__main__` — ``python -m cosim.cli``, under the console script's rules.

User errors print one line ``cosim: error: ...`` on stderr, and no traceback reaches the user.
The exit code says what kind of error it was (:mod:`cosim.errors`): 2 a bad command line, 3 a
bad input, 4 a refused design, 5 an FMU failure, 130 an interrupt.

Interrupts: Ctrl-C (SIGINT) and SIGTERM stop any command the same way, cleanly, and it exits
with 130. A second signal while it is stopping changes nothing (it is reported, never raised
into the cleanup, so it cannot leave it half done or hanging); a third one exits at once.
Once the command has stopped, further signals are ignored until the process has exited.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from cosim import __version__
from cosim.errors import (
    EXIT_BAD_INPUT,
    EXIT_CODES,
    EXIT_DESIGN,
    EXIT_FMU,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    CosimUserError,
)

__all__ = ["EXIT_BAD_INPUT", "EXIT_DESIGN", "EXIT_FMU", "EXIT_INTERRUPTED", "EXIT_OK",
           "EXIT_USAGE", "main"]


#: OpenBLAS's thread count for a command's process, unless the user sets one. Its matrices
#: are small (the LMIs' and the observers'); on two cores a thread pool only spins: importing
#: numpy took 0.21-0.25 s of CPU with it and 0.11-0.12 s without (2026-12-25).
BLAS_THREADS = "1"


def single_threaded_blas() -> None:
    """OpenBLAS on one thread in this process and its children, unless the environment
    already says how many (``OPENBLAS_NUM_THREADS``); effective only before numpy's import,
    so the entry points (the console script, ``python -m cosim.cli``) call it first. This
    module imports no numpy."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", BLAS_THREADS)


def main(argv: Sequence[str] | None = None, *, console: bool = False) -> int:
    """Run a command line (default: ``sys.argv``); returns the exit code. ``console``: the
    process is the command's (:mod:`cosim.console`), so signals are ignored once it is done,
    not handed back to whoever handled them before."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = _parser(argv[0] if argv and argv[0] in COMMANDS else None)
    args = parser.parse_args(argv)
    if not hasattr(args, "handler"):
        parser.print_help()
        return EXIT_USAGE
    handler: Callable[[argparse.Namespace], int] = args.handler
    with _interrupts(ignore_after=console):
        try:
            return handler(args)
        except CosimUserError as exc:
            if getattr(exc, "interrupted", False):  # the master stopped by Ctrl-C
                print(f"cosim: interrupted: {exc}", file=sys.stderr)
                return EXIT_INTERRUPTED
            print(f"cosim: error: {exc}", file=sys.stderr)
            return exc.exit_code
        except KeyboardInterrupt:
            print("cosim: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED


@contextlib.contextmanager
def _interrupts(ignore_after: bool = False) -> Iterator[None]:
    """SIGINT and SIGTERM raise KeyboardInterrupt once; later ones never raise again. After
    a signal, or with ``ignore_after``, they are ignored when the block is left."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    count = [0]
    owner = os.getpid()

    def on_signal(signum: int, _frame: Any) -> None:
        if os.getpid() != owner:  # a worker forked before its initializer took over
            _forked(signum)
            return
        count[0] += 1
        if count[0] == 1:
            raise KeyboardInterrupt
        if count[0] == 2:  # not raised: the cleanup of the first one goes on
            os.write(2, b"cosim: already stopping (one more signal exits at once)\n")
        else:
            os._exit(EXIT_INTERRUPTED)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            # After a signal the process is on its way out, with 130: a late one must not kill
            # it in the interpreter's exit (which restores the default handlers, not SIG_IGN).
            signal.signal(sig, signal.SIG_IGN if count[0] or ignore_after else handler)


def _forked(signum: int) -> None:
    """A signal in a forked worker that still has the command's handler: it must never
    raise there, or the worker would unwind into the command's own code and run it on as a
    second copy (a figure worker stopped at once after a failed ``cosim run`` printed a
    traceback, and, under pytest, a second test session). Do what the worker's initializer
    does (:func:`cosim.data.processes.init_worker`): ignore SIGINT, exit on SIGTERM."""
    if signum != signal.SIGINT:
        os._exit(128 + signum)


#: Every command, in the order ``cosim --help`` lists them: its name and its module here.
COMMANDS = {
    "design": "design",
    "build": "build",
    "run": "run",
    "table2": "table2",
    "export-ssp": "export_ssp",
    "export-container": "export_container",
    "hil": "hil",
    "rig-emulator": "rig_emulator",
    "replay": "replay",
    "sweep": "sweep",
    "robustness": "robustness",
    "identify": "identify",
    "closedloop": "closedloop",
    "fullcar": "fullcar",
}


def _parser(only: str | None = None) -> argparse.ArgumentParser:
    """The command line's parser: every command, or only the command ``only`` (what a
    command line naming it needs; the others' modules and their imports are not loaded)."""
    parser = argparse.ArgumentParser(
        prog="cosim",
        description="H-infinity observer of the force of a semi-active ER damper: LMI design, "
        "FMI 2.0 co-simulation FMUs and the experiments of the source paper.",
        epilog="exit codes: " + "; ".join(f"{code} {what}" for code, what in EXIT_CODES.items()),
    )
    parser.add_argument("--version", action="version", version=f"cosim {__version__}")
    sub = parser.add_subparsers(title="commands", metavar="COMMAND")
    for name, module in COMMANDS.items():
        if only is not None and name != only:
            continue
        command = importlib.import_module(f"{__name__}.{module}")
        p = sub.add_parser(name, help=command.HELP, description=command.DESCRIPTION)
        command.arguments(p)
        p.set_defaults(handler=command.run)
    return parser
