"""The platforms an FMU's binaries are compiled for, their compilers, and the compiling.

:data:`TOOLCHAINS` names each FMI 2.0 platform's compiler and flags; :func:`parse_platforms`
reads a ``--platform`` list, :func:`unavailable` and :func:`unavailable_message` tell which
compilers are missing, :func:`compile_binary` compiles one model's shared library. The
errors of a build (:class:`BuildError`, :class:`PlatformUnavailable`) are defined here, at the
bottom of the build's modules.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from cosim.errors import FmuError, UsageError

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
#: The FMI 3.0 binaries folder of each platform (FMI 3.0 section 2.5.1: <arch>-<sys>).
FMI3_FOLDERS = {"linux64": "x86_64-linux", "win64": "x86_64-windows"}
#: What a build produces unless told otherwise.
DEFAULT_PLATFORMS = ("linux64",)


def binary_folder(platform: str, fmi: int = 2) -> str:
    """The folder under binaries/ of ``platform``'s library in an FMI ``fmi``.0 FMU."""
    return TOOLCHAINS[platform].platform if fmi == 2 else FMI3_FOLDERS[platform]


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

