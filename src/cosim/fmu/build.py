"""Compile and pack the FMUs, cached on sources + declaration + observer start values.

Each ``<modelIdentifier>.fmu`` holds modelDescription.xml, a binary per platform built
(``binaries/linux64/<id>.so``; ``binaries/win64/<id>.dll`` too when asked for and mingw-w64 is
installed, see :data:`TOOLCHAINS`), sources/ (every C file and header, listed in
<SourceFiles>, and a CMakeLists.txt, so CMake, fmpy's ``build_platform_binary`` or any IDE can
build it for another platform), documentation/index.html and a reference result in
``extra/org.fmi-standard.fmi-ls-ref/`` produced by running the freshly built FMU with fmpy.

The FMI 3.0 variant of each FMU (``fmi=3``) is built from the same declaration, with the
same file name, into the ``fmi3/`` sub-folder of a given output folder (:data:`FMI3_FOLDER`),
or into its own set folder of the FMU cache.

This module builds a set: the declarations, the cache record ``build-hash.json`` of a folder
and the quick link that finds a set again. The platforms and the compiling are
:mod:`cosim.fmu.toolchains`'s, the gains :mod:`cosim.fmu.gains`', the keys
:mod:`cosim.fmu.keys`', one FMU's packing :mod:`cosim.fmu.pack`'s and its reference run
:mod:`cosim.fmu.reference`'s; their public names are importable from here too.
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from cosim.data.cache import ENV_VAR, cache_dir
from cosim.data.output import folder_lock, read_text
from cosim.data.shape import checked_json
from cosim.errors import UsageError
from cosim.fmu.cache import fmu_cache_dir, writable_dir, write_atomic
from cosim.fmu.declaration import (
    FMU_SRC,
    MODELS,
    ModelDeclaration,
    load_declaration,
    model_guid,
)
from cosim.fmu.gains import default_starts, gain_names, gain_starts
from cosim.fmu.generate import FMI_VERSIONS
from cosim.fmu.keys import build_key, file_digest, quick_keys, set_digest
from cosim.fmu.toolchains import (
    CFLAGS,
    DEFAULT_PLATFORMS,
    PLATFORMS,
    TOOLCHAINS,
    BuildError,
    PlatformUnavailable,
    Toolchain,
    compile_binary,
    parse_platforms,
    unavailable,
    unavailable_message,
)
from cosim.lazy import lazy_exports
from cosim.vehicle.params import Parameters, load_parameters

__all__ = [
    "CFLAGS",
    "DEFAULT_PLATFORMS",
    "FMI3_FOLDER",
    "FMI_VERSIONS",
    "MAX_CACHE_BYTES",
    "MODELS",
    "PLATFORMS",
    "TOOLCHAINS",
    "BuildError",
    "PlatformUnavailable",
    "Toolchain",
    "build_fmus",
    "compile_binary",
    "declarations",
    "gain_names",
    "gain_starts",
    "parse_fmi_versions",
    "parse_platforms",
    "set_digest",
    "unavailable",
    "unavailable_message",
]

# One FMU's packing and reference run, imported when a model is built (a run whose FMUs are
# built already does without them, their generators and the documentation's html); their
# public names, importable from here, are theirs to list.
__getattr__, __dir__ = lazy_exports(__name__, {
    "LS_REF": "cosim.fmu.reference", "run_reference": "cosim.fmu.reference",
    "stimuli_array": "cosim.fmu.reference", "write_reference": "cosim.fmu.reference",
    "write_sources": "cosim.fmu.pack"})

_CACHE_FILE = "build-hash.json"
#: The largest build-hash.json read (it holds a digest per model: about 1 kB); a larger one
#: is not the build's, and the set is rebuilt.
MAX_CACHE_BYTES = 2**20


def _build_one(*args: Any, **kw: Any) -> Any:
    """One FMU's build (:func:`cosim.fmu.pack.build_one`), looked up here at each build."""
    from cosim.fmu.pack import build_one

    return build_one(*args, **kw)


def _build_one3(*args: Any, **kw: Any) -> Any:
    """One FMI 3.0 FMU's build (:func:`cosim.fmu.pack.build_one3`), likewise."""
    from cosim.fmu.pack import build_one3

    return build_one3(*args, **kw)
#: The sub-folder of an output folder that holds the FMI 3.0 FMUs (same file names).
FMI3_FOLDER = "fmi3"


def parse_fmi_versions(text: str | Iterable[int | str]) -> tuple[int, ...]:
    """``"2,3"`` (or a list) -> the FMI versions to build, in :data:`FMI_VERSIONS` order;
    an unknown one is a :class:`~cosim.errors.UsageError` naming it."""
    names = [str(n).strip() for n in (text.split(",") if isinstance(text, str) else text)]
    names = [n for n in names if n]
    known = {str(v): v for v in FMI_VERSIONS}
    bad = [n for n in names if n not in known]
    if bad or not names:
        raise UsageError(f"--fmi: unknown FMI version {', '.join(map(repr, bad)) or '(none)'}"
                         f"; known: {', '.join(known)}")
    return tuple(v for v in FMI_VERSIONS if str(v) in names)


def declarations(
    observer_starts: Mapping[str, float] | None = None,
    models: Iterable[str] = MODELS,
    params: Parameters | None = None,
    car_starts: Mapping[str, float | int] | None = None,
) -> dict[str, ModelDeclaration]:
    """The resolved declarations of ``models``, with the observers' start overrides applied;
    what is not given comes from the default designs (:func:`cosim.fmu.gains.default_starts`).
    """
    models = tuple(models)
    p = params if params is not None else load_parameters()
    observer_starts, car_starts = default_starts(models, observer_starts, params, car_starts)
    out = {}
    for name in models:
        if name not in MODELS:
            raise BuildError(f"unknown model {name!r}; known: {list(MODELS)}")
        starts = {"observer": observer_starts, "carobserver": car_starts}.get(name)
        out[name] = load_declaration(FMU_SRC / name, params=p,
                                     starts=dict(starts) if starts is not None else None)
    return out


def build_fmus(
    out_dir: Path | None = None,
    observer_starts: Mapping[str, float] | None = None,
    models: Iterable[str] = MODELS,
    *,
    force: bool = False,
    params: Parameters | None = None,
    platforms: Iterable[str] = DEFAULT_PLATFORMS,
    car_starts: Mapping[str, float | int] | None = None,
    fmi: int = 2,
) -> dict[str, Path]:
    """Build the FMI ``fmi``.0 FMUs of ``models``; return {model folder name: .fmu path}.

    ``platforms`` names the binaries each FMU holds (:data:`PLATFORMS`; linux64 is always
    among them). A platform whose compiler is not installed raises
    :class:`PlatformUnavailable` before anything is built: ask :func:`unavailable` first to
    build the others.

    They go to ``out_dir``, else to the per-user FMU cache (:mod:`cosim.fmu.cache`), in a
    sub-folder named by the build keys of the whole set. ``observer_starts`` overrides start
    values of the observer's parameters (a design's or bank's ``fmu_parameters``, Table 1
    values), ``car_starts`` those of the FullVehicleObserver (a car design's parameters);
    without them they are the default designs' (the bank `cosim build` bakes in). A
    model is rebuilt only when the hash of its sources, resolved declaration, build flags and
    generator differs from the one stored in the folder's ``build-hash.json`` (or the .fmu is
    missing, or ``force``).

    ``fmi`` is 2 (FMI 2.0, the default) or 3 (FMI 3.0 co-simulation, from the same
    declarations, GUIDs and value references; Integer and Boolean references are offset,
    :data:`cosim.fmu.fmi3.FMI3_VR_OFFSET`): its FMUs go to ``out_dir/fmi3/``
    (:data:`FMI3_FOLDER`), same file names, else to their own set folder of the cache.
    """
    if fmi not in FMI_VERSIONS:
        raise BuildError(f"unknown FMI version {fmi!r}; known: {', '.join(map(str, FMI_VERSIONS))}")
    targets = parse_platforms(platforms)
    missing = unavailable(targets)
    if missing:
        raise PlatformUnavailable(unavailable_message(missing))
    models = tuple(models)
    quick = _quick_keys(models, observer_starts, params, car_starts, targets, fmi)
    folder = _version_folder(Path(out_dir), fmi) if out_dir is not None else None
    if quick and not force:
        found = _quick_found(folder, quick)
        if found is not None:
            return found
    observer_starts, car_starts = default_starts(models, observer_starts, params, car_starts)
    decls = declarations(observer_starts, models, params, car_starts)
    guids = {name: model_guid(decl) for name, decl in decls.items()}
    keys = {name: build_key(decl, guids[name], targets, fmi) for name, decl in decls.items()}
    if folder is not None:
        out = writable_dir(folder)
    else:
        out = writable_dir(fmu_cache_dir() / set_digest(keys),
                           f"set {ENV_VAR} to a writable folder")
    with folder_lock(out, what="building FMUs"):  # one build at a time in a folder
        result = _build_all(out, decls, guids, keys, force, targets, quick or {}, fmi)
    if quick and out_dir is None:
        _remember(quick, out)
    return result


def _version_folder(out_dir: Path, fmi: int) -> Path:
    """Where a given output folder's FMI ``fmi``.0 FMUs go: itself, or its fmi3/."""
    return out_dir if fmi == 2 else out_dir / FMI3_FOLDER


def _quick_keys(models: tuple[str, ...], observer_starts: Mapping[str, float] | None,
                params: Parameters | None, car_starts: Mapping[str, float | int] | None,
                platforms: tuple[str, ...], fmi: int = 2) -> dict[str, str] | None:
    """{model: quick key} (:func:`cosim.fmu.keys.quick_keys`) of the sources under
    ``FMU_SRC`` and the starts as given (those left to the default designs by what those
    are made from), or None when a model folder cannot be read."""
    return quick_keys(models, observer_starts, params, car_starts, platforms, FMU_SRC, fmi)


def _quick_link(quick: Mapping[str, str]) -> Path:
    """The file naming the FMU cache's folder of the set with these quick keys (beside the
    FMU cache, which holds one folder per set and nothing else)."""
    return cache_dir() / "fmu-sets" / set_digest(quick)


def _remember(quick: Mapping[str, str], out: Path) -> None:
    """Write the quick link to ``out`` (none where it cannot be written: the next run then
    resolves the declarations, nothing else)."""
    with contextlib.suppress(BuildError):  # atomic_write makes the folder
        write_atomic(_quick_link(quick), out.name.encode())


def _quick_found(out_dir: Path | None, quick: Mapping[str, str]) -> dict[str, Path] | None:
    """The set's FMUs when its folder (``out_dir``, else the cache's folder that the quick
    link names) holds every one, built from these inputs and unaltered; else None."""
    try:
        out = out_dir if out_dir is not None else (
            fmu_cache_dir() / Path(read_text(_quick_link(quick), 64).strip()).name)
        cache = _read_record(out / _CACHE_FILE)
    except (OSError, ValueError):
        return None
    found = {}
    for name, key in quick.items():
        entry = cache.get(name) if isinstance(cache, dict) else None
        if not isinstance(entry, dict) or entry.get("quick") != key:
            return None
        fmu = out / str(entry.get("fmu"))
        if fmu.parent != out or file_digest(fmu) != entry.get("sha256"):
            return None
        found[name] = fmu
    return found


def _build_all(out: Path, decls: Mapping[str, ModelDeclaration], guids: Mapping[str, str],
               keys: Mapping[str, str], force: bool, platforms: tuple[str, ...],
               quick: Mapping[str, str], fmi: int = 2) -> dict[str, Path]:
    build = _build_one if fmi == 2 else _build_one3
    cache_path = out / _CACHE_FILE
    try:
        cache = _read_record(cache_path)
    except (OSError, ValueError):
        cache = {}
    if not isinstance(cache, dict):
        cache = {}
    result: dict[str, Path] = {}
    noted = False  # quick keys added to entries kept as they are: written once, at the end
    for name, decl in decls.items():
        fmu = out / f"{decl.identifier}.fmu"
        entry = cache.get(name)
        if not force and isinstance(entry, dict) and entry.get("key") == keys[name]:
            if file_digest(fmu) == entry.get("sha256"):
                result[name] = fmu
                if name in quick and entry.get("quick") != quick[name]:
                    entry.update(quick=quick[name], fmu=fmu.name)
                    noted = True
                continue
            if fmu.exists():
                print(f"cosim: note: {fmu} is not the FMU built there (altered or truncated); "
                      "building it again", file=sys.stderr)
        build(decl, guids[name], fmu, platforms)
        cache[name] = {"key": keys[name], "sha256": file_digest(fmu)}
        if name in quick:
            cache[name].update(quick=quick[name], fmu=fmu.name)
        _write_record(cache_path, cache)
        result[name] = fmu
    if noted:
        _write_record(cache_path, cache)
    return result


def _read_record(path: Path) -> Any:
    """A folder's build-hash.json as read (raises OSError or ValueError)."""
    return json.loads(checked_json(read_text(path, MAX_CACHE_BYTES)))


def _write_record(path: Path, cache: Mapping[str, Any]) -> None:
    write_atomic(path, json.dumps(cache, indent=1, sort_keys=True).encode())
