"""One interface: --fmu-dir and --params mean the same on every command, the exit codes are
distinct and documented, the public API runs the example script of examples/."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.cli import _parser, main
from cosim.cli.options import FMI_HELP, FMU_DIR_HELP, NO_FIGURES_HELP
from cosim.errors import (
    EXIT_BAD_INPUT,
    EXIT_CODES,
    EXIT_DESIGN,
    EXIT_FMU,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
)
from cosim.vehicle.params import DEFAULT_PARAMS_FILE

ROOT = Path(__file__).resolve().parents[1]
#: Every command that runs or packs FMUs, and every one whose parameter set matters.
USES_FMUS = {"run", "table2", "export-ssp", "export-container", "replay", "hil",
             "rig-emulator", "sweep", "robustness", "fullcar"}
DRAWS = {"run", "table2", "replay", "sweep", "robustness", "closedloop", "fullcar"}
#: Every command that runs or exports a set of FMUs of either FMI version (`build --fmi`
#: takes a list of versions to build instead).
TAKES_FMI = {"run", "export-ssp", "export-container"}
USES_PARAMS = {"design", "build", "run", "table2", "export-ssp", "export-container", "replay",
               "hil", "rig-emulator"}


def _commands() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def test_fmu_dir_and_params_on_every_command_that_needs_them() -> None:
    commands = _commands()
    for name, parser in commands.items():
        options = {o: a for a in parser._actions for o in a.option_strings}
        if name in USES_FMUS:
            assert "--fmu-dir" in options, name
            assert options["--fmu-dir"].help == FMU_DIR_HELP, name  # one meaning
        if name in TAKES_FMI:
            assert options["--fmi"].help == FMI_HELP, name
            assert parser.parse_args(_required(parser)).fmi == "2", name
        elif name != "build":
            assert "--fmi" not in options, name
        if name in USES_PARAMS:
            assert "--params" in options, name
            assert "Table 1 parameter file" in options["--params"].help, name
        if name in DRAWS:
            assert options["--no-figures"].help == NO_FIGURES_HELP, name
            assert parser.parse_args([*_required(parser), "--no-figures"]).figures is False
        else:
            assert "--no-figures" not in options, name
    assert USES_FMUS <= set(commands) and USES_PARAMS <= set(commands)
    assert DRAWS <= set(commands)


def _required(parser: argparse.ArgumentParser) -> list[str]:
    """Placeholder values of a command's positional arguments."""
    return ["x" for a in parser._actions if not a.option_strings and a.required]


def test_help_counts_what_there_is(capsys: pytest.CaptureFixture[str]) -> None:
    from cosim.fmu import MODELS

    outs = {}
    for argv in (["--help"], ["table2", "--help"]):
        with pytest.raises(SystemExit):
            main(argv)
        outs[argv[0]] = out = " ".join(capsys.readouterr().out.split())
        assert "two designs" not in out and "three designs" in out, argv
    words = {8: "eight", 9: "nine"}
    assert f"build the {words[len(MODELS)]} FMI 2.0" in outs["--help"]


def test_fmu_dir_uses_the_folder_as_is_and_names_a_missing_fmu(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    for argv in (["run", "test2"], ["table2"], ["export-ssp", "test2", str(tmp_path / "x.ssp")],
                 ["replay", "example_recording"], ["rig-emulator", "test2"]):
        assert main([*argv, "--fmu-dir", str(empty), "--out", str(tmp_path / "o")]
                    if argv[0] in ("run", "table2", "replay") else
                    [*argv, "--fmu-dir", str(empty)]) == EXIT_BAD_INPUT, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith("cosim: error: --fmu-dir: ") and "not found" in err, (argv, err)
        assert f"cosim build --out {empty}" in err and "\n" not in err, err
    assert not list(empty.iterdir())  # nothing built into it


def test_params_is_the_scenarios_parameter_file(tmp_path: Path, fmus: dict[str, Path],
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """export-ssp --params: the plant's and the observer's Table 1 values come from it."""
    text = DEFAULT_PARAMS_FILE.read_text()
    m_s = re.search(r"^m_s\s*=\s*\{\s*value\s*=\s*([0-9.]+)", text, re.M)
    assert m_s, "the shipped Table 1 file has m_s = { value = ... }"
    heavier = float(m_s.group(1)) * 1.1
    pfile = tmp_path / "heavier.toml"
    pfile.write_text(text.replace(m_s.group(0), m_s.group(0).replace(m_s.group(1),
                                                                     repr(heavier)), 1))
    ssps = {}
    for tag, extra in (("shipped", []), ("heavier", ["--params", str(pfile)])):
        ssps[tag] = tmp_path / f"{tag}.ssp"
        assert main(["export-ssp", "test2", str(ssps[tag]), "--fmu-dir",
                     str(fmus["pwm"].parent), *extra]) == 0
    capsys.readouterr()
    ssd = {t: zipfile.ZipFile(p).read("SystemStructure.ssd").decode() for t, p in ssps.items()}
    assert f'value="{heavier!r}"' in ssd["heavier"] and f'"{heavier!r}"' not in ssd["shipped"]
    assert main(["export-ssp", "test2", str(tmp_path / "y.ssp"), "--params",
                 str(tmp_path / "none.toml")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "none.toml" in err and "not found" in err and err.count("\n") == 1


def test_each_kind_of_error_has_its_exit_code(tmp_path: Path, fmus: dict[str, Path],
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert len(set(EXIT_CODES)) == len(EXIT_CODES) == 6
    with pytest.raises(SystemExit) as usage:  # argparse's own: an unknown option
        main(["run", "test2", "--no-such-option"])
    assert usage.value.code == EXIT_USAGE
    assert main(["sweep", "x.toml", "--workers", "0"]) == EXIT_USAGE  # a bad option value
    assert main(["run", str(tmp_path / "none.toml")]) == EXIT_BAD_INPUT
    assert main(["design", "--time", "continuous", "--alpha", "500",
                 "--radius", "1000"]) == EXIT_DESIGN
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "HinfObserver.fmu").write_bytes(fmus["observer"].read_bytes()[:4000])
    assert main(["replay", "example_recording", "--fmu-dir", str(broken), "--out",
                 str(tmp_path / "r")]) == EXIT_FMU
    errs = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
    assert "cannot read the observer FMU" in errs[-1], errs
    assert EXIT_INTERRUPTED == 130  # tests/test_interrupts.py sends the signals


def test_help_and_the_docs_list_the_same_exit_codes() -> None:
    helptext = subprocess.run([sys.executable, "-m", "cosim.cli", "--help"],
                              capture_output=True, text=True, timeout=60).stdout
    page = (ROOT / "docs" / "errors.md").read_text()
    for code in EXIT_CODES:
        assert f"{code} " in helptext.split("exit codes:", 1)[1], code
        assert re.search(rf"^\| {code} \|", page, re.M), code


def test_the_example_script_runs_from_another_folder(tmp_path: Path) -> None:
    """examples/design_build_run.py: design, build, run, metrics and a figure, via `cosim`."""
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "design_build_run.py"),
                           "test2", "--duration", "2", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    esr = re.search(r"ESR ([0-9.]+), NRMSE", proc.stdout)
    again = re.search(r"recomputed from the CSV columns: ([0-9.]+)", proc.stdout)
    assert esr and again and esr.group(1) == again.group(1), proc.stdout
    assert 0 < float(esr.group(1)) < 0.1, proc.stdout  # the observer tracks the force
    assert (tmp_path / "test2_force.png").stat().st_size > 10_000


def test_importing_cosim_keeps_matplotlib_and_its_backend_alone() -> None:
    code = ("import sys, cosim, cosim.cli, cosim.experiments.plots; "
            "assert 'matplotlib' not in sys.modules, 'imported'; "
            "import matplotlib; b = matplotlib.get_backend(); "
            "import cosim.sweep.plots, cosim.robustness.report; "
            "assert matplotlib.get_backend() == b == 'svg', b; print('ok')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, env={"MPLBACKEND": "svg", "PATH": "/usr/bin"})
    assert proc.stdout.strip() == "ok", proc.stderr


def test_a_command_line_loads_only_its_own_command() -> None:
    """`cosim run ...` builds the parser of run alone: the other commands' modules (the HIL
    bridge's sockets, the identification) are not imported into its process; `cosim --help`
    and a misspelt command still see them all."""
    code = ("import sys, argparse; from cosim.cli import _parser; "
            "p = _parser('run'); "
            "sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction)); "
            "print(sorted(sub.choices), "
            "[m for m in ('cosim.cli.hil', 'cosim.hil.bridge', 'cosim.cli.identify') "
            "if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "['run'] []"
    assert len(_commands()) == 14
    bad = subprocess.run([sys.executable, "-m", "cosim.cli", "rnu"], capture_output=True,
                         text=True)
    assert bad.returncode == EXIT_USAGE and "'fullcar'" in bad.stderr


def test_a_command_runs_openblas_on_one_thread_unless_told_otherwise() -> None:
    """The console script and ``python -m cosim.cli`` start OpenBLAS with one thread (its
    pool only spins on these small matrices); a user's OPENBLAS_NUM_THREADS is kept, and
    importing the package changes nothing."""
    import os

    code = ("import os, runpy, sys; sys.argv = ['cosim', '--version']; "
            "before = os.environ.get('OPENBLAS_NUM_THREADS'); import cosim.cli.__main__; "
            "print(before, os.environ.get('OPENBLAS_NUM_THREADS'), end=' '); "
            "runpy.run_module('cosim.cli', run_name='__main__')")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env).stdout
    assert out.startswith("None None ") and "cosim " in out  # imported: untouched
    probe = ("import os, sys; from cosim.cli import single_threaded_blas; "
             "single_threaded_blas(); import numpy; print(os.environ['OPENBLAS_NUM_THREADS'])")
    assert subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          env=env, check=True).stdout.strip() == "1"
    assert subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          env={**env, "OPENBLAS_NUM_THREADS": "2"},
                          check=True).stdout.strip() == "2"
