"""The package's error types: each carries a one-line, user-facing reason."""


class CosimUserError(Exception):
    """Base of every error the CLI reports as a one-line message (exit code 2)."""


class ParameterError(CosimUserError, ValueError):
    """A parameter file or parameter set is invalid; the message names the file and field."""


class DesignError(CosimUserError):
    """An observer design was refused: infeasible, solver failure or failed verification."""


class Interrupted(CosimUserError):
    """A command stopped by Ctrl-C or SIGTERM; the message says what was kept (exit 130)."""

    interrupted = True
