"""The plausibility limits an FMU declares for its variables, kept per user.

:func:`declared_limits` gives {variable: (min, max)} of a model's ``variables.toml`` (an
unbounded side as -inf or inf). Resolving a declaration takes its TOML parse and every
check (0.01-0.03 s each; a `cosim run` asks for the plant's and the observer's), so the
limits are kept in the per-user cache (:func:`cosim.data.cache.cache_dir`, ``limits/``)
under a digest of the declaration file and of the code that reads it: a changed file or
reader is read again, and a kept file that is not in this form is replaced. A cache that
cannot be written only costs the parse.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
from pathlib import Path

from cosim.data.cache import cache_dir
from cosim.data.output import OutputError, atomic_write, read_text
from cosim.fmu import declaration, declared
from cosim.fmu.declaration import FMU_SRC, load_declaration

#: Layout of a kept limits file.
LIMITS_FORMAT = "cosim-limits-1"
#: The largest kept file read back (the observer's is about 30 kB).
MAX_KEPT_BYTES = 2**20

#: {variable: (min, max)}, ints where the declaration gives ints.
Limits = dict[str, tuple[float, float]]


def declared_limits(model: str) -> Limits:
    """{variable: (min, max)} of ``fmu_src/<model>/variables.toml``, the limits the FMU
    itself enforces. Raises :class:`~cosim.fmu.declaration.DeclarationError` naming the file
    when the declaration cannot be read or is invalid."""
    try:
        digest = _digest(FMU_SRC / model / "variables.toml")
    except OSError:
        return _resolved(model)  # the declaration's own error names the file
    kept = cache_dir() / "limits" / f"{model}-{digest}.json"
    found = _read(kept)
    if found is not None:
        return found
    limits = _resolved(model)
    text = json.dumps({"format": LIMITS_FORMAT, "limits": {
        n: [None if math.isinf(lo) else lo, None if math.isinf(hi) else hi]
        for n, (lo, hi) in limits.items()}})
    with contextlib.suppress(OutputError):  # a read-only cache costs the parse per process
        atomic_write(kept, lambda fh: fh.write(text), what="")
    return limits


def _resolved(model: str) -> Limits:
    return {v.name: (-math.inf if v.min is None else v.min,
                     math.inf if v.max is None else v.max)
            for v in load_declaration(model).variables}


def _digest(path: Path) -> str:
    """What the limits follow from: the declaration file and the code that resolves it
    (the reader and its records)."""
    h = hashlib.sha256(path.read_bytes())
    for module in (declaration, declared):
        h.update(Path(module.__file__ or "").read_bytes())
    return h.hexdigest()[:24]


def _read(path: Path) -> Limits | None:
    """The kept limits at ``path``, or None when there are none in this form."""
    try:
        kept = json.loads(read_text(path, MAX_KEPT_BYTES))
        if kept.get("format") != LIMITS_FORMAT:
            return None
        limits = {n: (-math.inf if lo is None else lo, math.inf if hi is None else hi)
                  for n, (lo, hi) in kept["limits"].items()}
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return None
    numbers = all(isinstance(n, str) and all(_number(b) for b in bounds)
                  for n, bounds in limits.items())
    return limits if numbers else None


def _number(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and not math.isnan(x)
