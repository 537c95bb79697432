"""The experiments end to end: cosim run, cosim table2, cosim build, through the CLI."""

import csv
import math
import subprocess
import sys
from pathlib import Path

from cosim.errors import EXIT_BAD_INPUT
from cosim.master.results import read_csv


def _cosim(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True,
                          text=True, timeout=600, cwd=cwd)


def test_table2_end_to_end(tmp_path: Path) -> None:
    res = _cosim("table2", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    assert "| 1 |" in res.stdout and "| 6 |" in res.stdout
    with (tmp_path / "table2.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["test"]) for r in rows] == [1, 2, 3, 4, 5, 6]
    for r in rows:
        for key in ("esr_default", "esr_continuous", "esr_paper_design"):
            v = float(r[key])
            assert math.isfinite(v) and 0.0 <= v < 1.0, (r["test"], key, v)
    # the README's claim: the default design at or below the paper's simulation column
    for r in rows:
        assert float(r["esr_default"]) <= float(r["esr_paper"]), r["test"]
        assert float(r["nrmse_default"]) <= float(r["nrmse_paper"]), r["test"]
    md = (tmp_path / "table2.md").read_text()
    assert "ESR paper" in md and "0.0622" in md
    for k in range(1, 7):
        assert (tmp_path / f"test{k}_force.png").stat().st_size > 10_000
        assert (tmp_path / f"test{k}_accelerations.png").exists()


def test_run_writes_csv_and_figures(tmp_path: Path) -> None:
    res = _cosim("run", "test4", "--out", str(tmp_path), "--algorithm", "jacobi")
    assert res.returncode == 0, res.stderr
    assert "ESR" in res.stdout and "NRMSE" in res.stdout
    data = read_csv(tmp_path / "test4.csv")
    assert len(data) == 20001 and "observer.F_D_hat" in data.dtype.names
    assert (tmp_path / "test4_force.png").exists()
    assert (tmp_path / "test4_accelerations.png").exists()


def test_run_format_npz_holds_the_run_values(tmp_path: Path) -> None:
    """--format npz: one float64 array per result column, the run's values to the bit (the
    same run in process, with the same design record), and no CSV."""
    import numpy as np

    from cosim.experiments.experiment import run_experiment, scenario_design
    from cosim.experiments.scenario import load_scenario

    sc = load_scenario("test4")
    design = scenario_design(sc)
    record = tmp_path / "design.json"
    design.to_json(record)
    res = _cosim("run", "test4", "--out", str(tmp_path), "--no-figures", "--format", "npz",
                 "--design", str(record))
    assert res.returncode == 0, res.stderr
    assert "test4.npz" in res.stdout and not (tmp_path / "test4.csv").exists()
    data = run_experiment(sc, design=design).result.data
    arrays = np.load(tmp_path / "test4.npz")
    assert list(arrays.files) == list(data.dtype.names)
    for name in data.dtype.names:
        assert arrays[name].dtype == np.float64
        np.testing.assert_array_equal(arrays[name], data[name])


def test_build_from_a_design_record(tmp_path: Path) -> None:
    design = tmp_path / "d.json"
    assert _cosim("design", "--time", "continuous", "--alpha", "20", "--json",
                  str(design)).returncode == 0
    res = _cosim("build", "--design", str(design), "--out", str(tmp_path / "fmus"))
    assert res.returncode == 0, res.stderr
    for ident in ("HinfObserver", "QoVPlant", "RoadProfile", "PwmSignal"):
        assert (tmp_path / "fmus" / f"{ident}.fmu").exists()
    bad = _cosim("build", "--design", str(tmp_path / "none.json"))
    assert bad.returncode == EXIT_BAD_INPUT and "cannot read design record" in bad.stderr
