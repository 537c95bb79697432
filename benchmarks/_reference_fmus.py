"""Neutral FMUs for the master benchmark: four of the Modelica Association's Reference FMUs.

They are built here from their source, never committed: give the benchmark a checkout of
https://github.com/modelica/Reference-FMUs (a source tree, or a bare git directory, whose
HEAD is then exported) with ``--reference-fmus PATH`` or ``$REFERENCE_FMUS``. The build is
the project's own CMake build at its release settings (``-DFMI_VERSION=2
-DCMAKE_BUILD_TYPE=Release``, -O3), into ``<cosim cache>/reference-fmus/<key>/``, once.

The system couples the four so that every master moves values between them:
VanDerPol.x0 -> Feedthrough.Float64_continuous_input and BouncingBall.h ->
Feedthrough.Float64_discrete_input; Dahlquist runs alone.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tarfile
import tempfile
from pathlib import Path

from cosim.data.cache import cache_dir
from cosim.master import Component, System

MODELS = ("BouncingBall", "Dahlquist", "VanDerPol", "Feedthrough")
CONNECTIONS = ("vdp.x0 -> ft.Float64_continuous_input", "bb.h -> ft.Float64_discrete_input")
RECORD = ("bb.h", "bb.v", "dq.x", "vdp.x0", "vdp.x1", "ft.Float64_continuous_output",
          "ft.Float64_discrete_output")


def neutral_system(fmus: dict[str, Path], stop: float, step: float) -> System:
    comps = [Component("bb", fmus["BouncingBall"]), Component("dq", fmus["Dahlquist"]),
             Component("vdp", fmus["VanDerPol"]), Component("ft", fmus["Feedthrough"])]
    return System.build(comps, CONNECTIONS, RECORD, stop=stop, step=step)


def reference_fmus(given: str | None) -> dict[str, Path] | None:
    """{model: .fmu} built from the checkout at ``given`` (or $REFERENCE_FMUS); None if none."""
    src = given or os.environ.get("REFERENCE_FMUS")
    if not src:
        return None
    root = Path(src).expanduser().resolve()
    key = hashlib.sha256(_revision(root).encode()).hexdigest()[:16]
    out = cache_dir() / "reference-fmus" / key
    fmus = {m: out / "build" / "fmus" / f"{m}.fmu" for m in MODELS}
    if not all(p.is_file() for p in fmus.values()):
        _build(root, out)
    return fmus


def _revision(root: Path) -> str:
    if (root / "HEAD").is_file() and (root / "objects").is_dir():  # a bare git directory
        rev = subprocess.run(["git", "--git-dir", str(root), "rev-parse", "HEAD"], check=True,
                             capture_output=True, text=True).stdout.strip()
        return f"git:{rev}"
    return f"tree:{root}:{(root / 'CMakeLists.txt').stat().st_mtime_ns}"


def _build(root: Path, out: Path) -> None:
    shutil.rmtree(out, ignore_errors=True)
    tree = out / "src"
    tree.mkdir(parents=True)
    if (root / "HEAD").is_file() and (root / "objects").is_dir():
        with tempfile.TemporaryFile() as fh:
            subprocess.run(["git", "--git-dir", str(root), "archive", "HEAD"], check=True,
                           stdout=fh)
            fh.seek(0)
            with tarfile.open(fileobj=fh) as tar:
                tar.extractall(tree, filter="data")
    else:
        shutil.copytree(root, tree, dirs_exist_ok=True)
    build = out / "build"
    subprocess.run(["cmake", "-S", str(tree), "-B", str(build), "-DFMI_VERSION=2",
                    "-DCMAKE_BUILD_TYPE=Release"], check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(build), "-j2", "--target", *MODELS], check=True,
                   capture_output=True)
