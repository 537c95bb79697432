"""cosim closedloop: each law on the true and the estimated force, fixed duties beside them."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.closedloop.report import COLUMNS, verdicts
from cosim.closedloop.run import run_scenario
from cosim.experiments.experiment import scenario_design
from cosim.experiments.scenario import SCENARIO_DIR, load_scenario


def _short(tmp_path: Path, name: str, duration: float = 2.0) -> Path:
    text = (SCENARIO_DIR / f"{name}.toml").read_text(encoding="utf-8")
    path = tmp_path / f"{name}_short.toml"
    path.write_text(text.replace("duration = 20.0", f"duration = {duration}"), encoding="utf-8")
    return path


def test_every_law_with_both_forces_and_the_fixed_duties(fmus: dict[str, Path],
                                                        tmp_path: Path) -> None:
    sc = load_scenario(_short(tmp_path, "loop_rig_rough"))
    runs = run_scenario(sc, scenario_design(sc), fmus)
    rows = [r.row for r in runs]
    assert [(r.controller, r.force_source) for r in rows] == [
        ("skyhook", "true"), ("skyhook", "estimated"), ("groundhook", "true"),
        ("groundhook", "estimated"), ("tracking", "true"), ("tracking", "estimated"),
        ("fixed 0", "passive"), ("fixed 0.35", "passive"), ("fixed 1", "passive")]
    assert all(r.stable for r in rows)
    assert [r.mean_duty for r in rows[-3:]] == pytest.approx([0.0, 0.35, 1.0], abs=1e-12)
    # the force fed back is what a law's two runs differ by
    sky_true, sky_est = rows[0], rows[1]
    assert sky_true.rms_acc_s != sky_est.rms_acc_s
    assert 0.0 < sky_est.esr < 0.5
    # the observer on its own clock at 5 ms: held between its samples
    f_hat = runs[1].result["observer.F_D_hat"]
    assert (f_hat[1:5] == f_hat[0]).all()
    v = verdicts(rows)
    assert [x["law"] for x in v] == ["skyhook", "groundhook", "tracking"]


def test_command_writes_the_table_and_figures(fmus: dict[str, Path], tmp_path: Path) -> None:
    path = _short(tmp_path, "loop_bumps", 3.0)
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "closedloop", str(path), "--out",
                          str(out)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    with (out / "closedloop.csv").open() as fh:
        table = list(csv.reader(fh))
    assert tuple(table[0]) == COLUMNS
    assert table[0][:7] == ["scenario", "controller", "force_source", "rms_acc_s",
                            "rms_tyre_load", "rms_z_def", "esr"]
    assert {r[2] for r in table[1:]} == {"true", "estimated", "passive"}
    assert "## Targets" in (out / "closedloop.md").read_text()
    stem = path.stem
    assert (out / f"{stem}_acc_psd.png").stat().st_size > 10_000
    assert (out / f"{stem}_tyre_load_psd.png").stat().st_size > 10_000


@pytest.mark.parametrize(("scenario", "message"), [
    ("car_rough", "four-corner scenario has no quarter-car observer"),
    ("test2", "no [controller] section"),
])
def test_scenarios_that_cannot_close_the_loop_are_one_line(scenario: str, message: str
                                                           ) -> None:
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "closedloop", scenario,
                          "--no-figures", "--out", "/dev/null/x"], capture_output=True,
                         text=True, timeout=300)
    assert res.returncode != 0
    assert "Traceback" not in res.stderr and res.stderr.count("\n") == 1, res.stderr
    assert message in res.stderr
