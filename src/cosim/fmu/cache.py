"""Where built FMUs are kept: a per-user cache folder, never the installed package or a checkout.

The folder is, in this order:

1. the one given (``cosim build --out DIR``, ``--fmu-dir DIR``, ``build_fmus(DIR)``);
2. the package's per-user cache (:mod:`cosim.data.cache`: ``$COSIM_CACHE_DIR``, else the
   platform's).

Under 2 the FMUs go to ``fmus/<digest>/``, one folder per set of build keys (sources,
declarations, observer start values, build flags), so that two versions, two checkouts or two
designs never overwrite each other's FMUs. A folder that cannot be written is a one-line
:class:`~cosim.errors.CosimUserError` naming it.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from cosim.data.cache import cache_dir
from cosim.data.output import OutputError, atomic_write
from cosim.errors import CosimUserError
from cosim.fmu.toolchains import BuildError


class CacheError(CosimUserError):
    """The FMU folder cannot be created or written."""


def fmu_cache_dir() -> Path:
    """The folder under which default builds go, one sub-folder per set of build keys."""
    return cache_dir() / "fmus"


def writable_dir(path: Path, hint: str = "") -> Path:
    """Create ``path`` if needed and check that files can be written in it; ``hint`` ends
    the error message."""
    if path.exists() and not path.is_dir():
        raise CacheError(f"{path}: is a file, not a folder for FMUs"
                         + (f"; {hint}" if hint else ""))
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        where = exc.filename or path
        raise CacheError(f"{where}: cannot write FMUs there ({exc.strerror or exc})"
                         + (f"; {hint}" if hint else "")) from None
    return path


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``path`` through a uniquely named temporary file (:func:`atomic_write`), so that
    concurrent builds into one folder never see a partial file."""
    try:
        atomic_write(path, lambda fh: fh.write(data), binary=True, what="")
    except OutputError as exc:
        raise BuildError(str(exc)) from None
