"""``cosim identify``: recovery of known dampers, coverage of the standard errors, the chain to
a verified design and a replay, the ranking of damper structures, and bad recordings (the
uncertainty helpers on small fits: tests/test_identify_uncertainty.py)."""

from __future__ import annotations

import csv
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.design.parameter_file import load_parameter_file
from cosim.errors import EXIT_BAD_INPUT, EXIT_USAGE
from cosim.experiments.plots import save_figure
from cosim.hil.replay import Recording, load_recording, parse_columns
from cosim.identify.example import (
    EXAMPLE,
    EXAMPLE_DAMPER,
    make_identification_recording,
    rig_recording,
)
from cosim.identify.fit import FIELDS, INITIAL_STATE, Data, identify, prepare
from cosim.identify.independent import independent_recording
from cosim.identify.report import format_report, residual_figure
from cosim.vehicle.dampers import plant_defaults
from cosim.vehicle.params import load_parameters

BASE = load_parameters()


def _recording(data: np.ndarray, path: Path = Path("memory.csv")) -> Recording:
    extra = {n: data[n] for n in ("z_r", "z_def") if n in data.dtype.names}
    return Recording(path, data["time"], data["acc_s"], data["acc_us"], data["u"],
                     data["F_D"], extra=extra)


def _own(data: np.ndarray, **options: float) -> Data:
    """A recording of the package's own co-simulation, prepared as it was made: the road
    straight between samples, the duty fitted (it acts over the step to its sample)."""
    return prepare(_recording(data), road="linear", **options)


def _write(data: np.ndarray, path: Path) -> Path:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(data.dtype.names)
        w.writerows([[repr(v) for v in row] for row in data.tolist()])
    return path


@pytest.fixture(scope="module")
def short_csv(tmp_path_factory: pytest.TempPathFactory, fmus: dict[str, Path]) -> Path:
    """A 3.5 s noisy recording of the example's damper by the independent plant, written as
    a file."""
    data = independent_recording(parameters=replace(BASE, **EXAMPLE_DAMPER), duration=3.5,
                                 seed=11)
    return _write(data, tmp_path_factory.mktemp("identify") / "rig.csv")


def test_noise_free_recording_is_recovered_to_1e_6(fmus: dict[str, Path]) -> None:
    """The package's own plant: every parameter, and the duty acting one step before its
    sample (the Gauss-Seidel order), to 1e-6."""
    data = rig_recording(duration=3.0, plant=EXAMPLE_DAMPER, noise=False, fmus=fmus)
    ident = identify(_own(data), BASE, fmus["qov"], models=("tanh",))
    fit = ident.best
    assert fit.names == (*EXAMPLE_DAMPER, "u_delay", *INITIAL_STATE)
    assert all(abs(fit.values[n]) < 1e-6 * INITIAL_STATE[n][0] for n in INITIAL_STATE)  # rest
    for name, true in EXAMPLE_DAMPER.items():
        start = getattr(BASE, name)
        assert abs(start / true - 1) > 0.05  # the fit starts from Table 1, far from the truth
        assert abs(fit.values[name] / true - 1) < 1e-6, name
    assert fit.values["u_delay"] == pytest.approx(-1e-3, rel=1e-6) == fit.u_delay
    assert fit.validation_nrmse["F_D"] < 1e-6 and not fit.warnings
    assert ident.parameters().tau == fit.values["tau"] and ident.parameters().m_s == BASE.m_s


TRUTH = {"f_c": 35.0, "a_vel": 17.0, "a_disp": 10.0, "tau": 0.04, "k_0": 170.0, "c_0": 26.0}
QUIET = {"acc_s": 0.0, "acc_us": 0.0, "F_D": 0.0, "z_def": 0.0}


@pytest.fixture(scope="module")
def independent_clean() -> np.ndarray:
    """4 s of the independent quarter car with the issue's damper, noise-free."""
    return independent_recording(parameters=replace(BASE, **TRUTH), duration=4.0, seed=5,
                                 noise=QUIET)


def test_an_independent_noise_free_recording_is_recovered(
        independent_clean: np.ndarray, fmus: dict[str, Path]) -> None:
    """Another integrator, a continuous road, the duty acting from its sample, a recording
    that starts in motion: the default rules (a spline road, fitted delay) recover every
    parameter to 0.05 % and the delay to 2 us; the co-simulation's own rules (straight road,
    the duty over the step to its sample) miss a_disp by 10 times as much or more."""
    rec = _recording(independent_clean)
    fit = identify(prepare(rec), BASE, fmus["qov"], models=("tanh",)).best
    errors = {n: abs(fit.values[n] / t - 1) for n, t in TRUTH.items()}
    assert max(errors.values()) < 5e-4, errors
    assert abs(fit.u_delay) < 2e-6
    old = identify(prepare(rec, road="linear", u_delay=-1e-3), BASE, fmus["qov"],
                   models=("tanh",)).best
    assert abs(old.values["a_disp"] / TRUTH["a_disp"] - 1) > 10 * errors["a_disp"]
    assert old.sigma["acc_us"] > 5 * fit.sigma["acc_us"]


def test_an_independent_recording_is_fitted_to_its_noise(fmus: dict[str, Path]) -> None:
    """Noisy (the independent plant's default sensors): every parameter within 3 standard
    errors or 5 %, each channel's residual at its sensor's noise (white: no warning), and the
    autocorrelation-consistent standard errors near the classical ones."""
    from cosim.identify.independent import NOISE

    data = independent_recording(parameters=replace(BASE, **TRUTH), duration=5.0, seed=6)
    fit = identify(prepare(_recording(data)), BASE, fmus["qov"], models=("tanh",)).best
    for n, true in {**TRUTH, "u_delay": 0.0}.items():
        se = fit.std_errors[n]
        assert abs(fit.values[n] - true) <= 3 * se or abs(fit.values[n] / true - 1) < 0.05, n
        assert 0.7 < se / fit.white_std_errors[n] < 1.4, n
    for c, level in fit.sigma.items():
        assert level == pytest.approx(NOISE[c], rel=0.05), c
    assert not fit.warnings


def test_the_timeline_splits_the_step_where_the_duty_acts() -> None:
    """Road pieces of at most ROAD_PIECE; the duty of sample k acts at t_k + u_delay, in a
    step split there (0: from its sample on; -dt: over the step that ends at it)."""
    from cosim.identify.plant import ROAD_PIECE, timeline

    t = np.arange(5) * 1e-3
    z = np.array([0.0, 1.0, 4.0, 9.0, 16.0]) * 1e-6
    u = np.array([0.1, 0.1, 0.7, 0.7, 0.7])
    zoh = timeline(t, z, u, road="linear")  # one straight piece a sample
    assert list(zoh.times) == list(t) and list(zoh.samples) == list(range(5))
    assert list(zoh.inputs[:, 1]) == [0.1, 0.1, 0.7, 0.7]
    assert np.allclose(zoh.inputs[:, 0], [1e-3, 3e-3, 5e-3, 7e-3])
    early = timeline(t, z, u, road="linear", u_delay=-1e-3)
    assert list(early.inputs[:, 1]) == [0.1, 0.7, 0.7, 0.7]
    late = timeline(t, z, u, road="linear", u_delay=0.3e-3)
    assert len(late.times) == 6 and late.times[3] == pytest.approx(2.3e-3)
    assert list(late.inputs[:, 1]) == [0.1, 0.1, 0.1, 0.7, 0.7]
    assert list(late.samples) == [0, 1, 2, 4, 5]
    # the spline road: pieces of at most ROAD_PIECE through the samples (z = t^2: exact)
    pieces = round(1e-3 / ROAD_PIECE)
    t = np.arange(12) * 1e-3
    spline = timeline(t, t**2, np.full(12, 0.5))
    assert len(spline.times) == 11 * pieces + 1
    assert list(spline.samples) == [pieces * k for k in range(12)]
    mid = spline.times[:-1] + 0.5 * np.diff(spline.times)
    assert np.allclose(spline.inputs[:, 0], 2 * mid, rtol=1e-9)


def test_the_compiled_loop_and_the_python_one_agree(fmus: dict[str, Path]) -> None:
    from cosim.identify.models import CANDIDATES
    from cosim.identify.plant import PlantSimulator

    data = rig_recording(duration=0.5, plant=EXAMPLE_DAMPER, fmus=fmus)
    values = CANDIDATES["tanh"].plant_values(BASE)
    runs = []
    for compiled in (True, False):
        with PlantSimulator(fmus["qov"], compiled=compiled) as sim:
            assert sim.compiled == compiled  # a compiler is on every machine the suite runs on
            runs.append(sim.run(values, data["time"], data["z_r"], data["u"], u_delay=2.5e-4))
    native, python = runs
    assert np.array_equal(native, python)


def test_a_jittering_clock_is_accepted_and_said(fmus: dict[str, Path]) -> None:
    """A DAQ's sample times jitter: the recording is fitted (the plant steps at the recorded
    times) and the report says the clock jitters, with its spread; a uniform one says so."""
    from cosim.identify.report import sampling

    data = rig_recording(duration=3.0, plant=EXAMPLE_DAMPER, noise=False, fmus=fmus)
    assert sampling(data["time"]) == "1000 Hz, uniform"
    jittered = data.copy()
    jittered["time"][1:-1] += 2e-7 * np.random.default_rng(4).uniform(-1, 1, len(data) - 2)
    ident = identify(_own(jittered), BASE, fmus["qov"], models=("tanh",))
    for name, true in EXAMPLE_DAMPER.items():
        assert abs(ident.best.values[name] / true - 1) < 0.02, name
    report = format_report(ident, Path("daq.csv"))
    line = next(r for r in report.splitlines() if r.startswith("  sampling"))
    assert "Hz median, jittered: spacing 0.9996" in line and "ms (std 0.1" in line
    assert line.endswith("the plant is stepped at the recorded times")


def test_an_lvdt_without_a_load_cell_is_enough(fmus: dict[str, Path]) -> None:
    """No force column: the deflection and the accelerations determine the damper, and the
    ranking goes by the deflection."""
    data = rig_recording(duration=3.0, plant=EXAMPLE_DAMPER, noise=False, fmus=fmus)
    rec = Recording(Path("lvdt.csv"), data["time"], data["acc_s"], data["acc_us"], data["u"],
                    None, extra={"z_r": data["z_r"], "z_def": data["z_def"]})
    prepared = prepare(rec, road="linear")
    assert prepared.primary == "z_def" and "F_D" not in prepared.measured
    fit = identify(prepared, BASE, fmus["qov"], models=("tanh",)).best
    for name, true in EXAMPLE_DAMPER.items():
        assert abs(fit.values[name] / true - 1) < 1e-6, name


def test_noise_free_vehicle_is_recovered_too(fmus: dict[str, Path]) -> None:
    """--fit-vehicle: the masses and stiffnesses with the damper (two of them off Table 1)."""
    truth = {**EXAMPLE_DAMPER, "m_s": 1.1 * BASE.m_s, "k_t": 0.9 * BASE.k_t}
    data = rig_recording(duration=3.0, plant=truth, noise=False, fmus=fmus)
    fit = identify(_own(data, u_delay=-1e-3), BASE, fmus["qov"], models=("tanh",),
                   fit_vehicle=True).best
    assert fit.names == (*EXAMPLE_DAMPER, "m_s", "m_us", "k_s", "k_t", *INITIAL_STATE)
    for name in fit.names[:-len(INITIAL_STATE)]:
        true = truth.get(name, getattr(BASE, name))
        assert abs(fit.values[name] / true - 1) < 1e-6, name


def test_noisy_standard_errors_cover_the_truth(fmus: dict[str, Path]) -> None:
    """>= 80 % of the 2-sigma intervals over 5 seeds x 6 parameters hold the true value (the
    benchmark ``benchmarks/identify.py`` counts over more seeds)."""
    inside, total = 0, 0
    for seed in range(1, 6):
        data = rig_recording(duration=3.0, plant=EXAMPLE_DAMPER, seed=seed, fmus=fmus)
        fit = identify(_own(data), BASE, fmus["qov"], models=("tanh",)).best
        for name, true in EXAMPLE_DAMPER.items():
            se = fit.std_errors[name]
            assert 0 < se < 0.2 * true, name  # finite, and the data do determine it
            inside += abs(fit.values[name] - true) <= 2 * se
            total += 1
        assert 0.15 < fit.sigma["F_D"] < 0.25  # the load cell's 0.2 N, found from the residual
    assert inside / total >= 0.8, f"{inside} of {total} intervals hold the truth"


def test_the_values_are_the_optimum_of_the_weights_reported(fmus: dict[str, Path]) -> None:
    """The reweighted passes end when the residual RMS is within 5 % of the levels the last
    pass was weighted by: the values are the optimum of that cost (``weights``, with the cost
    and the standard errors), ``sigma`` the RMS beside them. Fitted again with those weights
    from its end, the fit stays put with the same cost."""
    data = _own(rig_recording(duration=3.0, plant=EXAMPLE_DAMPER, seed=2, fmus=fmus))
    fit = identify(data, BASE, fmus["qov"], models=("tanh",)).best
    assert fit.weights.keys() == fit.sigma.keys() and fit.weights != fit.sigma
    assert all(abs(fit.sigma[c] / w - 1) < 0.05 for c, w in fit.weights.items())
    again = identify(data, BASE, fmus["qov"], models=("tanh",), noise=fit.weights,
                     start=fit.values).best
    assert again.cost == pytest.approx(fit.cost, rel=1e-9)
    for name in fit.names:
        assert abs(again.values[name] - fit.values[name]) < 1e-3 * fit.std_errors[name], name


def test_standard_errors_do_not_depend_on_the_start(fmus: dict[str, Path]) -> None:
    """From Table 1 or from the optimum, the same fit and the same standard errors (the
    Jacobian is taken anew at the optimum)."""
    data = _own(rig_recording(duration=3.0, plant=EXAMPLE_DAMPER, seed=7, fmus=fmus))
    first = identify(data, BASE, fmus["qov"], models=("tanh",)).best
    optimum = {k: v for k, v in first.values.items() if k in EXAMPLE_DAMPER}
    again = identify(data, replace(BASE, **optimum), fmus["qov"], models=("tanh",)).best
    for name in first.names:
        # the same optimum, to a small part of its standard error (the weights settle to 5 %)
        assert abs(again.values[name] - first.values[name]) < 0.05 * first.std_errors[name]
        assert again.std_errors[name] == pytest.approx(first.std_errors[name], rel=0.02), name


def test_identify_design_build_replay(tmp_path: Path, short_csv: Path, fmus: dict[str, Path],
                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "id.toml"
    assert main(["identify", str(short_csv), "--out", str(out), "--no-figure"]) == 0
    printed = capsys.readouterr().out
    assert "cosim design --params" in printed and "| 1 | tanh (observer's) |" in printed
    raw = tomllib.loads(out.read_text())
    ident = raw["identification"]
    assert ident["model"] == "tanh"
    assert ident["fitted"] == [*EXAMPLE_DAMPER, "u_delay", *INITIAL_STATE]
    assert len(ident["correlation"]["matrix"]) == 12
    # each tanh form fits its own timing and first state (not the first fit's), or is left
    # out with the reason
    fitted = [c["model"] for c in ident["candidates"]]
    assert fitted[0] == "tanh" and (fitted[1:] == ["tanh-field"]
                                    or "tanh-field: left out" in ident["left_out"][0])
    assert all({"u_delay", *INITIAL_STATE} <= set(c["values"]) for c in ident["candidates"])
    assert abs(ident["duty_delay"]) < 2e-4  # the independent plant's duty acts at its sample
    for name, true in EXAMPLE_DAMPER.items():
        entry = raw["damper"][name]
        assert entry["std_error"] > 0
        assert abs(entry["value"] - true) < 5 * entry["std_error"], name
    assert raw["design"]["damper_lag"]["value"] == "force"
    # the model error the design is told is what the fit left on the load cell: 2 r^2 / tau
    r, tau = ident["noise"]["F_D"], raw["damper"]["tau"]["value"]
    assert raw["design"]["model_error_weight"]["value"] == pytest.approx(2 * r * r / tau)
    assert load_parameter_file(out).params.f_c == raw["damper"]["f_c"]["value"]
    assert (tmp_path / "id_report.md").is_file()
    assert not (tmp_path / "id_residuals.png").exists()
    validation = load_recording(tmp_path / "id_validation.csv", force_required=True)
    assert validation.time[0] == pytest.approx(ident["validation_part"][0])

    design = tmp_path / "id_design.json"
    assert main(["design", "--params", str(out), "--json", str(design)]) == 0
    assert "PASSED" in capsys.readouterr().out
    assert main(["replay", str(tmp_path / "id_validation.csv"), "--design", str(design),
                 "--transient", "0.3", "--out", str(tmp_path / "replay")]) == 0
    printed = capsys.readouterr().out
    esr = float(printed.split("ESR")[1].split()[0])
    assert 0 < esr < 0.05, printed


def test_ranking_finds_the_hysteretic_damper(tmp_path: Path, fmus: dict[str, Path]) -> None:
    """A recording made with the Bouc-Wen damper ranks bouc-wen above the tanh; the
    parameter file still takes the tanh (the observer's), and the report says so."""
    plant = {**plant_defaults(BASE), "damper_model": 1, "damper_lag": 1}
    data = rig_recording(duration=2.5, plant=plant, seed=3, fmus=fmus)
    ident = identify(_own(data, transient=0.5), BASE, fmus["qov"],
                     models=("tanh", "bouc-wen"))
    assert [f.candidate.name for f in ident.fits] == ["bouc-wen", "tanh"]
    bw, tanh = ident.fits
    assert bw.validation_nrmse["F_D"] < 0.5 * tanh.validation_nrmse["F_D"]
    assert ident.best is tanh
    assert any("misses part of what the damper does" in w for w in tanh.warnings)
    assert "note: the bouc-wen model predicts the validation part better" in format_report(
        ident, Path("bw.csv"))
    figure = save_figure(residual_figure(ident, "bw"), tmp_path / "residuals.png")
    assert figure.stat().st_size > 10_000


def test_shipped_example_is_regenerated_from_the_independent_plant(tmp_path: Path) -> None:
    """Its first second, made again by make_identification_recording: the same values to
    the 6 digits written (a last-digit flip allowed: the integrator's steps in the last duty
    segment end elsewhere in a shorter run)."""
    path = make_identification_recording(tmp_path / "ex.csv", duration=1.0)
    made = np.loadtxt(path, delimiter=",", skiprows=3)
    shipped = np.loadtxt(EXAMPLE, delimiter=",", skiprows=3, max_rows=len(made))
    assert made.shape == (1001, len(FIELDS))
    np.testing.assert_allclose(made, shipped, rtol=2e-6, atol=1e-12)


def test_shipped_example_is_what_the_readme_says() -> None:
    text = EXAMPLE.read_text()
    assert text.startswith("# made by cosim.identify.example.make_identification_recording")
    assert "NOT Table 1's" in text
    rec = load_recording(EXAMPLE, parse_columns(None, FIELDS), required=("z_r", "z_def"))
    assert rec.time[-1] == pytest.approx(7.0) and rec.force is not None
    assert EXAMPLE.stat().st_size < 500_000


def _error(stderr: str) -> str:
    """The one line of the error, after the progress lines ("  fitting tanh")."""
    lines = [line for line in stderr.splitlines() if not line.startswith("  fitting ")]
    assert len(lines) == 1 and lines[0].startswith("cosim: error: "), stderr
    return lines[0]


def _bad(tmp_path: Path, good: Path, edit: str) -> tuple[Path, list[str]]:
    """A copy of the good recording with one defect, and extra CLI arguments."""
    lines = good.read_text().splitlines()
    args: list[str] = []
    if edit == "missing":
        lines = [",".join(c for c in line.split(",")[:-2]) for line in lines]  # no z_r, z_def
    elif edit == "text":
        cells = lines[40].split(",")
        cells[3] = "high"
        lines[40] = ",".join(cells)
    elif edit == "nan":
        cells = lines[60].split(",")
        cells[4] = "nan"
        lines[60] = ",".join(cells)
    elif edit == "road":
        lines = [lines[0]] + [",".join([*line.split(",")[:5], "0.001", line.split(",")[6]])
                              for line in lines[1:]]
    elif edit == "time":
        cells = lines[100].split(",")
        cells[0] = "0.01"
        lines[100] = ",".join(cells)
    elif edit == "short":
        lines = lines[:1200]
    elif edit == "duty":
        header = lines[0].split(",")
        j = header.index("u")
        lines = [lines[0]] + [",".join("0.2" if i == j else c for i, c in
                                       enumerate(line.split(","))) for line in lines[1:]]
    elif edit == "converge":
        args = ["--max-evaluations", "1"]
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n")
    return path, args


@pytest.mark.parametrize("edit, expect", [
    ("missing", "missing column 'z_r' for z_r"),
    ("text", "row 41, column 'u': not a number ('high')"),
    ("nan", "row 61, column 'F_D': nan is not a finite number"),
    ("road", "the road z_r never moves"),
    ("time", "row 101, column 'time': time 0.01 does not increase"),
    ("short", "too short to identify from"),
    ("duty", "the duty u never varies"),
    ("converge", "the tanh fit did not converge"),
])
def test_bad_recordings_fail_clearly(tmp_path: Path, short_csv: Path, edit: str, expect: str,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    path, args = _bad(tmp_path, short_csv, edit)
    out = tmp_path / "out" / "id.toml"
    assert main(["identify", str(path), "--out", str(out), *args]) == EXIT_BAD_INPUT
    err = _error(capsys.readouterr().err)
    assert expect in err and str(path) in err, err
    assert not out.parent.exists() or not any(out.parent.iterdir())  # nothing written


def test_bad_options_fail_before_the_work(tmp_path: Path, short_csv: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = str(tmp_path / "id.toml")
    usage, bad = EXIT_USAGE, EXIT_BAD_INPUT
    cases = [(["--out", str(tmp_path / "id.txt")], "not a .toml file name", usage),
             (["--out", str(tmp_path / "folder.toml")], "is a folder", usage),
             (["--out", out, "--model", "magic"], "unknown damper model", usage),
             (["--out", out, "--model", "bouc-wen"], "name tanh", usage),
             (["--out", out, "--columns", "speed=v"], "unknown field 'speed'", usage),
             (["--out", out, "--columns", "z_r=actuator"], "missing column 'actuator' for z_r",
              bad),
             (["--out", out, "--outputs", "acc_s"], "no measured damper", bad),
             (["--out", out, "--outputs", "F_D,strain"], "unknown channel 'strain'", usage),
             (["--out", out, "--validation", "0.95"], "--validation", usage),
             (["--out", out, "--transient", "nan"], "--transient", usage),
             (["--out", out, "--max-evaluations", "0"], "--max-evaluations", usage),
             (["--out", out, "--duty-delay", "soon"], "--duty-delay: 'fit' or a time", usage),
             (["--out", out, "--duty-delay", "inf"], "--duty-delay: a finite time", usage),
             (["--out", out, "--duty-delay", "0.5"], "--duty-delay: fit, or a time in [-0.002",
              usage),
             (["--out", out, "--road", "bezier"], "--road: one of spline, linear", usage)]
    (tmp_path / "folder.toml").mkdir()
    for args, expect, code in cases:
        assert main(["identify", str(short_csv), *args]) == code, args
        assert expect in _error(capsys.readouterr().err), args
    assert not (tmp_path / "id.toml").exists()


def test_a_flat_force_column_is_named_not_a_scipy_traceback(
        short_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """An unplugged load cell (F_D all zero) gave scipy's "array must not contain infs or
    NaNs" traceback."""
    rows = list(csv.reader(short_csv.open()))
    k = rows[0].index("F_D")
    for row in rows[1:]:
        row[k] = "0.0"
    bad = tmp_path / "unplugged.csv"
    with bad.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    assert main(["identify", str(bad), "--out", str(tmp_path / "id.toml")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"cosim: error: {bad}: column F_D is constant") and "--outputs" in err
    assert "\n" not in err and not (tmp_path / "id.toml").exists()


def test_a_time_column_in_milliseconds_is_named_at_once(
        short_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A recording timed in ms ran for more than 300 s with no output."""
    rows = list(csv.reader(short_csv.open()))
    k = rows[0].index("time")
    for row in rows[1:]:
        row[k] = repr(float(row[k]) * 1000.0)
    bad = tmp_path / "ms.csv"
    with bad.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    assert main(["identify", str(bad), "--out", str(tmp_path / "id.toml")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert str(bad) in err and "milliseconds" in err and "\n" not in err


def test_a_road_beyond_the_plants_limits_is_named(
        short_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """z_r jumping by a kilometre gave "(no message)": the plant's own message was filtered
    out by a wrong label."""
    rows = list(csv.reader(short_csv.open()))
    k = rows[0].index("z_r")
    rows[1500][k] = "1000.0"
    bad = tmp_path / "road.csv"
    with bad.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    assert main(["identify", str(bad), "--out", str(tmp_path / "id.toml")]) != 0
    err = capsys.readouterr().err.strip()
    assert "no message" not in err and "dz_r" in err and "z_r column" in err, err


def test_known_noise_levels_weigh_the_fit_in_one_pass(
        independent_clean: np.ndarray, fmus: dict[str, Path]) -> None:
    """With the channels' noise levels given (the benchmark's pseudo-true fits take the noisy
    fit's), the fit is weighted by them, not by its own residuals, and says so; the right
    structure is recovered as well. A channel without a level is named."""
    from cosim.errors import UsageError
    from cosim.identify.independent import NOISE

    data = prepare(_recording(independent_clean))
    fit = identify(data, BASE, fmus["qov"], models=("tanh",), noise=dict(NOISE)).best
    assert fit.sigma == {c: NOISE[c] for c in data.measured}
    assert max(abs(fit.values[n] / t - 1) for n, t in TRUTH.items()) < 5e-4
    with pytest.raises(UsageError, match="noise: channel acc_us: a level > 0"):
        identify(data, BASE, fmus["qov"], models=("tanh",),
                 noise={c: v for c, v in NOISE.items() if c != "acc_us"})


def test_a_start_inside_the_box_is_kept_apart_from_its_centre(
        independent_clean: np.ndarray, fmus: dict[str, Path]) -> None:
    """``start`` begins the search elsewhere than ``base``, which still centres the box:
    started at the optimum the fit stays there within a few evaluations; a start outside the
    box, or of a quantity no fit adjusts, is refused before any simulation."""
    from cosim.errors import UsageError
    from cosim.identify.independent import NOISE

    data = prepare(_recording(independent_clean))
    first = identify(data, BASE, fmus["qov"], models=("tanh",), noise=dict(NOISE)).best
    again = identify(data, BASE, fmus["qov"], models=("tanh",), noise=dict(NOISE),
                     start=first.values).best
    assert again.start == first.values and first.start["f_c"] == BASE.f_c
    assert again.evaluations <= 10 < first.evaluations, (again.evaluations, first.evaluations)
    for n in first.names:
        assert abs(again.values[n] - first.values[n]) <= 0.01 * first.std_errors[n], n
    with pytest.raises(UsageError, match=r"start: f_c = 1000\.0 is outside the search box"):
        identify(data, BASE, fmus["qov"], models=("tanh",), start={"f_c": 1000.0})
    with pytest.raises(UsageError, match="start: 'fc' is not a quantity a fit adjusts"):
        identify(data, BASE, fmus["qov"], models=("tanh",), start={"fc": 30.0})
