"""The cosim command line: exit codes, one-line errors, no tracebacks."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.errors import EXIT_BAD_INPUT, EXIT_DESIGN, EXIT_USAGE
from cosim.vehicle.params import DEFAULT_PARAMS_FILE


def _cosim(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True,
                          text=True, timeout=120)


# cosim 0.1's continuous design of LMI (19): the paper's model, no channel for the damper
CONTINUOUS = ("--time", "continuous", "--no-bias-states", "--model-error-weight", "0")


def test_design_prints_verified_paper_alpha(tmp_path: Path) -> None:
    out = tmp_path / "d.json"
    res = _cosim("design", *CONTINUOUS, "--alpha", "10", "--json", str(out))
    assert res.returncode == 0, res.stderr
    text = res.stdout
    assert "PASSED" in text and "gamma" in text and "Poles of A - L C" in text
    assert "alpha         10" in text
    record = json.loads(out.read_text())
    assert record["settings"]["alpha"] == 10.0 and len(record["L"]) == 5


def test_refused_design_exits_4_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", *CONTINUOUS, "--alpha", "500", "--radius", "1000"]) == EXIT_DESIGN
    err = capsys.readouterr().err
    assert err.startswith("cosim: error: LMI infeasible") and err.count("\n") == 1


def test_malformed_parameter_file_through_the_cli(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(DEFAULT_PARAMS_FILE.read_text().replace('unit = "kg"', 'unit = "g"', 1))
    res = _cosim("design", "--params", str(bad))
    assert res.returncode == EXIT_BAD_INPUT
    assert "Traceback" not in res.stderr
    assert str(bad) in res.stderr and "vehicle.m_s" in res.stderr and "unit" in res.stderr
    assert res.stderr.count("\n") == 1


def test_missing_file_and_bad_option() -> None:
    res = _cosim("design", "--params", "/nonexistent/p.toml")
    assert res.returncode == EXIT_BAD_INPUT and "not found" in res.stderr
    assert "Traceback" not in res.stderr
    res = _cosim("design", "--formulation", "lumped")
    assert res.returncode == EXIT_USAGE and "invalid choice" in res.stderr


def test_help_explains_every_option() -> None:
    res = _cosim("--help")
    assert res.returncode == 0 and "design" in res.stdout
    res = _cosim("design", "--help")
    assert res.returncode == 0
    for opt in ("--params", "--alpha", "--radius", "--formulation", "--performance", "--json"):
        assert opt in res.stdout


def test_default_design_is_discrete_at_the_step(tmp_path: Path) -> None:
    out = tmp_path / "d.json"
    res = _cosim("design", "--json", str(out))
    assert res.returncode == 0, res.stderr
    assert "discrete, a posteriori at 1 ms   method h2" in res.stdout
    assert "scheduled on the duty: 5 points" in res.stdout
    assert "PASSED" in res.stdout and "bus " in res.stdout  # the offset states' gains
    record = json.loads(out.read_text())
    assert record["settings"]["time"] == "discrete" and record["settings"]["sample_time"] == 0.001
    assert len(record["L"]) == 7  # eq (7)'s five states and two sensor offsets
    five = _cosim("design", "--sample-time", "0.005", "--damper-lag", "field",
                  "--filter-cutoff", "200")
    assert five.returncode == 0 and "a posteriori at 5 ms" in five.stdout
    assert "anti-alias filter 200 Hz" in five.stdout


def test_car_weights_apply_to_the_full_vehicle_observer_only(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", "--car-road-weight", "1e-3"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert "--car-road-weight applies to the full-vehicle observer: add --car" in err
