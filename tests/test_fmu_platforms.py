"""Other platforms: win64 binaries cross-built with mingw-w64 and run under wine, the
CMakeLists.txt of each FMU's sources/, and a platform that cannot be built here.

The same small C host (tests/fmu_platform_host.c) is compiled for linux64 (gcc, dlopen) and
for win64 (mingw-w64, LoadLibrary), for FMI 2.0 and (-DHOST_FMI3) for the FMI 3.0 variants;
one process of each runs every case of one plan: all the FMUs, with non-default parameters
(the ISO and chirp roads, the random PWM, the hysteretic plant with lift-off, the ADC and
delay of the sensor chain, the default discrete observer), 2000 steps of 1 ms each. The
win64 DLLs under wine must match the linux64 binaries of their version within 1e-12
(relative to the output's size, or absolute below 1). The two C libraries' libm functions
(exp, tanh, sin, log) may differ in the last bit; nothing else may.

CI installs mingw-w64 and wine (.ci/run, which sets COSIM_CI=1); there a missing tool fails
the test. Elsewhere the tests skip, naming the Debian package to install.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from cosim.fmu import IDENTIFIERS, MODELS, build_fmus
from cosim.fmu.toolchains import binary_folder
from cosim.master.fmi_versions import array_elements, parameter_sets

HOST_C = Path(__file__).with_name("fmu_platform_host.c")
MINGW = "x86_64-w64-mingw32-gcc"
STEPS, STEP = 2000, 1e-3
#: Input signals by unit: (offset, amplitude, frequency in Hz) of a triangle wave.
INPUTS = {"m": (0.0, 0.005, 1.3), "m/s": (0.0, 0.05, 2.1), "m/s2": (0.0, 2.0, 7.0),
          "1": (0.25, 0.15, 0.5), "N": (0.0, 20.0, 3.7), "rad/s": (0.0, 0.05, 1.7)}
#: The cases per model: the FMU's Integer/Real parameters by name (the built start values
#: otherwise). Each runs STEPS steps.
CASES: dict[str, list[dict[str, float]]] = {
    "pwm": [{"mode": 0}, {"mode": 1, "seed": 7}, {"mode": 2, "seed": 3, "hold": 0.02}],
    "road": [{"profile": 1}, {"profile": 2, "iso_seed": 3}, {"profile": 3}],
    "qov": [{"road_input": 1}, {"road_input": 1, "damper_model": 2, "damper_lag": 1,
                                "tyre_liftoff": 1, "fade": 0.25, "fade_time": 1.0}],
    "sensor": [{"filter": 1}, {"filter": 1, "adc": 1, "adc_bits": 12, "delay": 0.002,
                               "noise_std": 0.1, "scale": 1.03}],
    "observer": [{}],
    "fullcar": [{"road_input": 1}, {"road_input": 1, "damper_model": 2, "damper_lag": 1,
                                    "tyre_liftoff": 1},
                # elements of the FMI 3.0 array m_s: set as the array there
                {"road_input": 1, "m_s_fl": 2.4, "m_s_rr": 2.1}],
    "controller": [{"law": 1}, {"law": 3, "sample_time": 0.005}, {"law": 2}],
    "carobserver": [{}, {"input_hold": 0, "predict_substep": 0.0}],
}


def _in_ci() -> bool:
    return bool(os.environ.get("COSIM_CI"))


def _tool(name: str, package: str) -> str:
    found = shutil.which(name)
    if found:
        return found
    if _in_ci():
        pytest.fail(f"{name} is missing in CI: .ci/run must install the Debian package "
                    f"{package}")
    pytest.skip(f"{name} not installed (Debian package {package}; .ci/run installs it)")


def _both(tmp_path_factory: pytest.TempPathFactory, fmi: int) -> dict[str, Path]:
    """Every FMU of FMI version ``fmi`` built with linux64 and win64 binaries, the default
    design's gains."""
    _tool(MINGW, "gcc-mingw-w64-x86-64 (mingw-w64)")
    from cosim.design.cache import default_design

    return build_fmus(tmp_path_factory.mktemp(f"win64-fmi{fmi}"),
                      platforms=("linux64", "win64"),
                      observer_starts=default_design().fmu_parameters(), fmi=fmi)


@pytest.fixture(scope="module")
def both(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return _both(tmp_path_factory, 2)


@pytest.fixture(scope="module")
def both3(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The FMI 3.0 variants, as ``both``."""
    return _both(tmp_path_factory, 3)


#: The headers a host of each FMI version includes (from an FMU's sources/).
HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
           3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}


def _hosts(fmu: Path, dest: Path, windows: bool, fmi: int = 2) -> dict[str, Path]:
    with zipfile.ZipFile(fmu) as z:
        for name in HEADERS[fmi]:
            (dest / name).write_bytes(z.read(f"sources/{name}"))
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", f"-I{dest}"]
    flags += ["-DHOST_FMI3"] if fmi == 3 else []
    linux = dest / f"host{fmi}"
    subprocess.run(["gcc", *flags, "-o", str(linux), str(HOST_C), "-ldl", "-lm"], check=True)
    hosts = {"linux64": linux}
    if windows:
        win = dest / f"host{fmi}.exe"
        subprocess.run([MINGW, *flags, "-o", str(win), str(HOST_C)], check=True)
        hosts["win64"] = win
    return hosts


def _plan(fmus: dict[str, Path], libs: dict[str, Path], dest: Path, windows: bool) -> Path:
    """The plan of every case; ``libs`` maps a model to its extracted library."""
    lines = []
    for model in MODELS:
        md = read_model_description(str(fmus[model]))
        path = str(libs[model])
        if windows:
            path = "Z:" + path.replace("/", "\\")
        lines.append(f"fmu {path} {md.guid}")
        by_name = {v.name: v for v in md.modelVariables}
        elements = array_elements(md, fmus[model])
        for case in CASES[model]:
            for v, values, _ in parameter_sets(by_name, elements, case, lambda v, x, n: x):
                if v.shape:  # an FMI 3.0 array: one reference, every element
                    lines.append(f"array {v.valueReference} {' '.join(map(repr, values))}")
                    continue
                lines.append(f"{'int' if v.type in ('Integer', 'Int32') else 'real'} "
                             f"{v.valueReference} {values[0]!r}")
            for v in md.modelVariables:  # an FMI 3.0 array: all its elements
                if v.causality == "input":
                    off, amp, f = INPUTS[v.unit or "1"]
                    lines.append(f"in {v.valueReference} {off!r} {amp!r} {f!r} "
                                 f"{math.prod(v.shape or ())}")
            lines += [f"out {v.valueReference} {math.prod(v.shape or ())}"
                      for v in md.modelVariables
                      if v.causality == "output" and v.type in ("Real", "Float64")]
            lines.append(f"run {STEPS} {STEP!r}")
    plan = dest / ("plan-win64.txt" if windows else "plan-linux64.txt")
    plan.write_text("\n".join(lines) + "\n")
    return plan


def _extract(fmus: dict[str, Path], dest: Path, platform: str, fmi: int = 2) -> dict[str, Path]:
    suffix = {"linux64": ".so", "win64": ".dll"}[platform]
    out = {}
    for model, fmu in fmus.items():
        name = f"binaries/{binary_folder(platform, fmi)}/{IDENTIFIERS[model]}{suffix}"
        target = dest / f"{platform}-fmi{fmi}" / f"{IDENTIFIERS[model]}{suffix}"
        target.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(fmu) as z:
            target.write_bytes(z.read(name))
        out[model] = target
    return out


def _results(text: str) -> list[np.ndarray]:
    """One array (steps x outputs) per case of a host's output."""
    cases: list[list[list[float]]] = []
    rows: list[list[float]] = []
    for line in text.splitlines():
        if line.startswith("#"):
            continue
        rows.append([float(x) for x in line.split()])
        if len(rows) == STEPS:
            cases.append(rows)
            rows = []
    assert not rows
    return [np.array(c) for c in cases]


def _wine_env(prefix: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    # a private prefix, no debug chatter, and no Mono or Gecko installers to prompt for
    env.update(WINEPREFIX=str(prefix), WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=")
    return env


def _close(a: np.ndarray, b: np.ndarray) -> float:
    """The largest difference, relative to the size of the value where it is above 1."""
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


@pytest.mark.parametrize("fmi", [2, 3])
def test_win64_dlls_match_linux64_under_wine(fmi: int, tmp_path: Path,
                                             request: pytest.FixtureRequest) -> None:
    both = request.getfixturevalue("both" if fmi == 2 else "both3")
    wine = _tool("wine", "wine (with wine64)")
    hosts = _hosts(both["pwm"], tmp_path, windows=True, fmi=fmi)
    so = _extract(both, tmp_path, "linux64", fmi)
    dll = _extract(both, tmp_path, "win64", fmi)
    linux = subprocess.run([str(hosts["linux64"]), str(_plan(both, so, tmp_path, False))],
                           capture_output=True, text=True, timeout=120)
    assert linux.returncode == 0, linux.stderr
    win = subprocess.run([wine, str(hosts["win64"]), str(_plan(both, dll, tmp_path, True))],
                         capture_output=True, text=True, timeout=600,
                         env=_wine_env(tmp_path / "wineprefix"))
    assert win.returncode == 0, win.stderr[-3000:]
    ref, got = _results(linux.stdout), _results(win.stdout.replace("\r", ""))
    assert len(ref) == len(got) == sum(len(c) for c in CASES.values())
    worst = [_close(g, r) for g, r in zip(got, ref, strict=True)]
    assert max(worst) <= 1e-12, worst
    assert all(np.all(np.isfinite(r)) for r in ref)
    assert all(np.ptp(r) > 0 for r in ref[1:])  # every case but the first (a fixed duty) moves


def _declared3(fmu: Path) -> set[str]:
    """The functions the FMI 3.0 header of the FMU's sources/ declares for export."""
    text = zipfile.ZipFile(fmu).read("sources/fmi3Functions.h").decode()
    return set(re.findall(r"^FMI3_Export\s+\w+TYPE\s+(fmi3\w+);", text, re.M))


@pytest.mark.parametrize("fmi", [2, 3])
def test_win64_dll_imports_only_the_system_and_exports_only_its_fmi_functions(
        fmi: int, tmp_path: Path, request: pytest.FixtureRequest) -> None:
    """FMI 2.0: the 34 co-simulation functions. FMI 3.0: exactly the functions its header
    declares, none of the FMI 2.0 layer it compiles in, nothing of the model."""
    both = request.getfixturevalue("both" if fmi == 2 else "both3")
    objdump = _tool("x86_64-w64-mingw32-objdump", "binutils-mingw-w64-x86-64 (mingw-w64)")
    declared = _declared3(both["pwm"]) if fmi == 3 else None
    assert declared is None or len(declared) == 75
    for model, dll in _extract(both, tmp_path, "win64", fmi).items():
        text = subprocess.run([objdump, "-p", str(dll)], capture_output=True, text=True,
                              check=True).stdout
        imports = {line.split(":", 1)[1].strip().lower() for line in text.splitlines()
                   if "DLL Name:" in line}
        assert imports == {"kernel32.dll", "msvcrt.dll"}, (model, imports)
        exports = text.split("[Ordinal/Name Pointer] Table", 1)[1].split("\n\n", 1)[0]
        names = [line.split()[-1] for line in exports.splitlines() if line.strip()]
        if declared is None:
            assert len(names) == 34 and all(n.startswith("fmi2") for n in names), (model, names)
        else:
            assert len(names) == len(declared) and set(names) == declared, (model, names)


def test_missing_cross_compiler_fails_in_one_line_and_linux64_completes(
        fmus: dict[str, Path], tmp_path: Path) -> None:
    out = shutil.copytree(fmus["pwm"].parent, tmp_path / "fmus")
    for fmu in out.glob("*.fmu"):
        fmu.unlink()
    env = {**os.environ, "CC_WIN64": "no-such-mingw-gcc"}
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "build", "--out", str(out),
                           "--platform", "linux64,win64"], capture_output=True, text=True,
                          env=env, timeout=600)
    from cosim.errors import EXIT_FMU

    assert proc.returncode == EXIT_FMU, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "no-such-mingw-gcc" in lines[0] and "mingw-w64" in lines[0], lines[0]
    assert "linux64 only" in lines[0]
    for model in MODELS:
        names = zipfile.ZipFile(out / f"{IDENTIFIERS[model]}.fmu").namelist()
        assert f"binaries/linux64/{IDENTIFIERS[model]}.so" in names
        assert not any(n.startswith("binaries/win64/") for n in names)


def test_unknown_platform_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    from cosim.cli import main
    from cosim.errors import EXIT_USAGE

    assert main(["build", "--platform", "linux64,amiga"]) == EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert err == ("cosim: error: --platform: unknown platform 'amiga'; known: linux64, "
                   "win64")


def test_cmakelists_of_every_fmu_builds_a_working_binary(
        fmus: dict[str, Path], tmp_path: Path) -> None:
    """CMake builds each FMU's sources/ as shipped; the library runs every case of the plan as
    the package's own binary does."""
    cmake = _tool("cmake", "cmake")
    top = tmp_path / "all"
    top.mkdir()
    subdirs = []
    for model, fmu in fmus.items():
        with zipfile.ZipFile(fmu) as z:
            z.extractall(tmp_path / model)
        assert (tmp_path / model / "sources" / "CMakeLists.txt").is_file()
        subdirs.append(f"add_subdirectory({tmp_path / model / 'sources'} {model})")
    # one configure for the five (each sources/ is a project of its own)
    (top / "CMakeLists.txt").write_text("cmake_minimum_required(VERSION 3.13)\n"
                                        "project(all C)\n" + "\n".join(subdirs) + "\n")
    build = tmp_path / "build"
    for cmd in ([cmake, "-S", str(top), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release"],
                [cmake, "--build", str(build), "--parallel", "2"]):
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
        assert "warning" not in proc.stdout.lower() + proc.stderr.lower(), proc.stdout
    built = {m: build / "binaries" / "linux64" / f"{IDENTIFIERS[m]}.so" for m in MODELS}
    assert all(p.is_file() for p in built.values()), list((build / "binaries").rglob("*"))
    shipped = _extract(fmus, tmp_path, "linux64")
    host = _hosts(fmus["pwm"], tmp_path, windows=False)["linux64"]
    outputs = []
    for libs in (shipped, built):
        proc = subprocess.run([str(host), str(_plan(fmus, libs, tmp_path, False))],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        outputs.append(_results(proc.stdout))
    assert max(_close(b, a) for a, b in zip(*outputs, strict=True)) <= 1e-12


def test_a_container_of_win64_fmus_is_a_win64_fmu_too(both: dict[str, Path],
                                                      tmp_path: Path) -> None:
    """export-container over FMUs with both binaries: the container holds both (the toolbox
    ships its runtime for each platform)."""
    from cosim.experiments.container import export_container
    from cosim.experiments.scenario import load_scenario

    out = export_container(load_scenario("test2", {"scenario.duration": 2.0}),
                           tmp_path / "Loop.fmu", fmus=both)
    names = zipfile.ZipFile(out).namelist()
    assert {"binaries/linux64/Loop.so", "binaries/win64/Loop.dll"} <= set(names)
    embedded = [n for n in names if n.startswith("resources/") and n.endswith(".dll")]
    assert len(embedded) == 4, embedded  # road, PWM, plant and observer, each with its DLL


def test_missing_host_compiler_names_the_compiler_not_the_platform_option(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    from cosim.cli import main
    from cosim.errors import EXIT_FMU

    monkeypatch.setenv("CC", "no-such-gcc")
    assert main(["build", "--out", str(tmp_path / "fmus")]) == EXIT_FMU
    err = capsys.readouterr().err.strip()
    assert err.startswith("cosim: error: linux64 binaries need 'no-such-gcc', which is not "
                          "installed"), err
    assert "--platform" not in err and not (tmp_path / "fmus").exists()
