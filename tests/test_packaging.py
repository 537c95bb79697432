"""What `pip install` gives a user.

The sdist is built from a copy of the source tree, and the wheel from the sdist (as
``python -m build`` does), so the sdist is proven to build. The sdist holds everything its
tests need; the wheel holds the package, its data, py.typed and the LICENSE. The wheel is then
installed with its dependencies into a fresh venv outside the checkout, and the README's
commands run from another folder: their output is checked against the README and the
development install, and the FMUs must land in the per-user cache, never in the installed
package or the checkout.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tarfile
import time
import tomllib
import zipfile
from pathlib import Path
from typing import Any

import pytest
import yaml

import cosim
from cosim.fmu import IDENTIFIERS

ROOT = Path(__file__).resolve().parents[1]
#: Folders of the source tree that the sdist carries whole.
SDIST_TREES = ("src", "tests", "benchmarks", "models", "fmu_src", "docs")
SDIST_FILES = ("pyproject.toml", "README.md", "LICENSE", "CITATION.cff", "Makefile",
               "MANIFEST.in")
_JUNK = {"__pycache__", ".pytest_cache", ".ruff_cache"}


def _tree(root: Path, folder: str) -> set[str]:
    """Files under ``root/folder`` as relative POSIX paths, without caches and build output."""
    return {p.relative_to(root).as_posix() for p in (root / folder).rglob("*")
            if p.is_file() and not _JUNK & set(p.parts) and p.suffix != ".pyc"
            and ".egg-info" not in p.as_posix()}


def _run(cmd: list[str | Path], **kw: Any) -> subprocess.CompletedProcess[str]:
    res = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=900,
                         **kw)
    assert res.returncode == 0, f"{cmd}\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res


@pytest.fixture(scope="module")
def dists(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The sdist and the wheel, built from a copy of the source tree (nothing is written into
    the checkout)."""
    tmp = tmp_path_factory.mktemp("dist")
    src = tmp / "source"
    (src).mkdir()
    for name in SDIST_FILES:
        shutil.copy2(ROOT / name, src / name)
    for folder in SDIST_TREES:
        for rel in _tree(ROOT, folder):
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, src / rel)
    _run([sys.executable, "-m", "build", "--outdir", tmp / "out", src])
    (sdist,) = (tmp / "out").glob("*.tar.gz")
    (wheel,) = (tmp / "out").glob("*.whl")
    return {"sdist": sdist, "wheel": wheel, "source": src}


def test_distribution_name_and_version_are_one(dists: dict[str, Path]) -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert project["name"] == cosim.DISTRIBUTION == "cosim-er-observer"
    assert project["dynamic"] == ["version"] and "version" not in project
    assert dists["wheel"].name == f"cosim_er_observer-{cosim.__version__}-py3-none-any.whl"
    with zipfile.ZipFile(dists["wheel"]) as z:
        meta = z.read(f"cosim_er_observer-{cosim.__version__}.dist-info/METADATA").decode()
    assert f"\nName: {cosim.DISTRIBUTION}\n" in meta
    assert f"\nVersion: {cosim.__version__}\n" in meta
    assert "\nLicense-Expression: BSD-3-Clause\n" in meta
    assert "\nProvides-Extra: dask\n" in meta


def test_citation_cites_the_software_and_the_paper() -> None:
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert cff["version"] == cosim.__version__
    assert cff["license"] == "BSD-3-Clause"
    assert cff["authors"] == [{"name": "The cosim developers"}]
    (paper,) = cff["references"]
    assert paper["type"] == "article"
    assert paper["title"] == "H∞ Observer for Damper Force in a Semi-Active Suspension"
    # no invented people: the paper's authors are an entity named by the paper's title
    assert all(set(a) == {"name"} and paper["title"] in a["name"] for a in paper["authors"])
    assert set(cff) <= {"cff-version", "message", "type", "title", "abstract", "authors",
                        "version", "license", "keywords", "references"}
    assert "BSD 3-Clause License" in (ROOT / "LICENSE").read_text(encoding="utf-8")


def test_the_sdist_holds_what_its_tests_need(dists: dict[str, Path]) -> None:
    with tarfile.open(dists["sdist"]) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    src = dists["source"]
    need = set(SDIST_FILES) | {"tests/conftest.py", "tests/fmu_host.py"}
    for folder in SDIST_TREES:
        need |= _tree(src, folder)
    assert need - names == set()
    assert not [n for n in names if _JUNK & set(n.split("/")) or n.endswith(".pyc")]


def test_the_wheel_holds_the_package_its_data_and_license(dists: dict[str, Path]) -> None:
    with zipfile.ZipFile(dists["wheel"]) as z:
        names = set(z.namelist())
        dist_info = f"cosim_er_observer-{cosim.__version__}.dist-info"
        assert z.read(f"{dist_info}/licenses/LICENSE") == (ROOT / "LICENSE").read_bytes()
        entry_points = z.read(f"{dist_info}/entry_points.txt").decode()
    assert "cosim = cosim.console:main" in entry_points
    need = {"cosim/py.typed"}
    need |= {rel.removeprefix("src/") for rel in _tree(ROOT, "src")}
    need |= {"cosim/data/" + rel for rel in _tree(ROOT, "models") | _tree(ROOT, "fmu_src")}
    assert need - names == set()
    assert {"cosim/data/models/inove_1to5.toml", "cosim/data/fmu_src/shared/fmi2_layer.c",
            "cosim/data/models/scenarios/test2.toml",
            "cosim/data/models/sweeps/robustness_tau.toml",
            "cosim/data/models/example_recording.csv"} <= names
    assert not [n for n in names if n.startswith(("tests/", "benchmarks/"))
                or n.endswith((".fmu", ".pyc"))]


# --------------------------------------------------------------------------- as a new user


@pytest.fixture(scope="module")
def user(dists: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A fresh venv outside the checkout with the wheel installed, a working folder and a
    per-user cache of its own (XDG_CACHE_HOME)."""
    home = tmp_path_factory.mktemp("user")
    assert not home.is_relative_to(ROOT)
    venv = home / "venv"
    t0 = time.perf_counter()
    _run([sys.executable, "-m", "venv", venv])
    _run([venv / "bin" / "python", "-m", "pip", "install", "--quiet", dists["wheel"]])
    print(f"fresh venv + pip install of the wheel: {time.perf_counter() - t0:.1f} s")
    work = home / "work"
    work.mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "COSIM_CACHE_DIR", "PYTHONHOME")}
    env.update(XDG_CACHE_HOME=str(home / "cache"), PATH=f"{venv / 'bin'}:{env['PATH']}",
               MPLBACKEND="agg")
    return {"venv": venv, "work": work, "cache": home / "cache" / "cosim-er-observer",
            "env": env}


def _cosim(user: dict[str, Any], *args: str) -> subprocess.CompletedProcess[str]:
    return _run([user["venv"] / "bin" / "cosim", *args], cwd=user["work"], env=user["env"])


def _fmus_in(folder: Path) -> dict[str, int]:
    """Every .fmu under ``folder`` (not under a checkout's .venv or .git) and its mtime."""
    tops = [p for p in folder.iterdir() if p.name not in (".venv", ".git")]
    return {str(f): f.stat().st_mtime_ns for top in tops
            for f in ([top] if top.is_file() else top.rglob("*.fmu")) if f.suffix == ".fmu"}


def _readme_table() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return re.findall(r"^\| [1-6] \| .*\|$", text, re.M)[:6]


def same_table2(rows: list[str], want: list[str]) -> bool:
    """The rows of a Table 2 equal the README's, every cell as printed: each of the three
    designs is one well-defined gain (the literal paper design's the analytic centre of its
    gamma -> 0 limit, no longer a solver's stop on a flat optimum that followed the BLAS
    kernel's rounding), so no digit may move."""
    return rows == want


def test_the_readme_commands_work_from_another_folder(user: dict[str, Any]) -> None:
    checkout_fmus = _fmus_in(ROOT)
    site = _run([user["venv"] / "bin" / "python", "-c",
                 "import cosim, cosim.data; print(cosim.__file__); "
                 "print(cosim.data.models_dir())"], cwd=user["work"], env=user["env"])
    package = Path(site.stdout.splitlines()[0]).parent
    assert package.is_relative_to(user["venv"]) and not package.is_relative_to(ROOT)
    assert Path(site.stdout.splitlines()[1]) == package / "data" / "models"

    assert _cosim(user, "--version").stdout.strip() == f"cosim {cosim.__version__}"

    design = _cosim(user, "design").stdout
    assert f"(parameters: {package / 'data' / 'models' / 'inove_1to5.toml'})" in design
    assert "Verification (independent of the solver" in design and "PASSED" in design
    dev = subprocess.run([sys.executable, "-m", "cosim.cli", "design"], capture_output=True,
                         text=True, timeout=300).stdout

    def numbers(text: str) -> list[str]:  # all but the file path and the solve time
        return [ln for ln in text.splitlines() if "parameters:" not in ln
                and not ln.strip().startswith("solver")]

    assert numbers(design) == numbers(dev)

    built = _cosim(user, "build").stdout.splitlines()
    paths = {line.split()[0]: Path(line.split()[1]) for line in built}
    assert sorted(paths) == sorted(IDENTIFIERS)
    (folder,) = {p.parent for p in paths.values()}
    assert folder.parent == user["cache"] / "fmus" and all(p.is_file() for p in paths.values())

    run = _cosim(user, "run", "test2").stdout
    test2 = next(r for r in _readme_table() if r.startswith("| 2 |")).split("|")
    assert f"ESR         {test2[4].strip()} " in run  # the README's Table 2, default design
    assert f"NRMSE       {test2[8].strip().removesuffix('%')} %" in run
    out = user["work"] / "results" / "test2"
    assert (out / "test2.csv").read_text().count("\n") == 20002  # header + 20 s at 1 ms
    assert (out / "test2_force.png").stat().st_size > 10_000
    assert (out / "test2_accelerations.png").stat().st_size > 10_000

    table = _cosim(user, "table2").stdout
    rows = re.findall(r"^\| [1-6] \| .*\|$", table, re.M)
    assert same_table2(rows, _readme_table())  # the table the README shows, row for row
    md = user["work"] / "results" / "table2" / "table2.md"
    assert re.findall(r"^\| [1-6] \| .*\|$", md.read_text(), re.M) == rows
    assert len(list((user["work"] / "results" / "table2").glob("test*_force.png"))) == 6

    assert "66 runs" in _cosim(user, "sweep", "robustness_tau", "--dry-run").stdout
    replay = _cosim(user, "replay", "example_recording").stdout
    assert "ESR" in replay and (user["work"] / "results" / "replay" / "example_recording" /
                                "example_recording_estimate.csv").is_file()
    # the robustness suite ships too: one case of it, as the README shows the full run
    rob = _cosim(user, "robustness", "--cases", "potholes, fixed PWM, 5 ms", "--no-ablations",
                 "--no-figures").stdout
    assert "| potholes, fixed PWM, 5 ms |" in rob
    assert (user["work"] / "results" / "robustness" / "robustness.csv").is_file()
    # the whole loop as one FMU: the installed package's dependency builds the container
    assert "wrote" in _cosim(user, "export-container", "test2", "Loop.fmu").stdout
    assert (user["work"] / "Loop.fmu").stat().st_size > 100_000

    # every command reused the one default build, in the per-user cache only
    assert [p.name for p in (user["cache"] / "fmus").iterdir()] == [folder.name]
    assert _fmus_in(user["venv"]) == {} and _fmus_in(ROOT) == checkout_fmus


def test_table2_comparison_is_cell_for_cell() -> None:
    """The README comparison: no cell may move, the literal design's included."""
    row = ("| 2 | Rough road | 0.0104 | 0.0038 | 0.0012 | 0.0020 | 1.86 % | 0.96% | 0.55% | "
           "0.72% |")
    assert same_table2([row], [row])
    assert not same_table2([row.replace("0.0020", "0.0021")], [row])  # the literal design's
    assert not same_table2([row.replace("0.72%", "0.73%")], [row])
    assert not same_table2([row.replace("0.0038", "0.0039")], [row])  # the default's cell
    assert not same_table2([row.replace("0.55%", "0.56%")], [row])


def test_the_makefiles_editable_install_prints_no_setuptools_warning(
        dists: dict[str, Path], tmp_path: Path) -> None:
    """``make demo`` and ``make test`` install the checkout editable; their output is quiet."""
    recipe = next(line.strip() for line in (ROOT / "Makefile").read_text().splitlines()
                  if "pip install --quiet -e" in line)
    prefix = re.search(r'^EDITABLE\s*:=\s*(\S+)="([^"]*)"', (ROOT / "Makefile").read_text(),
                       re.M)
    assert recipe.startswith("$(EDITABLE) ") and prefix, recipe
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", venv])
    _run([venv / "bin" / "python", "-m", "pip", "install", "--quiet", "--upgrade", "pip"])
    env = {**os.environ, prefix.group(1): prefix.group(2)}
    res = _run([venv / "bin" / "pip", "install", "--quiet", "--no-deps", "-e",
                dists["source"]], env=env)
    assert "Editable installation" not in res.stderr + res.stdout, res.stderr
