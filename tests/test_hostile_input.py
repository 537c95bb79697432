"""Bad input from a hostile user: every one is a clear one-line error naming what was wrong and
where (file, field, row, column), never a traceback, and never an exit 0 with "ESR inf".

Integers are range-checked where they enter C: seeds are in [0, 2^31 - 1] everywhere (the
scenario files, sweep specs and the API), and the master refuses any Integer that does not fit
32 bits instead of letting ctypes wrap it. Round two (files nested too deep, special files, sizes,
ranges, control characters, outputs) is tests/test_hostile_files.py.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosim.cli import main
from cosim.data import scenario_dir
from cosim.errors import EXIT_BAD_INPUT, EXIT_DESIGN, EXIT_USAGE, CosimUserError
from cosim.experiments.metrics import esr, nrmse
from cosim.master import Component, CoSimulation, System, SystemDefinitionError
from cosim.sweep.spec import SweepSpecError, load_spec
from hostile import BASE, BUMPS, PARAMS, SPEC, _file, _one_line, _scenario

# ------------------------------------------------------------------ TOML and CSV readers


def test_a_huge_toml_integer_names_its_field(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """A 400-digit TOML integer raised OverflowError (TOML integers are 64-bit)."""
    big = "9" * 400
    sc = _scenario(tmp_path, "iso_seed = 2", f"iso_seed = {big}")
    _one_line(capsys, ["run", sc], sc, "field road.iso_seed", "64-bit")
    pf = _file(tmp_path, "p.toml", PARAMS.replace("value = 1396,", f"value = {big},"))
    _one_line(capsys, ["design", "--params", pf], "field vehicle.k_s.value", "64-bit")
    spec = _file(tmp_path, "s.toml", SPEC + f'[set]\n"plant.noise_seed" = {big}\n')
    _one_line(capsys, ["sweep", spec, "--dry-run"], "field set.plant.noise_seed", "64-bit")


def test_a_utf8_bom_is_read_like_any_editor_writes_it(tmp_path: Path) -> None:
    """A byte-order mark gave "line 1, column 1" (TOML) and "missing column 'time'" (CSV)."""
    from cosim.design.parameter_file import load_parameter_file
    from cosim.experiments.scenario import load_scenario
    from cosim.hil.replay import EXAMPLE, load_recording

    sc = tmp_path / "bom.toml"
    sc.write_text("\ufeff" + BASE, encoding="utf-8")
    assert load_scenario(sc).duration == 2.0
    pf = tmp_path / "p.toml"
    pf.write_text("\ufeff" + PARAMS, encoding="utf-8")
    assert load_parameter_file(pf).params.m_s == 2.27
    rec = tmp_path / "rec.csv"
    rec.write_text("\ufeff" + EXAMPLE.read_text(encoding="utf-8"), encoding="utf-8")
    assert len(load_recording(rec).time) == len(load_recording(EXAMPLE).time)


#: (loader, shipped file, text, its wrong-typed replacement, the field the error names): a
#: value of the wrong type that raised TypeError, OverflowError or ValueError.
_WRONG_TYPES = [
    ("scenario", "scenarios/test2.toml", 'profile = "iso"', "profile = []", "road.profile"),
    ("scenario", "scenarios/test2.toml", 'profile = "iso"', "profile = {}", "road.profile"),
    # a substring of "ABCDEFGH" was a class: '' was A
    ("scenario", "scenarios/test2.toml", 'iso_class = "C"', 'iso_class = ""', "road.iso_class"),
    ("car", "scenarios/car_pitch.toml", "[plant]", "[plant]\nparams = 1.0", "plant.params"),
    ("params", "inove_1to5.toml", "value = 5,", "value = inf,", "design.schedule_points"),
    ("params", "inove_1to5.toml", "value = 5,", "value = nan,", "design.schedule_points"),
    ("sweep", "sweeps/design_alpha.toml", '["test2", "test4"]', '[""]', "sweep.scenarios"),
    ("suite", "robustness/suite.toml", 'kind = "design"', "kind = []", "estimator[0].kind"),
    ("suite", "robustness/suite.toml", 'pwm = "tune"', "pwm = {}",
     "suite.tuning_cases[0].pwm"),
    ("suite", "robustness/suite.toml", 'pwm = ["fixed", "random"]', 'pwm = [[], "random"]',
     "case[0].pwm"),
    ("suite", "robustness/suite.toml", 'pwm = "random"\nsample_time = 0.005\n[ablation',
     'pwm = {}\nsample_time = 0.005\n[ablation', "ablation[0].pwm"),
]


def _loaders() -> dict[str, Any]:
    from cosim.design.parameter_file import load_parameter_file
    from cosim.experiments.scenario import load_scenario
    from cosim.fullcar.scenario import load_car_scenario
    from cosim.robustness.spec import load_suite

    return {"scenario": load_scenario, "car": load_car_scenario, "params": load_parameter_file,
            "sweep": load_spec, "suite": load_suite}


@pytest.mark.parametrize(("kind", "shipped", "old", "new", "field"), _WRONG_TYPES)
def test_a_value_of_the_wrong_type_names_the_file_and_the_field(
        tmp_path: Path, kind: str, shipped: str, old: str, new: str, field: str) -> None:
    """A list or table for a choice, inf or nan for a count, a number for the corner masses'
    table: each crashed (unhashable, not iterable, no integer) instead of naming the field."""
    from cosim.data import models_dir

    text = (models_dir() / shipped).read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / Path(shipped).name
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(CosimUserError) as exc:
        _loaders()[kind](path)
    assert str(exc.value).startswith(f"{path}: field {field}"), str(exc.value)


def test_a_suite_entry_that_is_no_list_names_its_field(tmp_path: Path) -> None:
    """[[case]] given as a number gave "'int' object is not iterable"."""
    import re

    from cosim.data import robustness_dir
    from cosim.robustness.spec import load_suite

    text = (robustness_dir() / "suite.toml").read_text(encoding="utf-8")
    text = re.sub(r"^\[\[case\]\]\n(?:(?!\[).*\n)*", "", text, flags=re.M)
    path = tmp_path / "suite.toml"
    path.write_text("case = 5\n" + text, encoding="utf-8")
    with pytest.raises(CosimUserError, match=re.escape(
            f"{path}: field case: expected a list of [[case]] tables, got 5")):
        load_suite(path)


@pytest.mark.parametrize(("overrides", "field"), [
    ({"scenario.duration": 10**400}, "scenario.duration: expected a finite number"),
    ({"plant.noise_seed": 10**400}, "plant.noise_seed: expected an integer <= 2147483647"),
    ({"design.alpha": 10**400}, "design.alpha: expected a finite number"),
    ({"road.profile": 10**5000}, "road.profile: expected one of ['bumps', 'iso', 'chirp', "
     "'potholes'], got an integer of more than"),
])
def test_an_api_integer_beyond_the_floats_names_its_field(overrides: dict[str, Any],
                                                          field: str) -> None:
    """load_scenario's overrides skip the TOML reader's 64-bit check: 10**400 crashed in
    math.isfinite, and 10**5000 in the message's repr (int_max_str_digits)."""
    from cosim.experiments.scenario import load_scenario, scenario_path

    with pytest.raises(CosimUserError) as exc:
        load_scenario("test2", overrides)
    assert str(exc.value).startswith(f"{scenario_path('test2')}: field {field}"), str(exc.value)


# ------------------------------------------------------------------ seeds and integers


@pytest.mark.parametrize(("old", "new", "field"), [
    ("noise_seed = 12", "noise_seed = 4294967297", "plant.noise_seed"),
    ("iso_seed = 2", "iso_seed = 2147483648", "road.iso_seed"),
    ("noise_seed = 12", "noise_seed = 12\nn_substeps = 2147483648", "plant.n_substeps"),
])
def test_scenario_integers_that_would_wrap_are_refused(tmp_path: Path, old: str, new: str,
                                                       field: str) -> None:
    """noise_seed = 4294967297 gave a CSV byte-identical to seed 1."""
    from cosim.experiments.scenario import ScenarioError, load_scenario

    with pytest.raises(ScenarioError, match=f"field {field}: expected an integer <="):
        load_scenario(_scenario(tmp_path, old, new))


def test_the_pwm_seed_follows_the_same_rule(tmp_path: Path) -> None:
    from cosim.experiments.scenario import ScenarioError, load_scenario

    text = (scenario_dir() / "test4.toml").read_text(encoding="utf-8")
    assert "\nseed = 45\n" in text
    path = _file(tmp_path, "pwm.toml", text.replace("\nseed = 45\n", "\nseed = 2147483648\n"))
    with pytest.raises(ScenarioError, match=r"field pwm\.seed"):
        load_scenario(path)


def test_the_master_refuses_an_integer_that_does_not_fit_32_bits(fmus: dict[str, Path]
                                                                 ) -> None:
    """Where integers enter C: ctypes would wrap 2^32 + 1 to 1 without a word."""
    system = System.build([Component("pwm", fmus["pwm"], {"mode": 1, "seed": 2**32 + 1})], [],
                          ["pwm.u"], stop=0.01, step=1e-3)
    with CoSimulation(system) as cosim, pytest.raises(SystemDefinitionError,
                                                      match=r"pwm\.seed = 4294967297 does "
                                                      "not fit an FMI Integer"):
        cosim.run(progress=False)
    system = System.build([Component("pwm", fmus["pwm"], {"mode": 1, "seed": -3})], [],
                          ["pwm.u"], stop=0.01, step=1e-3)
    with CoSimulation(system) as cosim, pytest.raises(CosimUserError, match="seed"):
        cosim.run(progress=False)  # the FMU's declared limit: seeds are >= 0


@pytest.mark.parametrize(("body", "field"), [
    ('[set]\n"plant.noise_seed" = 1e300\n', "set.plant.noise_seed"),
    ('[grid]\n"road.iso_seed" = [1, 4294967297]\n', "grid.road.iso_seed"),
    ('[random]\nsamples = 2\nseed = 1\n"plant.noise_seed" = { integers = [0, 4294967296] }\n',
     "random.plant.noise_seed.integers"),
    ('[random]\nsamples = 2\nseed = 1\n"plant.noise_seed" = { integers = [-5, 10] }\n',
     "random.plant.noise_seed.integers"),
])
def test_sweep_seeds_stay_in_the_32_bit_range(tmp_path: Path, body: str, field: str) -> None:
    """Sweeps drew seeds up to 2^63 - 1; noise_seed = 1e300 crashed the parquet writer."""
    with pytest.raises(SweepSpecError, match=f"field {field}: expected"):
        load_spec(_file(tmp_path, "s.toml", SPEC + body))


def test_seed_draws_use_the_whole_32_bit_range(tmp_path: Path) -> None:
    spec = load_spec(_file(tmp_path, "s.toml", SPEC + '[random]\nsamples = 50\nseed = 1\n'
                           '"plant.noise_seed" = { integers = [0, 2147483648] }\n'))
    from cosim.sweep.spec import expand

    seeds = [t.values["plant.noise_seed"] for t in expand(spec)]
    assert all(0 <= s <= 2**31 - 1 for s in seeds) and max(seeds) > 2**30


# ------------------------------------------------------------------ sizes and plausibility


def test_a_run_too_long_to_record_is_refused_before_allocating(fmus: dict[str, Path],
                                                               tmp_path: Path) -> None:
    """duration = 1e9 tried to allocate 116 TiB."""
    from cosim.experiments.scenario import ScenarioError, load_scenario

    with pytest.raises(ScenarioError, match=r"field scenario\.duration: expected at most"):
        load_scenario(_scenario(tmp_path, "duration = 2.0", "duration = 1e9"))
    system = System.build([Component("pwm", fmus["pwm"])], [], ["pwm.u"], stop=1e9, step=1e-3)
    with CoSimulation(system) as cosim, pytest.raises(SystemDefinitionError,
                                                      match="more than half of this machine"):
        cosim.run(progress=False)  # refused by its size (an attempt would say out of memory)


def test_a_sweep_grid_too_large_is_refused_before_it_is_built(tmp_path: Path) -> None:
    """num = 2e8 ran out of memory before the row limit was checked."""
    import tracemalloc

    spec = _file(tmp_path, "s.toml", SPEC + '[grid]\n"plant.tau" = { start = 0.01, '
                 "stop = 0.1, num = 200000000 }\n")
    tracemalloc.start()
    try:
        with pytest.raises(SweepSpecError, match=r"field grid\.plant\.tau\.num"):
            load_spec(spec)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50 * 2**20  # the grid's 1.6 GB of values were never made


@pytest.mark.parametrize(("old", "new", "field"), [
    ("xhat0 = [0.002, 0.05, 0.0, 0.0, 2.0]", "xhat0 = [1e300, 0.05, 0.0, 0.0, 2.0]",
     "observer.xhat0[0]"),
    ("x0 = [0.0, 0.0, 0.0, 0.0, 0.0]", "x0 = [0.0, 0.0, 0.0, 0.0, -1e9]", "plant.x0[4]"),
    ("speed = 10.0", "speed = 1e300", "road.speed"),
    ("iso_scale = 0.2", "iso_scale = 1e300", "road.iso_scale"),
    ("noise_std_s = 0.1", "noise_std_s = 1e300", "plant.noise_std_s"),
    ("noise_seed = 12", "noise_seed = 12\nparams = { m_s = 1e300 }", "plant.params.m_s"),
])
def test_absurd_scenario_values_are_refused_by_name(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str],
                                                    old: str, new: str, field: str) -> None:
    """xhat0 = 1e300 made `cosim run` exit 0 printing "ESR inf"."""
    path = _scenario(tmp_path, old, new)
    _one_line(capsys, ["run", path], path, field, "plausib")


def test_absurd_roads_are_refused_by_name(tmp_path: Path) -> None:
    from cosim.experiments.scenario import ScenarioError, load_scenario

    chirp = (scenario_dir() / "test3.toml").read_text(encoding="utf-8")
    for old, new, base, field in (("bump_height = 0.01", "bump_height = 5.0", BUMPS,
                                   "road.bump_height"),
                                  ("chirp_amplitude = 0.001", "chirp_amplitude = 3.0", chirp,
                                   "road.chirp_amplitude")):
        with pytest.raises(ScenarioError, match=f"field {field}: expected a number <= 1 "):
            load_scenario(_scenario(tmp_path, old, new, base))


def test_overlapping_bumps_are_refused_by_name(tmp_path: Path) -> None:
    from cosim.experiments.scenario import ScenarioError, load_scenario

    path = _scenario(tmp_path, "bump_spacing = 3.0", "bump_spacing = 1e-6", BUMPS)
    with pytest.raises(ScenarioError, match=r"field road\.bump_spacing"):
        load_scenario(path)


def test_indices_that_overflow_are_errors_not_inf() -> None:
    t = np.linspace(0.0, 1.0, 100)
    force = np.sin(7 * t)
    with pytest.raises(CosimUserError, match="ESR is not finite"):
        esr(force + 1e300 * np.cos(3 * t), force)
    with pytest.raises(CosimUserError, match="NRMSE is not finite"):
        nrmse(force + 1e300 * np.cos(3 * t), force)


# ------------------------------------------------------------------ design records, designs


def test_design_records_that_are_not_objects(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """--design given a JSON list raised AttributeError."""
    for text in ("[1, 2, 3]", '"x"', "12", '{"version": 1, "L": 5}'):
        path = _file(tmp_path, "d.json", text)
        for argv in (["build", "--design", path], ["run", "test2", "--design", path],
                     ["hil", "--design", path, "--duration", "0.1"]):
            _one_line(capsys, argv, path)
    path = _file(tmp_path, "bom.json", "\ufeff[]")
    _one_line(capsys, ["build", "--design", path], "not a design record")


def test_absurd_masses_are_named_not_blamed_on_alpha(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]
                                                     ) -> None:
    """Absurd masses said "try a smaller alpha"."""
    for value in ("1e12", "1e-12"):
        pf = _file(tmp_path, "p.toml", PARAMS.replace("value = 2.27,", f"value = {value},"))
        _one_line(capsys, ["design", "--params", pf], pf, "field vehicle.m_s", "implausible")
    # plausible but beyond what this pole region handles: the model's scales are named
    pf = _file(tmp_path, "p.toml", PARAMS.replace("value = 2.27,", "value = 9000,"))
    err = _one_line(capsys, ["design", "--params", pf, "--time", "continuous",
                             "--no-bias-states", "--model-error-weight", "0"], "modes span",
                    "check the parameters")
    assert "try a smaller alpha" not in err


def test_design_rates_beyond_any_sample_rate(capsys: pytest.CaptureFixture[str]) -> None:
    _one_line(capsys, ["design", "--time", "continuous", "--radius", "1e308"], "at most 1e+06")
    _one_line(capsys, ["design", "--radius", "300"], "--radius applies to continuous designs")


# ------------------------------------------------------------------ replay


HEADER = "time,acc_s,acc_us,u,F_D\n"


def _rec(tmp_path: Path, bad_row: str) -> str:
    rows = [f"{0.001 * k:.3f},0.1,0.2,0.1,{np.sin(k):.4f}" for k in range(1500)]
    rows[700] = bad_row
    return _file(tmp_path, "rec.csv", HEADER + "\n".join(rows) + "\n")


@pytest.mark.parametrize(("row", "expect"), [
    ("0.700,1e308,0.2,0.1,0.5", "row 702, column 'acc_s': 1e308 is outside [-2000, 2000]"),
    ("0.700,0.1,1e200,0.1,0.5", "row 702, column 'acc_us': 1e200 is outside"),
    ("0.700,0.1,0.2,5,0.5", "row 702, column 'u': 5 is outside [0, 1]"),
])
def test_replay_refuses_implausible_samples_by_row_and_column(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], fmus: dict[str, Path], row: str,
        expect: str) -> None:
    """One 1e308 sample named neither row nor column; 1e200 gave exit 0 with ESR inf; u = 5 was
    clamped silently (ESR 1.32 instead of 0.036)."""
    path = _rec(tmp_path, row)
    _one_line(capsys, ["replay", path, "--fmu-dir", str(fmus["observer"].parent), "--out",
                       str(tmp_path)], path, expect)
    assert main(["replay", path, "--skip-bad-rows", "--fmu-dir",
                 str(fmus["observer"].parent), "--out", str(tmp_path)]) == 0
    assert "skipped     1 bad rows" in capsys.readouterr().out


def test_replay_names_the_row_an_fmu_call_fails_on(tmp_path: Path, fmus: dict[str, Path],
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """A step of 1e300 s overflows the matrix exponential of a prediction in one step (the
    sub-stepped default takes it in 10 000 finite sub-steps instead)."""
    from dataclasses import replace

    from cosim.design.cache import default_design

    d = default_design()
    held = replace(d.settings, predict_substep=0.0, schedule_points=1)
    design = tmp_path / "held.json"
    from cosim.design import design as make

    make(d.params, held).to_json(design)
    path = _rec(tmp_path, "1e300,0.1,0.2,0.1,0.5")
    _one_line(capsys, ["replay", path, "--skip-bad-rows", "--design", str(design),
                       "--fmu-dir", str(fmus["observer"].parent), "--out", str(tmp_path)],
              "row 702: HinfObserver.fmu: fmi2DoStep failed", "cannot discretise")


def test_replay_transient_must_be_a_duration(capsys: pytest.CaptureFixture[str]) -> None:
    for value in ("-5", "nan"):
        _one_line(capsys, ["replay", "example_recording", "--transient", value],
                  "--transient: expected a number >= 0")


# ------------------------------------------------------------------ a battery of bad CLI input


def _battery(tmp: Path) -> list[tuple[list[str], str]]:
    """(argv, a piece of the expected one-line error) for bad input of every command."""
    f = tmp / "afile"
    f.write_text("x")
    big = tmp / "bigcell.csv"
    big.write_text(HEADER + "0.0," + "1" * 200_000 + ",0.1,0.1,1\n0.001,0.1,0.1,0.1,1\n")
    nul = tmp / "nul.csv"
    nul.write_text(HEADER + "0.0,0.1\x00,0.1,0.1,1\n0.001,0.1,0.1,0.1,1\n")
    only_header = tmp / "header.csv"
    only_header.write_text(HEADER)
    spec = tmp / "s.toml"
    spec.write_text(SPEC)
    d = str(tmp)
    return [
        (["design", "--params", "/dev/zero"], "a device, not a regular file"),
        (["design", "--params", d], "cannot read parameter file"),
        (["design", "--alpha", "nan"], "--alpha: expected a finite number"),
        (["design", "--time", "continuous", "--alpha", "299", "--radius", "300"], ""),
        (["design", "--json", d], "cannot write design record"),
        (["run", "/dev/zero"], "a device, not a regular file"),
        (["run", "test2", "--design", "/dev/zero"], "a device, not a regular file"),
        (["run", "test2", "--out", str(f)], "is a file, not a folder"),
        (["run", "test2", "--realtime", "1e308"], "at most 1000"),
        (["run", "test2", "--realtime", "-1"], "factor must be a number > 0"),
        (["table2", "--out", str(f)], "is a file, not a folder"),
        (["build", "--out", str(f / "x")], "afile"),
        (["replay", "/dev/zero"], "not a recording"),
        (["replay", str(big)], "row 2: not CSV"),
        (["replay", str(nul)], "row 2, column 'acc_s': not a number"),
        (["replay", str(only_header)], "needs at least 2 valid samples"),
        (["replay", "example_recording", "--out", str(f)], "is a file, not a folder"),
        (["replay", "example_recording", "--columns", "time"], "is not FIELD=COLUMN"),
        (["replay", "example_recording", "--transient", "1e9", "--out", str(tmp / "r")],
         "; the estimate is in"),
        (["sweep", str(spec), "--connect-timeout", "0", "--scheduler", "tcp://127.0.0.1:1"],
         "--connect-timeout: expected a number > 0"),
        (["sweep", str(spec), "--out", str(f)], "is a file, not a folder"),
        (["sweep", "/dev/zero", "--dry-run"], "a device, not a regular file"),
        (["hil", "--rig", "1.2.3"], "--rig: '1.2.3' is not HOST or HOST:PORT"),
        (["hil", "--max-time-jump", "-1"], "--max-time-jump: expected a number > 0"),
        (["hil", "--max-seq-jump", "0"], "--max-seq-jump: expected a number > 0"),
        (["hil", "--record", d, "--duration", "0.1"], "--record"),
        (["rig-emulator", "test2", "--duration", "nan"], "--duration"),
        (["export-ssp", "test2", d], "cannot write SSP package"),
        (["export-ssp", "/dev/zero", str(tmp / "x.ssp")], "a device, not a regular file"),
    ]


#: The battery's bad option values (exit code 2); the refused design is 4, the rest bad input 3.
_USAGE = {"--alpha: expected a finite number", "at most 1000", "factor must be a number > 0",
          "is not FIELD=COLUMN", "--connect-timeout: expected a number > 0",
          "--rig: '1.2.3' is not HOST or HOST:PORT", "--max-time-jump: expected a number > 0",
          "--max-seq-jump: expected a number > 0", "--duration"}


def _expected_code(needle: str) -> int:
    return EXIT_USAGE if needle in _USAGE else EXIT_DESIGN if needle == "" else EXIT_BAD_INPUT


def test_a_battery_of_bad_cli_input_gives_one_line_each(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str],
                                                        fmus: dict[str, Path]) -> None:
    for argv, needle in _battery(tmp_path):
        code = main(argv)
        err = capsys.readouterr().err
        assert code == _expected_code(needle), (argv, code, err)
        lines = [line for line in err.splitlines() if line.startswith("cosim: error: ")]
        assert len(lines) == 1 and needle in lines[0] and "Traceback" not in err, (argv, err)
