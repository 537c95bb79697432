"""The package's error types and the ``cosim`` command's exit codes.

Each error carries a one-line, user-facing reason, and its class says which exit code the
command returns for it (``exit_code``):

==== ===================== ===========================================================
code constant              when
==== ===================== ===========================================================
0    ``EXIT_OK``           done
2    ``EXIT_USAGE``        a bad command line: an unknown option, a missing argument, an
                           option's value out of range, options that exclude each other
3    ``EXIT_BAD_INPUT``    a bad input: a parameter file, scenario, sweep or suite spec,
                           design record or recording that is missing or invalid, an
                           output that cannot be written, a run whose ESR is undefined
4    ``EXIT_DESIGN``       the observer design was refused: infeasible LMI, solver
                           failure, failed verification
5    ``EXIT_FMU``          an FMU could not be built (a compiler missing or failing), loaded
                           or run (an fmi2 call failed)
130  ``EXIT_INTERRUPTED``  stopped by Ctrl-C (SIGINT) or SIGTERM, whatever it was doing
==== ===================== ===========================================================
"""

EXIT_OK = 0
EXIT_USAGE = 2  # argparse's own code for a bad command line
EXIT_BAD_INPUT = 3
EXIT_DESIGN = 4
EXIT_FMU = 5
EXIT_INTERRUPTED = 130  # 128 + SIGINT, for SIGTERM too

#: Every exit code with its meaning (the README's table and ``cosim --help`` print these).
EXIT_CODES = {
    EXIT_OK: "done",
    EXIT_USAGE: "bad command line (unknown option, bad option value, options that exclude "
                "each other)",
    EXIT_BAD_INPUT: "bad input (a parameter file, scenario, spec, design record or recording "
                    "missing or invalid; an output that cannot be written)",
    EXIT_DESIGN: "observer design refused (infeasible, solver failure, failed verification)",
    EXIT_FMU: "FMU failure (cannot be built: compiler missing or failing; cannot be loaded; "
              "an fmi2 call failed)",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C or SIGTERM)",
}


class CosimUserError(Exception):
    """Base of every error the CLI reports as a one-line message; by default a bad input."""

    exit_code = EXIT_BAD_INPUT


class UsageError(CosimUserError, ValueError):
    """A command-line option has a bad value, or options exclude each other."""

    exit_code = EXIT_USAGE


class ParameterError(CosimUserError, ValueError):
    """A parameter file or parameter set is invalid; the message names the file and field."""


class DesignError(CosimUserError):
    """An observer design was refused: infeasible, solver failure or failed verification."""

    exit_code = EXIT_DESIGN


class RecordError(DesignError, ValueError):
    """A design record (JSON) cannot be read or is malformed: a bad input, not a refusal."""

    exit_code = EXIT_BAD_INPUT


class FmuError(CosimUserError):
    """An FMU could not be built, loaded or run; the message names the FMU and the call."""

    exit_code = EXIT_FMU


class Interrupted(CosimUserError):
    """A command stopped by Ctrl-C or SIGTERM; the message says what was kept (exit 130)."""

    exit_code = EXIT_INTERRUPTED
    interrupted = True
