"""Verified observer designs, kept per process and per user so a command solves each LMI once.

:func:`cached_design` returns the design of a (parameter set, design settings) pair:

- from this process's memo when it was asked before (``cosim table2`` asks for two designs
  twelve times);
- else from ``<cache>/designs/<key>.json`` (the per-user cache folder of the FMUs,
  :func:`cosim.fmu.cache_dir`), *re-verified* on reading like any design record, so that a
  repeat of ``cosim run`` needs no LMI solver (importing cvxpy alone takes about 0.8 s);
- else it calls ``make()`` (the solve and its verification) and stores the record, written
  atomically.

The key hashes the parameter values and settings (exact reprs), the package version and the
source of :mod:`cosim.design`, so any change of the design code or its inputs solves again.
The record's JSON round trip is exact: a cached design is the design, to the bit. A design
that is refused (:class:`~cosim.errors.DesignError`) is never cached. A cache folder that
cannot be written only costs the solve.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim import __version__
from cosim.design import ObserverDesign
from cosim.errors import CosimUserError
from cosim.fmu import cache_dir

if TYPE_CHECKING:
    from cosim.vehicle.params import Parameters

_MEMO: dict[str, ObserverDesign] = {}
_MAX_MEMO = 256


def cached_design(params: Parameters, settings: Any,
                  make: Callable[[], ObserverDesign]) -> ObserverDesign:
    """The verified design for ``params`` and ``settings`` (a frozen dataclass of design
    settings: its repr is part of the key); ``make()`` solves it when new."""
    key = design_key(params, settings)
    found = _MEMO.get(key)
    if found is None:
        path = cache_dir() / "designs" / f"{key}.json"
        found = _read(path)
        if found is None:
            found = make()
            _write(found, path)
        if len(_MEMO) >= _MAX_MEMO:
            _MEMO.clear()
        _MEMO[key] = found
    return found


def design_key(params: Parameters, settings: Any) -> str:
    """Hash of what a design depends on: inputs, package version, design source code."""
    h = hashlib.sha256(f"{__version__}\0{params!r}\0{settings!r}".encode())
    pkg = files("cosim.design")
    for name in sorted(p.name for p in pkg.iterdir() if p.name.endswith(".py")):
        h.update(name.encode() + b"\0" + (pkg / name).read_bytes())
    return h.hexdigest()[:32]


def _read(path: Path) -> ObserverDesign | None:
    if not path.is_file():
        return None
    try:
        return ObserverDesign.from_json(path)  # re-verified
    except (CosimUserError, OSError, ValueError):
        return None  # unreadable or refused: solve again (and overwrite)


def _write(design: ObserverDesign, path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".design-", suffix=".json")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(design.to_json() + "\n")
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only cache costs a solve per process, nothing else
