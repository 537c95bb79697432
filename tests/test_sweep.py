"""Sweeps: spec validation, identical rows on every executor, failed rows, interruption, resume."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
from pathlib import Path
from typing import Any

import pytest
from matplotlib.figure import Figure

import cosim
from cosim.cli import main
from cosim.errors import EXIT_BAD_INPUT
from cosim.sweep import executors as sweep_exec
from cosim.sweep import run_sweep
from cosim.sweep.plots import esr_figure, heatmap
from cosim.sweep.spec import SweepSpecError, expand, load_spec
from sweep_specs import forty_rows, start_sweep

# test2 (ISO road) and test4 (bumps, random PWM) shortened to 3 s. One injected failure,
# alpha > radius (infeasible); an implausible value (tau < 0) would refuse the whole spec.
SMALL = """
[sweep]
description = "test sweep"
scenarios = ["test2", "test4"]
duration = 3.0

[set]
"design.time" = "continuous"  # alpha = 1000 is infeasible with the disk of radius 300
"design.bias_states" = false  # cosim 0.1's continuous design: no offsets,
"design.model_error_weight" = 0.0  # no model-error channel

[grid]
"plant.tau" = [0.04, 0.06, 0.08]
design.alpha = [10.0, 1000.0]

[random]
samples = 2
seed = 7
"plant.noise_seed" = { integers = [0, 1000000] }
"""

# 40 quick rows of test2 for the interruption tests, the road seeds drawn too.
LONG = forty_rows(3.0, '"road.iso_seed" = { integers = [0, 1000] }')


def _spec(tmp: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp / name
    path.write_text(text)
    return path


def _strip(rows: list[dict[str, Any]]) -> list[str]:
    """Rows without the fields that legitimately vary (wall time, worker), as exact text."""
    return [repr({k: v for k, v in r.items() if k not in ("wall_time_s", "worker")})
            for r in rows]


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory, fmus: dict[str, Path]) -> Any:
    tmp = tmp_path_factory.mktemp("sweep")
    spec = load_spec(_spec(tmp, SMALL))
    return spec, run_sweep(spec, tmp / "serial", workers=1, fmus=fmus, progress=False)


# --------------------------------------------------------------------------- spec


@pytest.mark.parametrize(("text", "needle"), [
    ('[sweep]\nscenarios = ["test2"]\n[grid]\n"plant.tauu" = [1.0]', "field grid.plant.tauu"),
    ('[sweep]\nscenarios = ["test4"]\n[grid]\n"road.iso_seed" = [1]', "scenario test4"),
    ('[sweep]\nscenarios = ["test2"]\n[grid]\n"design.formulation" = ["lumped"]',
     "field grid.design.formulation"),
    ('[sweep]\nscenarios = ["test2"]\n[random]\nsamples = 2\nseed = 1\n'
     '"plant.noise_seed" = { uniform = [0, 5] }', "field random.plant.noise_seed"),
    ('[sweep]\nscenarios = ["test2"]\nduration = 0.5', "field sweep.duration"),
    ('[sweep]\nscenarios = ["test9"]', "scenario file not found"),
    ('[sweep]\nscenarios = ["test2"]\n[grid]\n"plant.tau" = { start = 1, stop = 2 }',
     "field grid.plant.tau"),
    ('[sweep]\nscenarios = ["test2"]\n[set]\n"plant.tau" = 0.05\n[grid]\n"plant.tau" = [0.04]',
     "field grid.plant.tau"),
    ("[sweep\n", "not valid TOML"),
])
def test_spec_errors_name_file_and_field(tmp_path: Path, text: str, needle: str) -> None:
    path = _spec(tmp_path, text, "bad.toml")
    with pytest.raises(Exception) as info:
        load_spec(path)
    msg = str(info.value)
    assert needle in msg and "\n" not in msg
    if "scenario file" not in needle:
        assert isinstance(info.value, SweepSpecError) and str(path) in msg


def test_cli_reports_a_bad_spec_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture
                                            ) -> None:
    path = _spec(tmp_path, '[sweep]\nscenarios = ["test2"]\n[grid]\n"model.mass" = [1.0]')
    assert main(["sweep", str(path)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert err.startswith("cosim: error:") and "model.mass" in err and "\n" not in err


def test_expansion_is_a_function_of_the_spec(tmp_path: Path) -> None:
    spec = load_spec(_spec(tmp_path, SMALL))
    tasks = expand(spec)
    assert len(tasks) == spec.n_rows == 2 * 3 * 2 * 2
    assert [t.row for t in tasks] == list(range(24))
    assert expand(load_spec(_spec(tmp_path, SMALL))) == tasks
    # a draw depends on (seed, draw index, name) only: adding a parameter changes no draw,
    # and draw k is the same at every grid point and in every scenario
    more = expand(load_spec(_spec(tmp_path, SMALL + '"observer.xhat0_F_ER" = '
                                  "{ uniform = [0.0, 4.0] }\n", "more.toml")))
    assert [t.values["plant.noise_seed"] for t in more] == \
        [t.values["plant.noise_seed"] for t in tasks]
    seeds = {(t.sample, t.values["plant.noise_seed"]) for t in tasks}
    assert len(seeds) == 2
    assert len({t.key for t in tasks}) == len(tasks)
    log = load_spec(_spec(tmp_path, '[sweep]\nscenarios = ["test2"]\n[grid]\n'
                          'design.alpha = { start = 1, stop = 100, num = 3, log = true }'))
    assert log.grid[0].values == pytest.approx((1.0, 10.0, 100.0))


# --------------------------------------------------------------------------- executors


def test_serial_sweep_records_failures_and_goes_on(small: Any) -> None:
    _, res = small
    rows = res.rows
    assert len(rows) == 24 and res.computed == 24 and res.skipped == 0
    by_status = {s: [r for r in rows if r["status"] == s] for s in ("ok", "failed")}
    assert len(by_status["ok"]) == 12
    for r in by_status["ok"]:
        assert r["plant.tau"] > 0 and r["design.alpha"] == 10.0 and 0 < r["esr"] < 1
        assert r["error"] == "" and r["wall_time_s"] > 0
    for r in by_status["failed"]:
        assert r["error"] and r["esr"] != r["esr"]  # NaN
        assert r["design.alpha"] == 1000.0 and "alpha" in r["error"]
    out = res.out_dir
    assert (out / "sweep.parquet").exists() and (out / "sweep.md").exists()
    assert json.loads((out / "sweep.json").read_text())["cosim"] == cosim.__version__
    assert isinstance(esr_figure(res.spec, rows, res.spec.axes[0]), Figure)
    assert isinstance(heatmap(res.spec, rows), Figure)
    assert (out / "sweep_esr_heatmap.png").stat().st_size > 5_000
    assert (out / "sweep_esr_vs_plant_tau.png").exists()
    with (out / "sweep.csv").open() as fh:
        assert [int(r["row"]) for r in csv.DictReader(fh)] == list(range(24))


def test_same_rows_with_two_local_workers(small: Any, tmp_path: Path,
                                          fmus: dict[str, Path]) -> None:
    spec, ref = small
    res = run_sweep(spec, tmp_path, workers=2, fmus=fmus, progress=False, plots=False)
    assert res.executor == "local pool, 2 workers"
    assert len({r["worker"] for r in res.rows}) == 2
    assert _strip(res.rows) == _strip(ref.rows)


def test_same_rows_on_a_dask_local_cluster(small: Any, tmp_path: Path,
                                           fmus: dict[str, Path]) -> None:
    distributed = pytest.importorskip("distributed")
    spec, ref = small
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        res = run_sweep(spec, tmp_path, scheduler=address, fmus=fmus, progress=False,
                        plots=False)
    assert len({r["worker"] for r in res.rows}) == 2
    assert _strip(res.rows) == _strip(ref.rows)


def test_a_killed_worker_loses_nothing(tmp_path: Path, fmus: dict[str, Path],
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Row 3 kills its worker once (then runs), row 5 always: the pool is restarted."""
    if sweep_exec.START_METHOD != "fork":
        pytest.skip("the patched runner reaches the workers only when they are forked")
    marker = tmp_path / "killed-once"
    real_run = sweep_exec.RowRunner.run

    def run(self: sweep_exec.RowRunner, task: Any) -> Any:
        if task.row == 5 or (task.row == 3 and not marker.exists()):
            marker.touch()
            os.kill(os.getpid(), signal.SIGKILL)
        return real_run(self, task)

    monkeypatch.setattr(sweep_exec.RowRunner, "run", run)  # inherited by the forked workers
    spec = load_spec(_spec(tmp_path, LONG.replace("samples = 40", "samples = 8")))
    res = run_sweep(spec, tmp_path / "out", workers=2, fmus=fmus, progress=False, plots=False)
    status = {r["row"]: r["status"] for r in res.rows}
    assert len(status) == 8 and status[3] == "ok"
    assert status[5] == "failed" and "worker process died" in res.rows[5]["error"]
    assert sum(s == "ok" for s in status.values()) == 7


# --------------------------------------------------------------------------- interruption


def test_interrupt_then_resume(tmp_path: Path, fmus: dict[str, Path],
                               monkeypatch: pytest.MonkeyPatch) -> None:
    spec = load_spec(_spec(tmp_path, LONG))
    reference = run_sweep(spec, tmp_path / "ref", workers=1, fmus=fmus, progress=False,
                          plots=False)
    real_serial = sweep_exec.serial

    def interrupted(tasks: Any, fmus_: Any) -> Any:
        for k, outcome in enumerate(real_serial(tasks, fmus_)):
            if k == 5:
                raise KeyboardInterrupt
            yield outcome

    monkeypatch.setattr("cosim.sweep.run.serial", interrupted)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, workers=1, fmus=fmus, progress=False, plots=False)
    with (out / "sweep.csv").open("a") as fh:
        fh.write("7,test2,7,12")  # a line cut short by a killed process
    monkeypatch.setattr("cosim.sweep.run.serial", real_serial)
    with pytest.raises(Exception, match="--resume"):
        run_sweep(spec, out, workers=1, fmus=fmus, progress=False)
    res = run_sweep(spec, out, workers=1, fmus=fmus, progress=False, plots=False, resume=True)
    assert (res.skipped, res.computed) == (5, 35)
    assert _strip(res.rows) == _strip(reference.rows)
    again = run_sweep(spec, out, workers=2, fmus=fmus, progress=False, plots=False, resume=True)
    assert (again.skipped, again.computed) == (40, 0)


def test_ctrl_c_in_the_cli_keeps_finished_rows(tmp_path: Path, fmus: dict[str, Path]) -> None:
    spec_path = _spec(tmp_path, LONG.replace("duration = 3.0", "duration = 6.0"))
    out = tmp_path / "out"
    # sweep --fmu-dir uses the FMUs there as they are (a copy of the session's)
    fmu_dir = shutil.copytree(fmus["qov"].parent, tmp_path / "fmus")
    proc = start_sweep(spec_path, out, fmu_dir)
    csv_path = out / "sweep.csv"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "--resume" in err
    with csv_path.open() as fh:
        finished = list(csv.DictReader(fh))
    assert 2 <= len(finished) < 40
    res = run_sweep(load_spec(spec_path), out, workers=2, fmus=fmus, progress=False,
                    plots=False, resume=True)
    assert res.skipped == len(finished) and res.computed == 40 - len(finished)
    assert [r["row"] for r in res.rows] == list(range(40))
    assert all(r["status"] == "ok" for r in res.rows)


def test_a_sweep_over_a_boolean_setting_writes_every_file_and_resumes(
        tmp_path: Path, fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    """A grid over design.bias_states crashed at the end with KeyError: 'bool' in
    write_parquet (sweep.md, sweep.json, the parquet file and the figures never written), and
    --resume the same way."""
    spec = _spec(tmp_path, '[sweep]\nscenarios = ["test2"]\nduration = 1.5\n[set]\n'
                 '"design.time" = "continuous"\n"design.model_error_weight" = 0.0\n[grid]\n'
                 '"design.bias_states" = [true, false]\n')
    out = tmp_path / "out"
    base = ["sweep", str(spec), "--out", str(out), "--fmu-dir", str(fmus["observer"].parent),
            "--no-figures"]
    assert main(base) == 0, capsys.readouterr().err
    names = {p.name for p in out.iterdir()}
    assert {"sweep.csv", "sweep.md", "sweep.json"} <= names
    try:
        import pyarrow.parquet as pq
    except ImportError:
        pq = None
    if pq is not None:
        table = pq.read_table(out / "sweep.parquet")
        column = table.column("design.bias_states").to_pylist()
        assert sorted(column) == [False, True]
    capsys.readouterr()
    assert main([*base, "--resume"]) == 0, capsys.readouterr().err


@pytest.mark.parametrize(("body", "field", "why"), [
    ('[grid]\n"plant.tau" = [0.05, 7e307]', "plant.tau", "7e+307 is implausible"),
    ('[grid]\n"model.m_s" = [-1.0]', "model.m_s", "-1.0 is implausible"),
    ('[set]\n"design.road_weight" = 1e300', "design.road_weight", "a number in [1e-09, 1]"),
    ('[set]\n"plant.noise_std_s" = 1e9', "plant.noise_std_s", "is implausible"),
])
def test_sweep_values_meet_the_limits_of_a_scenario_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], body: str, field: str,
        why: str) -> None:
    """plant.tau = 7e307 ran "ok"; model.m_s = -1 solved, "verified" and kept a design."""
    spec = _spec(tmp_path, f'[sweep]\nscenarios = ["test2"]\nduration = 1.5\n{body}\n')
    assert main(["sweep", str(spec), "--dry-run"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"cosim: error: {spec}: field {field}: ") and why in err, err


def test_a_random_draw_beyond_its_limits_fails_its_row_only(
        tmp_path: Path, fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    from cosim.sweep.executors import RowRunner

    spec = load_spec(_spec(tmp_path, '[sweep]\nscenarios = ["test2"]\nduration = 1.5\n'
                           '[random]\nsamples = 1\nseed = 1\n'
                           '"model.m_s" = { uniform = [-2.0, -1.0] }\n'))
    (task,) = expand(spec)
    outcome = RowRunner(fmus).run(task)
    assert outcome.status == "failed" and "model.m_s" in outcome.error
    assert "implausible" in outcome.error
