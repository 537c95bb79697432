"""The build cache's keys: what decides whether a built FMU is built again.

A model's build key (:func:`build_key`) hashes its resolved declaration and GUID after the
build's environment (:func:`environment`: the toolchains and flags, the generator's code, the
default parameter file); a set of builds is named by :func:`set_digest` of its keys. The
quick key (:func:`quick_keys`) finds a set again from its inputs as given, without resolving
the declarations. A built FMU's own digest (:func:`file_digest`) is kept beside its key.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Iterable, Mapping
from importlib.resources import files
from pathlib import Path
from typing import Any

from cosim.fmu.declaration import MODELS, ModelDeclaration, source_files
from cosim.fmu.gains import gain_names
from cosim.fmu.toolchains import TOOLCHAINS
from cosim.vehicle.params import DEFAULT_PARAMS_FILE, Parameters

#: The modules whose code shapes a built FMU (hashed into the build key).
GENERATOR_MODULES = ("build.py", "cache.py", "declaration.py", "documentation.py", "fmi3.py",
                     "generate.py", "gains.py", "keys.py", "pack.py", "reference.py",
                     "toolchains.py")


def generator_sources() -> list[bytes]:
    """The code of :data:`GENERATOR_MODULES`, in that order."""
    pkg = files("cosim.fmu")
    return [(pkg / name).read_bytes() for name in GENERATOR_MODULES]


def environment(platforms: Iterable[str]) -> Any:
    """A hash of what shapes every build beside its declaration: the toolchains and flags of
    ``platforms``, the generator's code and the default parameter file (the build key and the
    quick key both start from it)."""
    h = hashlib.sha256()
    for p in platforms:
        tc = TOOLCHAINS[p]
        h.update(f"{p} {tc.command()} {' '.join(tc.flags)}\n".encode())
    for code in generator_sources():
        h.update(code)
    if DEFAULT_PARAMS_FILE.exists():
        h.update(DEFAULT_PARAMS_FILE.read_bytes())
    return h


def build_key(decl: ModelDeclaration, guid: str, platforms: Iterable[str],
              fmi: int = 2) -> str:
    """The build key of one model: the environment, its GUID and its resolved declaration;
    for FMI 3.0 also the version and the FMI 3.0 sources, which the GUID (the FMI 2.0
    one, the same for both) does not cover."""
    h = environment(platforms)
    h.update(guid.encode())
    h.update(decl.canonical().encode())
    if fmi != 2:
        _add_fmi3(h, decl.folder)
        h.update(decl.canonical_arrays().encode())
    return h.hexdigest()


def _add_fmi3(h: Any, folder: Path) -> None:
    """Hash the FMI 3.0 marker and the sources an FMI 3.0 FMU holds beyond the FMI 2.0 ones."""
    h.update(b"fmi3\n")
    fmi2 = set(source_files(folder))
    for f in source_files(folder, 3):
        if f not in fmi2:
            h.update(f"{f.name}\n".encode() + f.read_bytes())


# A set found again from its inputs as given. Resolving the declarations (reading and
# checking every variables.toml, applying the parameters and starts) and reading the default
# designs back (cosim.fmu.gains.default_starts: five kept records, their poles checked) is
# most of the time a run spends on FMUs that are already built; the quick key hashes those
# inputs instead: the declaration and source files, the parameters, the starts given, the
# build flags and the generator, and for starts left to the default designs what those are
# made from (DEFAULT_DESIGN_PACKAGES' code; the parameter file and the parameters are in it
# already).

#: The packages whose code makes the default designs out of the parameter file: its reading
#: (the fields, the parameters, the car) and the designs themselves.
DEFAULT_DESIGN_PACKAGES = ("cosim.data", "cosim.design", "cosim.vehicle")


@functools.cache
def default_designs_digest() -> bytes:
    """A hash of what the default designs are made from beside the parameter file: the
    package version and the code of :data:`DEFAULT_DESIGN_PACKAGES`, as the design cache
    keys its designs (:func:`cosim.design.cache.source_key`; once per process)."""
    from cosim.design.cache import source_key

    return source_key("default designs", DEFAULT_DESIGN_PACKAGES).encode()


def _starts_text(name: str, observer_starts: Mapping[str, float] | None,
                 car_starts: Mapping[str, float | int] | None) -> bytes:
    """What the quick key hashes of a model's starts: those given, and for those left to the
    default designs (the observer's gains, the car observer's parameters) a marker and
    :func:`default_designs_digest`."""
    given = {"observer": observer_starts, "carobserver": car_starts}.get(name) or {}
    text = repr(sorted(given.items())).encode()
    defaulted = ((name == "observer" and not set(gain_names()) <= set(given))
                 or (name == "carobserver" and car_starts is None))
    return text + (b"\0default designs " + default_designs_digest() if defaulted else b"")


def quick_keys(models: tuple[str, ...], observer_starts: Mapping[str, float] | None,
               params: Parameters | None, car_starts: Mapping[str, float | int] | None,
               platforms: tuple[str, ...], root: Path, fmi: int = 2) -> dict[str, str] | None:
    """{model: quick key} of the model folders under ``root`` for FMI ``fmi``.0, or None
    when a folder cannot be read (the full path then names what is wrong)."""
    common = environment(platforms)
    common.update(repr(params).encode())  # None: the default file, in the environment
    out = {}
    for name in models:
        if name not in MODELS:
            return None  # the full path names it
        h = common.copy()
        folder = root / name
        h.update(_starts_text(name, observer_starts, car_starts))
        try:
            for f in (folder / "variables.toml", *source_files(folder)):
                h.update(f"{f.name}\n".encode() + f.read_bytes())
            if fmi != 2:
                _add_fmi3(h, folder)
        except OSError:
            return None
        out[name] = h.hexdigest()
    return out


def set_digest(keys: Mapping[str, str]) -> str:
    """The name of a set of builds in the FMU cache: a digest of every model's build key."""
    h = hashlib.sha256()
    for name in sorted(keys):
        h.update(f"{name}={keys[name]}\n".encode())
    return h.hexdigest()[:16]


def file_digest(path: Path) -> str | None:
    """SHA-256 of a file (None when it cannot be read): a built FMU's, kept beside its build
    key, is checked before the FMU is used again."""
    try:
        with path.open("rb") as fh:
            return hashlib.file_digest(fh, "sha256").hexdigest()
    except OSError:
        return None
