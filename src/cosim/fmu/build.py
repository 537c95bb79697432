"""Compile and pack the FMUs, cached on sources + declaration + observer start values.

Each ``<modelIdentifier>.fmu`` holds modelDescription.xml, a binary per platform built
(``binaries/linux64/<id>.so``; ``binaries/win64/<id>.dll`` too when asked for and mingw-w64 is
installed, see :data:`TOOLCHAINS`), sources/ (every C file and header, listed in
<SourceFiles>, and a CMakeLists.txt, so CMake, fmpy's ``build_platform_binary`` or any IDE can
build it for another platform), documentation/index.html and a reference result in
``extra/org.fmi-standard.fmi-ls-ref/`` produced by running the freshly built FMU with fmpy.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np

from cosim.data.cache import ENV_VAR, cache_dir
from cosim.data.output import OutputError, atomic_write, folder_lock, read_text
from cosim.data.shape import checked_json
from cosim.errors import FmuError, UsageError
from cosim.fmu.cache import fmu_cache_dir, writable_dir
from cosim.fmu.declaration import (
    FMU_SRC,
    MODELS,
    ModelDeclaration,
    load_declaration,
    model_guid,
    source_files,
)
from cosim.fmu.generate import (
    c_sources,
    cmake_lists,
    documentation_html,
    model_description,
    variables_c,
    variables_h,
)
from cosim.vehicle.params import DEFAULT_PARAMS_FILE, Parameters, load_parameters

CFLAGS = (
    "-std=c99", "-Wall", "-Wextra", "-Werror", "-O3", "-fPIC", "-shared",
    "-fvisibility=hidden", "-Wl,-z,defs",
)


@dataclass(frozen=True)
class Toolchain:
    """How one FMI 2.0 platform's binary is compiled here."""

    platform: str  # the folder under binaries/ (FMI 2.0 section 2.3)
    env: str  # environment variable naming another compiler
    compiler: str  # the compiler used when ``env`` is unset
    flags: tuple[str, ...]
    suffix: str  # of the shared library
    install: str  # what to install when the compiler is missing

    def command(self) -> str:
        """The compiler command: ``$env``, else the default."""
        return os.environ.get(self.env) or self.compiler

    def available(self) -> bool:
        """Whether the compiler can be found on PATH (or is a path that exists)."""
        cc = self.command()
        return shutil.which(cc) is not None


#: The platforms a build can produce. linux64 is the host's gcc with ELF-only flags (hidden
#: symbols, no undefined symbols at link time: ``-Wl,-z,defs``). win64 is the mingw-w64
#: cross-compiler: a PE DLL exports only the fmi2 functions, which the FMI header marks
#: __declspec(dllexport), and cannot link with an undefined symbol, so the ELF flags go;
#: -static-libgcc keeps the DLL free of libgcc's DLL (it imports KERNEL32 and msvcrt only), and
#: -s drops the symbol table (200 kB), as the ELF .so keeps only its dynamic symbols.
TOOLCHAINS = {
    "linux64": Toolchain("linux64", "CC", "gcc", CFLAGS, ".so",
                         "gcc (Debian: apt-get install gcc)"),
    "win64": Toolchain(
        "win64", "CC_WIN64", "x86_64-w64-mingw32-gcc",
        ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O3", "-shared", "-static-libgcc",
         "-s"),
        ".dll", "mingw-w64 (Debian/Ubuntu: apt-get install gcc-mingw-w64-x86-64)"),
}
PLATFORMS = tuple(TOOLCHAINS)
#: What a build produces unless told otherwise.
DEFAULT_PLATFORMS = ("linux64",)
LS_REF = "extra/org.fmi-standard.fmi-ls-ref"
_CACHE_FILE = "build-hash.json"
#: The largest build-hash.json read (it holds a digest per model: about 1 kB); a larger one
#: is not the build's, and the set is rebuilt.
MAX_CACHE_BYTES = 2**20


class BuildError(FmuError):
    """Compiling, packing or the reference run of an FMU failed."""


class PlatformUnavailable(BuildError):
    """A platform was asked for whose compiler is not installed here."""


def parse_platforms(text: str | Iterable[str]) -> tuple[str, ...]:
    """``"linux64,win64"`` (or a list) -> the platforms, linux64 first; unknown ones are a
    :class:`~cosim.errors.UsageError` naming them. linux64 is always built: the build's
    reference run needs it."""
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text)]
    names = [n for n in names if n]
    bad = [n for n in names if n not in TOOLCHAINS]
    if bad or not names:
        raise UsageError(f"--platform: unknown platform {', '.join(map(repr, bad)) or '(none)'}"
                         f"; known: {', '.join(PLATFORMS)}")
    return tuple(p for p in PLATFORMS if p in names or p == "linux64")


def unavailable(platforms: Iterable[str]) -> list[str]:
    """The platforms of ``platforms`` whose compiler is not installed here."""
    return [p for p in platforms if not TOOLCHAINS[p].available()]


def unavailable_message(platforms: Iterable[str]) -> str:
    """One line saying which platforms cannot be built here and what to install."""
    parts = [f"{p} binaries need {TOOLCHAINS[p].command()!r}, which is not installed: install "
             f"{TOOLCHAINS[p].install} or set {TOOLCHAINS[p].env}" for p in platforms]
    return "; ".join(parts)


def gain_names() -> list[str]:
    """Names of the observer gain parameters, L_ij = row i (state), column j (sensor)."""
    return [f"L_{i}{j}" for i in range(1, 6) for j in range(1, 3)]


def gain_starts(L: np.ndarray) -> dict[str, float]:
    """Map a 5x2 gain matrix to the observer start-value dict (``L_11`` ... ``L_52``)."""
    L = np.asarray(L, dtype=float)
    if L.shape != (5, 2):
        raise BuildError(f"observer gain must be 5x2, got shape {L.shape}")
    return {f"L_{i + 1}{j + 1}": float(L[i, j]) for i in range(5) for j in range(2)}


def placeholder_gain(p: Parameters) -> np.ndarray:
    """A stable placeholder observer gain: poles of A - L C placed at -30 ... -70 rad/s.

    Only used when the build is given no design; the H-infinity gain of cosim.design
    (``cosim build --design``) replaces it.
    """
    from scipy.signal import place_poles

    from cosim.vehicle.model import state_space

    ss = state_space(p)
    res = place_poles(ss.A.T, ss.C.T, [-30.0, -40.0, -50.0, -60.0, -70.0])
    return np.asarray(res.gain_matrix).T


#: The modules whose code shapes a built FMU (hashed into the build key).
_GENERATOR_MODULES = ("build.py", "cache.py", "declaration.py", "generate.py")


def _generator_sources() -> list[bytes]:
    pkg = files("cosim.fmu")
    return [(pkg / name).read_bytes() for name in _GENERATOR_MODULES]


def _environment(platforms: Iterable[str]) -> Any:
    """A hash of what shapes every build beside its declaration: the toolchains and flags of
    ``platforms``, the generator's code and the default parameter file (the build key and the
    quick key both start from it)."""
    h = hashlib.sha256()
    for p in platforms:
        tc = TOOLCHAINS[p]
        h.update(f"{p} {tc.command()} {' '.join(tc.flags)}\n".encode())
    for code in _generator_sources():
        h.update(code)
    if DEFAULT_PARAMS_FILE.exists():
        h.update(DEFAULT_PARAMS_FILE.read_bytes())
    return h


def _build_key(decl: ModelDeclaration, guid: str, platforms: Iterable[str]) -> str:
    h = _environment(platforms)
    h.update(guid.encode())
    h.update(decl.canonical().encode())
    return h.hexdigest()


def declarations(
    observer_starts: Mapping[str, float] | None = None,
    models: Iterable[str] = MODELS,
    params: Parameters | None = None,
    car_starts: Mapping[str, float | int] | None = None,
) -> dict[str, ModelDeclaration]:
    """The resolved declarations of ``models``, with the observers' start overrides applied.

    Without ``observer_starts`` (or without the L entries in it) the observer gain defaults
    to :func:`placeholder_gain`; without ``car_starts`` the FullVehicleObserver's to the
    Kalman gain of :func:`cosim.design.car.placeholder_parameters`.
    """
    p = params if params is not None else load_parameters()
    out = {}
    for name in models:
        if name not in MODELS:
            raise BuildError(f"unknown model {name!r}; known: {list(MODELS)}")
        starts: dict[str, float] | None = None
        if name == "observer":
            given = dict(observer_starts or {})
            # the placeholder only fills gains not given (scipy.signal takes ~0.9 s to import)
            starts = {} if set(gain_names()) <= set(given) else gain_starts(placeholder_gain(p))
            starts.update(given)
        elif name == "carobserver":
            if car_starts is None:
                from cosim.design.car import placeholder_parameters

                car_starts = placeholder_parameters()
            starts = dict(car_starts)
        out[name] = load_declaration(FMU_SRC / name, params=p, starts=starts)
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
) -> dict[str, Path]:
    """Build the FMUs of ``models``; return {model folder name: .fmu path}.

    ``platforms`` names the binaries each FMU holds (:data:`PLATFORMS`; linux64 is always
    among them). A platform whose compiler is not installed raises
    :class:`PlatformUnavailable` before anything is built: ask :func:`unavailable` first to
    build the others.

    They go to ``out_dir``, else to the per-user FMU cache (:mod:`cosim.fmu.cache`), in a
    sub-folder named by the build keys of the whole set. ``observer_starts`` overrides start
    values of the observer's Real parameters (the ten ``L_ij`` gains and Table 1 values),
    ``car_starts`` those of the FullVehicleObserver (a car design's parameters). A
    model is rebuilt only when the hash of its sources, resolved declaration, build flags and
    generator differs from the one stored in the folder's ``build-hash.json`` (or the .fmu is
    missing, or ``force``).
    """
    targets = parse_platforms(platforms)
    missing = unavailable(targets)
    if missing:
        raise PlatformUnavailable(unavailable_message(missing))
    models = tuple(models)
    quick = _quick_keys(models, observer_starts, params, car_starts, targets)
    if quick and not force:
        found = _quick_found(Path(out_dir) if out_dir is not None else None, quick)
        if found is not None:
            return found
    decls = declarations(observer_starts, models, params, car_starts)
    guids = {name: model_guid(decl) for name, decl in decls.items()}
    keys = {name: _build_key(decl, guids[name], targets) for name, decl in decls.items()}
    if out_dir is not None:
        out = writable_dir(Path(out_dir))
    else:
        out = writable_dir(fmu_cache_dir() / set_digest(keys),
                           f"set {ENV_VAR} to a writable folder")
    with folder_lock(out, what="building FMUs"):  # one build at a time in a folder
        result = _build_all(out, decls, guids, keys, force, targets, quick or {})
    if quick and out_dir is None:
        _remember(quick, out)
    return result


# A set found again from its inputs as given. Resolving the declarations (reading and
# checking every variables.toml, applying the parameters and starts) is most of the time a
# run spends on FMUs that are already built; the quick key hashes those inputs instead: the
# declaration and source files, the parameters, the starts, the build flags and the
# generator. It stands for the build key when every input is given: a default gain (the
# placeholder, or the car's) is computed by code outside the generator, so a set built
# without given starts is always resolved.


def _quick_keys(models: tuple[str, ...], observer_starts: Mapping[str, float] | None,
                params: Parameters | None, car_starts: Mapping[str, float | int] | None,
                platforms: tuple[str, ...]) -> dict[str, str] | None:
    """{model: quick key}, or None when some start would be a computed default."""
    if "observer" in models and not set(gain_names()) <= set(observer_starts or {}):
        return None
    if "carobserver" in models and car_starts is None:
        return None
    common = _environment(platforms)
    common.update(repr(params).encode())  # None: the default file, in the environment
    out = {}
    for name in models:
        if name not in MODELS:
            return None  # the full path names it
        h = common.copy()
        folder = FMU_SRC / name
        starts = {"observer": observer_starts, "carobserver": car_starts}.get(name) or {}
        h.update(repr(sorted(starts.items())).encode())
        for f in (folder / "variables.toml", *source_files(folder)):
            try:
                h.update(f"{f.name}\n".encode() + f.read_bytes())
            except OSError:
                return None
        out[name] = h.hexdigest()
    return out


def _quick_link(quick: Mapping[str, str]) -> Path:
    """The file naming the FMU cache's folder of the set with these quick keys (beside the
    FMU cache, which holds one folder per set and nothing else)."""
    return cache_dir() / "fmu-sets" / set_digest(quick)


def _remember(quick: Mapping[str, str], out: Path) -> None:
    """Write the quick link to ``out`` (none where it cannot be written: the next run then
    resolves the declarations, nothing else)."""
    with contextlib.suppress(BuildError):  # atomic_write makes the folder
        _write_atomic(_quick_link(quick), out.name.encode())


def _quick_found(out_dir: Path | None, quick: Mapping[str, str]) -> dict[str, Path] | None:
    """The set's FMUs when its folder (``out_dir``, else the cache's folder that the quick
    link names) holds every one, built from these inputs and unaltered; else None."""
    try:
        out = out_dir if out_dir is not None else (
            fmu_cache_dir() / Path(read_text(_quick_link(quick), 64).strip()).name)
        cache = json.loads(checked_json(read_text(out / _CACHE_FILE, MAX_CACHE_BYTES)))
    except (OSError, ValueError):
        return None
    found = {}
    for name, key in quick.items():
        entry = cache.get(name) if isinstance(cache, dict) else None
        if not isinstance(entry, dict) or entry.get("quick") != key:
            return None
        fmu = out / str(entry.get("fmu"))
        if fmu.parent != out or _file_digest(fmu) != entry.get("sha256"):
            return None
        found[name] = fmu
    return found


def _build_all(out: Path, decls: Mapping[str, ModelDeclaration], guids: Mapping[str, str],
               keys: Mapping[str, str], force: bool, platforms: tuple[str, ...],
               quick: Mapping[str, str]) -> dict[str, Path]:
    cache_path = out / _CACHE_FILE
    try:
        cache = json.loads(checked_json(read_text(cache_path, MAX_CACHE_BYTES)))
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
            if _file_digest(fmu) == entry.get("sha256"):
                result[name] = fmu
                if name in quick and entry.get("quick") != quick[name]:
                    entry.update(quick=quick[name], fmu=fmu.name)
                    noted = True
                continue
            if fmu.exists():
                print(f"cosim: note: {fmu} is not the FMU built there (altered or truncated); "
                      "building it again", file=sys.stderr)
        _build_one(decl, guids[name], fmu, platforms)
        cache[name] = {"key": keys[name], "sha256": _file_digest(fmu)}
        if name in quick:
            cache[name].update(quick=quick[name], fmu=fmu.name)
        _write_atomic(cache_path, json.dumps(cache, indent=1, sort_keys=True).encode())
        result[name] = fmu
    if noted:
        _write_atomic(cache_path, json.dumps(cache, indent=1, sort_keys=True).encode())
    return result


def _file_digest(path: Path) -> str | None:
    """SHA-256 of a file (None when it cannot be read): a built FMU's, kept beside its build
    key, is checked before the FMU is used again."""
    try:
        with path.open("rb") as fh:
            return hashlib.file_digest(fh, "sha256").hexdigest()
    except OSError:
        return None


def set_digest(keys: Mapping[str, str]) -> str:
    """The name of a set of builds in the FMU cache: a digest of every model's build key."""
    h = hashlib.sha256()
    for name in sorted(keys):
        h.update(f"{name}={keys[name]}\n".encode())
    return h.hexdigest()[:16]


def _write_atomic(path: Path, data: bytes) -> None:
    """Write ``path`` through a uniquely named temporary file (:func:`atomic_write`), so that
    concurrent builds into one folder never see a partial file."""
    try:
        atomic_write(path, lambda fh: fh.write(data), binary=True, what="")
    except OutputError as exc:
        raise BuildError(str(exc)) from None


def write_sources(decl: ModelDeclaration, guid: str, dest: Path) -> list[Path]:
    """Write the complete, flat sources/ folder of one FMU into ``dest``."""
    dest.mkdir(parents=True, exist_ok=True)
    # The same hand-written files the GUID is computed from (declaration.source_files).
    files = [Path(shutil.copy2(src, dest / src.name)) for src in source_files(decl.folder)]
    (dest / "variables.h").write_text(variables_h(decl, guid))
    (dest / "variables.c").write_text(variables_c(decl))
    (dest / "CMakeLists.txt").write_text(cmake_lists(decl))
    files += [dest / "variables.h", dest / "variables.c", dest / "CMakeLists.txt"]
    return files


def compile_binary(sources: Path, c_files: list[str], target: Path,
                   platform: str = "linux64") -> None:
    """Compile ``c_files`` of ``sources`` into the shared library ``target`` for
    ``platform`` (:data:`TOOLCHAINS`)."""
    tc = TOOLCHAINS[platform]
    cc = tc.command()
    target.parent.mkdir(parents=True, exist_ok=True)
    cmd = [cc, *tc.flags, f"-I{sources}", "-o", str(target)]
    cmd += [str(sources / f) for f in c_files] + ["-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        raise PlatformUnavailable(f"cannot run the C compiler {cc!r} ({exc}); install "
                                  f"{tc.install} or set {tc.env}") from None
    if proc.returncode != 0 or proc.stderr.strip():
        raise BuildError(f"compiling {target.name} failed:\n{' '.join(cmd)}\n{proc.stderr}")


def _build_one(decl: ModelDeclaration, guid: str, fmu: Path, platforms: Iterable[str]) -> None:
    with tempfile.TemporaryDirectory(prefix=f"cosim-{decl.name}-") as tmp:
        root = Path(tmp) / "fmu"
        srcdir = root / "sources"
        write_sources(decl, guid, srcdir)
        (root / "modelDescription.xml").write_text(model_description(decl, guid))
        (root / "documentation").mkdir()
        (root / "documentation" / "index.html").write_text(documentation_html(decl))
        for p in platforms:
            compile_binary(srcdir, c_sources(decl), root / "binaries" / p
                           / f"{decl.identifier}{TOOLCHAINS[p].suffix}", p)
        staged = Path(tmp) / fmu.name
        _zip(root, staged)
        ref = root / LS_REF
        ref.mkdir(parents=True)
        write_reference(decl, staged, ref)
        _zip(root, staged)
        _write_atomic(fmu, staged.read_bytes())


def _zip(root: Path, target: Path) -> None:
    if target.exists():
        target.unlink()
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(root.rglob("*")):
            if f.is_file():
                info = zipfile.ZipInfo(f.relative_to(root).as_posix(), (1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                z.writestr(info, f.read_bytes())


def stimuli_array(decl: ModelDeclaration) -> np.ndarray | None:
    """The reference-run input signal (fmpy structured array, linear between points)."""
    if not decl.stimuli:
        return None
    times = sorted({t for pts in decl.stimuli.values() for t, _ in pts})
    dtype = [("time", np.float64)] + [(n, np.float64) for n in decl.stimuli]
    arr = np.zeros(len(times), dtype=dtype)
    arr["time"] = times
    for n, pts in decl.stimuli.items():
        ts, vs = zip(*pts, strict=True)
        arr[n] = np.interp(times, ts, vs)
    return arr


def run_reference(decl: ModelDeclaration, fmu: Path) -> np.ndarray:
    """Run ``fmu`` with fmpy over the declared reference experiment; return the result."""
    from fmpy import simulate_fmu

    return simulate_fmu(
        str(fmu),
        start_time=0.0,
        stop_time=decl.stop_time,
        step_size=decl.step_size,
        output_interval=decl.step_size,
        input=stimuli_array(decl),
        output=[v.name for v in decl.of("output")],
        fmi_type="CoSimulation",
    )


def write_reference(decl: ModelDeclaration, fmu: Path, dest: Path) -> None:
    """Write the FMI-LS-REF manifest, stimuli and reference CSV of ``fmu`` into ``dest``."""
    from fmpy.util import write_csv

    try:
        result = run_reference(decl, fmu)
    except Exception as exc:
        raise BuildError(f"reference run of {fmu.name} failed: {exc}") from exc
    ref_name = f"{decl.identifier}-ref.csv"
    write_csv(str(dest / ref_name), result)
    stim = stimuli_array(decl)
    stim_xml = ""
    if stim is not None:
        write_csv(str(dest / f"{decl.identifier}-in.csv"), stim)
        stim_xml = f'\n    <Stimuli source="{decl.identifier}-in.csv"/>'
    (dest / "fmi-ls-manifest.xml").write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        "<fmiReferences\n"
        '  xmlns:fmi-ls="http://fmi-standard.org/fmi-ls-manifest"\n'
        '  fmi-ls:fmi-ls-name="org.fmi-standard.fmi-ls-ref"\n'
        '  fmi-ls:fmi-ls-version="1.0.0-rc.1"\n'
        '  fmi-ls:fmi-ls-description="Layered Standard providing reference stimuli and '
        'results for an FMU.">\n'
        f'  <Experiment name="default" description="Default experiment, parameters at their '
        f'start values" startTime="0.0" stopTime="{decl.stop_time!r}" '
        f'stepSize="{decl.step_size!r}" tolerance="1e-12">{stim_xml}\n'
        f'    <References source="{ref_name}"/>\n'
        "  </Experiment>\n"
        "</fmiReferences>\n"
    )
