"""FMUs' model descriptions, read once per user: fmpy's ``read_model_description`` parses an
FMU's ``modelDescription.xml`` (and imports lxml for it) on its first use; what it returns is
kept in the per-user cache (``model-descriptions/``, :func:`cosim.data.cache.cache_dir`) under
the SHA-256 of the FMU file, so a later run reads it back instead. The HinfObserver's 874
variables take about 20 ms to parse and 10 ms to read back.

A kept description is a pickle of fmpy's objects, named also by fmpy's and Python's versions
(another fmpy parses again). It is trusted as the cache's FMUs are, whose binaries a run
executes: both are the user's own files. One that cannot be read is parsed again and
replaced; a cache that cannot be written only costs the parse.
"""

from __future__ import annotations

import contextlib
import hashlib
import pickle
import sys
from pathlib import Path
from typing import Any

import fmpy
from fmpy.model_description import ModelDescription

from cosim.data.cache import cache_dir
from cosim.data.output import OutputError, atomic_write

#: The largest kept description read back (the HinfObserver's is about 370 kB).
MAX_KEPT_BYTES = 16 * 2**20


def model_description(path: str | Path) -> ModelDescription:
    """fmpy's ``ModelDescription`` of the FMU file ``path`` (not validated against the
    schema), from the per-user cache when this FMU's was kept; parsed and kept otherwise.
    Raises what fmpy raises for an archive that is not an FMU."""
    path = Path(path)
    with path.open("rb") as fh:
        digest = hashlib.file_digest(fh, "sha256").hexdigest()
    kept = _kept_path(digest)
    found = _read(kept)
    if found is not None:
        return found
    md = fmpy.read_model_description(str(path), validate=False)
    _write(md, kept)
    return md


def _kept_path(digest: str) -> Path:
    versions = f"fmpy{fmpy.__version__}-py{sys.version_info[0]}.{sys.version_info[1]}"
    return cache_dir() / "model-descriptions" / f"{digest[:32]}-{versions}.pickle"


def _read(path: Path) -> Any:
    try:
        if path.stat().st_size > MAX_KEPT_BYTES:
            return None
        md = pickle.loads(path.read_bytes())
    except Exception:  # missing, truncated or not a pickle of these classes: parse again
        return None
    return md if isinstance(md, ModelDescription) else None


def _write(md: Any, path: Path) -> None:
    data = pickle.dumps(md, protocol=pickle.HIGHEST_PROTOCOL)
    with contextlib.suppress(OutputError):  # a read-only cache costs a parse per process
        atomic_write(path, lambda fh: fh.write(data), binary=True, what="")
