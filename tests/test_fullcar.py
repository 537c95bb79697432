"""Four corners: the car scenarios, four observers on the FullVehiclePlant beside their
quarter cars, the table its guide quotes, bad wiring and bad files, the CLI, and the
four-instance run exported as SSP and run by libcosim."""

from __future__ import annotations

import dataclasses
import math
import re
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.errors import EXIT_BAD_INPUT, EXIT_USAGE
from cosim.experiments.scenario import ScenarioError
from cosim.fullcar.experiment import (
    car_designs,
    car_force_hat,
    car_system,
    check_wiring,
    run_car,
    scenario_car_design,
)
from cosim.fullcar.scenario import (
    SHIPPED,
    CarScenario,
    is_car_scenario,
    load_car_scenario,
    shipped_car_scenarios,
)
from cosim.fullcar.table import (
    TARGET_SCENARIOS,
    ScenarioRun,
    format_table,
    format_targets,
    run_table,
    targets,
    write_table,
)
from cosim.master import Component, CoSimulation, System, SystemDefinitionError, simulate
from cosim.vehicle.car import CORNERS

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "fullcar.md"


@pytest.fixture(scope="module")
def table(fmus: dict[str, Path], monkeypatch_module: pytest.MonkeyPatch) -> list[ScenarioRun]:
    """Every shipped four-corner scenario with its quarter cars (the table of docs/fullcar.md)."""
    import cosim.fullcar.table

    monkeypatch_module.setattr(cosim.fullcar.table, "ensure_fmus", lambda *a, **k: fmus)
    return run_table()


@pytest.fixture(scope="module")
def monkeypatch_module() -> Iterator[pytest.MonkeyPatch]:
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


def _rows(runs: list[ScenarioRun]) -> dict[tuple[str, str], object]:
    return {(r.scenario, r.corner): r for run in runs for r in run.rows}


# --------------------------------------------------------------------------- scenarios


def test_shipped_scenarios_make_four_corners() -> None:
    assert [p.stem for p in shipped_car_scenarios()] == list(SHIPPED)
    for path in shipped_car_scenarios():
        sc = load_car_scenario(path.stem)
        assert is_car_scenario(path.stem) and not is_car_scenario("test2")
        assert [c.name for c in sc.corners] == [f"{sc.name}_{c}" for c in CORNERS]
        delays = [c.road["delay"] for c in sc.corners]
        assert delays[:2] == [0.0, 0.0] and delays[2] == delays[3] == sc.delay
        seeds = [c.plant["noise_seed"] for c in sc.corners]
        assert seeds == [seeds[0] + k for k in range(4)]  # FullVehiclePlant's corner noise
        assert sc.plant_parameters()["noise_seed"] == seeds[0]
        if sc.base.road_profile == "iso":
            assert [c.road["track"] for c in sc.corners] == [0, 1, 0, 1]
            assert sc.delay == pytest.approx(sc.vehicle.wheelbase / sc.base.road["speed"])
        if sc.sides != "both":
            counts = [c.road["bump_count"] for c in sc.corners]
            hit = 0 if sc.sides == "left" else 1
            assert [n > 0 for n in counts] == [k % 2 == hit for k in range(4)]
        if sc.base.pwm["mode"] == 1:
            assert [c.pwm["seed"] for c in sc.corners] == [sc.base.pwm["seed"] + k
                                                          for k in range(4)]
    assert load_car_scenario("car_heave").delay == 0.0
    assert load_car_scenario("car_pitch").delay == pytest.approx(0.52 / 4.0)


@pytest.mark.parametrize(("overrides", "message"), [
    ({"vehicle.wheelbase": -0.5}, "vehicle.wheelbase: expected a length > 0"),
    ({"vehicle.I_xx": 0.0}, "vehicle.I_xx: expected an inertia > 0"),
    ({"vehicle.m_s": [2.27, 0.0, 2.27, 2.27]}, "vehicle.m_s: expected a mass > 0"),
    ({"vehicle.m_us": [0.25, 0.25]}, "vehicle.m_us: expected a list of 4 masses"),
    ({"vehicle.mass": 9.0}, "vehicle.mass: expected one of the known fields"),
    ({"plant.params": {"m_s": 2.5}, "vehicle.m_s": [2.3] * 4}, "vehicle.m_s: expected no "
     "value beside plant.params.m_s"),
    ({"road.sides": "top"}, "road.sides: expected one of"),
    ({"road.rear_delay": 0.1}, "road.speed: expected either road.speed"),
    ({"plant.x0": [0.001, 0.0, 0.0, 0.0, 0.0]}, "plant.x0: expected [0, 0, 0, 0, 0]"),
    ({"scenario.kind": "quarter"}, "scenario.kind: expected 'four-corners'"),
    ({"road.bump_height": -0.01}, "road.bump_height: expected a number > 0"),
    ({"scenario.sample_time": 0.0015}, "scenario.sample_time: expected a whole multiple"),
    ({"plant.vehicle": {"I_yy": -1.0}}, "plant.vehicle.I_yy: expected an inertia > 0"),
    ({"plant.vehicle": {"colour": 1}}, "plant.vehicle.colour: expected one of the known"),
])
def test_bad_car_files_name_the_file_and_field(overrides: dict[str, object],
                                               message: str) -> None:
    with pytest.raises(ScenarioError) as err:
        load_car_scenario("car_pitch", overrides)
    assert "car_pitch.toml: field " in str(err.value) and message in str(err.value)


def test_implausible_car_values_name_the_file_and_corner() -> None:
    """Beyond sign, the corner masses take Table 1's plausibility and the geometry its own: a
    1e-9 kg wheel made the corner's observer design fail with a traceback."""
    with pytest.raises(ScenarioError, match=r"car_pitch.toml: \[vehicle\] m_us_fl = 1e-09 is "
                       r"implausible: outside \[0.001, 2000\] kg"):
        load_car_scenario("car_pitch", {"vehicle.m_us": [1e-9, 0.25, 0.25, 0.25]})
    with pytest.raises(ScenarioError, match=r"\[vehicle\] wheelbase = 1e\+12 is implausible"):
        load_car_scenario("car_pitch", {"vehicle.wheelbase": 1e12})


def test_iso_car_files_reject_bump_fields() -> None:
    with pytest.raises(ScenarioError, match=r"road\.sides: expected 'both' with an ISO road"):
        load_car_scenario("car_rough", {"road.sides": "left"})
    with pytest.raises(ScenarioError, match=r"road\.coherence_decay"):
        load_car_scenario("car_pitch", {"road.coherence_decay": 1.0})
    sc = load_car_scenario("car_rough", {"road.coherence_decay": 0.0})
    assert sc.corners[1].road["coherence_decay"] == 0.0


def test_per_corner_masses_reach_plant_and_observers() -> None:
    sc = load_car_scenario("car_rough", {"vehicle.m_s": [2.0, 2.2, 2.4, 2.6]})
    assert [c.params.m_s for c in sc.corners] == [2.0, 2.2, 2.4, 2.6]  # the QoV designs
    assert [c.plant["m_s"] for c in sc.corners] == [2.0, 2.2, 2.4, 2.6]  # quarter cars
    assert sc.plant_parameters()["m_s_rr"] == 2.6
    x, _ = sc.vehicle.positions()  # heavier rear: the centre of gravity moves back
    assert x[0] > sc.vehicle.wheelbase / 2 and sum(np.array(sc.vehicle.m_s) * x) == (
        pytest.approx(0.0, abs=1e-12))
    rig = load_car_scenario("car_rough", {"plant.params": {"m_s": 2.5}})
    assert [c.plant_params.m_s for c in rig.corners] == [2.5] * 4  # the plant deviates
    assert [c.params.m_s for c in rig.corners] == [2.27] * 4  # the observers keep Table 1


# --------------------------------------------------------------------------- the table


def test_heave_is_exactly_the_quarter_car(table: list[ScenarioRun]) -> None:
    """In-phase bumps under every wheel: the symmetric car only heaves, and each corner's
    observer scores as on its quarter car (same road, duty and noise)."""
    rows = _rows(table)
    for c in CORNERS:
        r = rows["car_heave", c]
        assert r.esr_car == pytest.approx(r.esr_quarter, rel=1e-6)
        assert r.nrmse_car == pytest.approx(r.nrmse_quarter, rel=1e-6)
    heave = next(run for run in table if run.scenario.name == "car_heave")
    assert heave.body["theta"] < 1e-9 and heave.body["phi"] < 1e-9


def test_the_quarter_car_assumption_costs_what_the_readme_says(
        table: list[ScenarioRun]) -> None:
    rows = _rows(table)
    ratio = {k: r.ratio for k, r in rows.items()}
    # bumps across the road pitch the body: about 1.2x at every corner
    for c in CORNERS:
        assert 1.1 < ratio["car_pitch", c] < 2.5
    # the rough road: every corner 20x or more; one-sided events 3x or more where the bump is
    for scen in ("car_rough", "car_rough_random"):
        assert min(ratio[scen, c] for c in CORNERS) > 20
    assert min(ratio["car_bumps_left", c] for c in ("fl", "rl")) > 3
    assert min(ratio["car_potholes_right", c] for c in ("fr", "rr")) > 15
    # the corners whose wheels roll on a level road: no quarter-car value, the car's damper
    # still works (the body rolls) and its observer misreads it
    for scen, corners in (("car_bumps_left", ("fr", "rr")), ("car_potholes_right",
                                                             ("fl", "rl"))):
        for c in corners:
            assert math.isnan(rows[scen, c].esr_quarter) and rows[scen, c].esr_car > 0.2


def test_the_full_vehicle_observer_holds_what_the_readme_says(
        table: list[ScenarioRun]) -> None:
    """One design for the coupled car: within 1.5x of the quarter car on the pitch
    sequence and both rough roads, every ESR <= 0.10 there; better than the per-corner
    observers everywhere, and the level side read within 11 % NRMSE (not the 2 % asked)."""
    rows = _rows(table)
    for scen in ("car_pitch", "car_rough_random", "car_rough"):
        for c in CORNERS:
            r = rows[scen, c]
            assert r.esr_full <= 0.10 and r.ratio_full <= 1.5, (scen, c, r.ratio_full)
    assert max(rows["car_rough", c].ratio_full for c in CORNERS) > 1.0
    for (scen, c), r in rows.items():
        assert r.esr_full < r.esr_car, (scen, c)
    for scen, corners in (("car_bumps_left", ("fr", "rr")), ("car_potholes_right",
                                                             ("fl", "rl"))):
        for c in corners:
            assert 0.02 < rows[scen, c].nrmse_full < 0.11


def test_the_warp_is_what_the_full_vehicle_observer_misses(table: list[ScenarioRun]) -> None:
    """On car_rough the error of the four forces' warp combination (+, -, -, +) is the
    largest: the body's accelerations see only heave, pitch and roll."""
    run = next(r for r in table if r.scenario.name == "car_rough")
    data = run.car.result
    mask = data["time"] >= run.scenario.metric_start
    err = np.column_stack([data[car_force_hat(c)][mask] - data[f"plant.F_D_{c}"][mask]
                           for c in CORNERS])
    modes = {"heave": (1, 1, 1, 1), "pitch": (1, 1, -1, -1), "roll": (1, -1, 1, -1),
             "warp": (1, -1, -1, 1)}
    rms = {k: float(np.sqrt(np.mean((err @ (np.array(w) / 2.0)) ** 2)))
           for k, w in modes.items()}
    assert rms["warp"] == pytest.approx(0.32, abs=0.01)
    assert max(rms[k] for k in ("heave", "pitch", "roll")) < 0.13 < 2 * 0.13 < rms["warp"]
    split = run.car.modes["full-vehicle"]  # the report's split is this one
    assert {k: e for k, (e, _) in split.items()} == pytest.approx(rms, rel=1e-12)
    assert set(run.car.modes) == {"per-corner", "full-vehicle"}


def test_the_table_files_follow_the_naming_rule(table: list[ScenarioRun],
                                                tmp_path: Path) -> None:
    md, csv_path, modes = write_table(table, tmp_path)
    assert (md.name, csv_path.name, modes.name) == ("fullcar.md", "fullcar.csv",
                                                    "fullcar_modes.csv")
    header = csv_path.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert [c for c in header if "esr" in c or "nrmse" in c] == [
        "esr_quarter_car", "esr_car", "esr_ratio", "nrmse_quarter_car", "nrmse_car",
        "esr_full_vehicle", "esr_full_ratio", "nrmse_full_vehicle"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fullcar.csv", "fullcar.md",
                                                          "fullcar_modes.csv"]
    rows = modes.read_text(encoding="utf-8").splitlines()
    assert rows[0] == "case,estimator,mode,rms_error_N,rms_force_N"
    assert len(rows) == 1 + 4 * sum(len(r.car.modes) for r in table)


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _same_printed(got: str, quoted: str) -> bool:
    """Two printed cells agree: equal text, or numbers within one unit of their last digit
    (a value on a rounding boundary prints either way under another BLAS kernel)."""
    if got == quoted:
        return True
    unit = re.compile(r"^(-?\d+\.(\d+))( ?[×%])?$")
    a, b = unit.match(got), unit.match(quoted)
    if not (a and b and a.group(3) == b.group(3) and len(a.group(2)) == len(b.group(2))):
        return False
    return abs(float(a.group(1)) - float(b.group(1))) <= 1.5 * 10.0 ** -len(a.group(2))


def test_the_guide_quotes_the_table(table: list[ScenarioRun]) -> None:
    """Every row of the table is in the guide, cell for cell."""
    def key(cells: list[str]) -> tuple[object, ...]:
        return (*cells[:2], len(cells))

    text = GUIDE.read_text(encoding="utf-8")
    rows = {key(_cells(line)): _cells(line) for line in text.splitlines()
            if line.startswith("|")}
    for line in format_table(table).splitlines():
        if not line.startswith("|"):
            assert line in text, line
            continue
        got = _cells(line)
        quoted = rows.get(key(got))
        assert quoted is not None, line
        assert all(_same_printed(g, q) for g, q in zip(got, quoted, strict=True)), line


# --------------------------------------------------------------------------- wiring


def test_a_corner_wired_twice_is_a_system_definition_error(fmus: dict[str, Path]) -> None:
    with pytest.raises(SystemDefinitionError, match=r"corner fl is wired twice: observer_fl "
                       r"and extra would both read plant.acc_s_fl"):
        check_wiring({"observer_fl": "fl", "extra": "fl"})
    with pytest.raises(SystemDefinitionError, match="observer instance obs: unknown corner"):
        check_wiring({"obs": "front"})
    with pytest.raises(SystemDefinitionError, match="'road_fl': the name is taken"):
        check_wiring({"road_fl": "fl"})
    # a plant input wired from two roads: the master names the input and both wires
    sc = load_car_scenario("car_pitch")
    system = car_system(sc, car_designs(sc), fmus)
    twice = dataclasses.replace(system, connections=(
        *system.connections, *System.build([], ["road_rl.z_r -> plant.z_r_fl"], [], stop=1.0,
                                           step=1e-3).connections))
    with pytest.raises(SystemDefinitionError, match=r"input plant.z_r_fl is driven twice "
                       r"\(road_fl.z_r -> plant.z_r_fl and road_rl.z_r -> plant.z_r_fl\)"):
        CoSimulation(twice)


def test_inconsistent_geometry_fails_at_initialisation_naming_instance_and_variable(
        fmus: dict[str, Path]) -> None:
    from cosim.master import CosimError

    sc = load_car_scenario("car_pitch")
    system = car_system(sc, car_designs(sc), fmus)
    comps = tuple(Component(c.name, c.path, {**c.parameters, "I_yy": -0.56})
                  if c.name == "plant" else c for c in system.components)
    with pytest.raises(CosimError, match=r"instance plant \(FullVehiclePlant.fmu\): "
                       r"fmi2ExitInitializationMode returned fmi2Error.*I_yy = -0.56"):
        simulate(dataclasses.replace(system, components=comps), progress=False)


def test_two_observed_corners(fmus: dict[str, Path]) -> None:
    """Observers on two corners only, under names of the caller's choice."""
    res = run_car(_short(load_car_scenario("car_pitch")), fmus=fmus,
                  observers={"front": "fl", "back": "rr"})
    assert set(res.esr) == {"fl", "rr"} and "front.F_D_hat" in res.result.names


# --------------------------------------------------------------------------- CLI


def test_cosim_run_takes_a_four_corner_scenario(fmus: dict[str, Path], tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    import cosim.experiments.experiment

    monkeypatch.setattr(cosim.experiments.experiment, "ensure_fmus", lambda *a, **k: fmus)
    out = tmp_path / "run"
    assert main(["run", "car_heave", "--out", str(out), "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "14 FMU instances" in text and "ESR quarter car" in text
    assert "ESR full-vehicle" in text
    for c in CORNERS:
        assert f"\n  {c} " in text
    assert (out / "car_heave.csv").is_file()
    assert main(["run", "car_heave", "--realtime"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.startswith("cosim: error: car_heave: --realtime") and err.count("\n") == 1
    assert main(["fullcar", "nonexistent_car"]) == EXIT_BAD_INPUT
    assert "not found" in capsys.readouterr().err


# --------------------------------------------------------------------------- SSP, libcosim


def _short(sc: CarScenario, duration: float = 2.0) -> CarScenario:
    """The scenario cut to ``duration``, its bumps moved inside (0.3 s, 0.8 s, ...)."""
    corners = tuple(dataclasses.replace(
        c, duration=duration,
        road={**c.road, "bump_start": 0.3, "bump_spacing": 0.5} if "bump_start" in c.road
        else c.road) for c in sc.corners)
    return dataclasses.replace(sc, corners=corners)


def test_four_observers_run_in_libcosim_through_the_ssp_export(
        fmus: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import cosim.experiments.experiment
    from cosim.master.ssp import export_ssp, read_step
    from test_ssp import _libcosim_series

    sc = _short(load_car_scenario("car_bumps_left"))
    system = car_system(sc, car_designs(sc), fmus, algorithm="jacobi",
                        car_design=scenario_car_design(sc))
    assert len(system.components) == 14
    ssp = export_ssp(system, tmp_path / "car.ssp", name=sc.name)
    ours = simulate(system, "jacobi", progress=False)
    names = tuple(f"observer_{c}.F_D_hat" for c in CORNERS) + tuple(
        f"plant.F_D_{c}" for c in CORNERS) + tuple(car_force_hat(c) for c in CORNERS)
    lc = _libcosim_series(ssp, system, names)
    for name in names:
        ref = ours[name]
        assert np.abs(lc[name] - ref).max() <= 1e-9 * np.abs(ref).max(), name
    assert np.abs(ours["plant.F_D_fr"]).max() > 0.1  # the level side's damper works too
    # cosim export-ssp takes the four-corner scenario (the CLI's export)
    monkeypatch.setattr(cosim.experiments.experiment, "ensure_fmus", lambda *a, **k: fmus)
    out = tmp_path / "cli.ssp"
    assert main(["export-ssp", "car_pitch", str(out)]) == 0 and read_step(out) == 0.001
    with zipfile.ZipFile(out) as zf:
        assert sorted(zf.namelist()) == ["SystemStructure.ssd",
                                         "resources/FullVehicleObserver.fmu",
                                         "resources/FullVehiclePlant.fmu",
                                         "resources/HinfObserver.fmu",
                                         "resources/PwmSignal.fmu", "resources/RoadProfile.fmu"]


def test_the_targets_are_tallied_from_the_rows(table: list[ScenarioRun]) -> None:
    """The table's targets line counts what the rows say: every corner of the rated
    scenarios within 0.10 and 1.5x, and each level-side corner against 2 % NRMSE."""
    rows = _rows(table)
    rated = [rows[s, c] for s in TARGET_SCENARIOS for c in CORNERS]
    level = [r for r in rows.values() if math.isnan(r.esr_quarter)]
    t = targets(table)
    assert t["ratio"] == (sum(r.esr_full <= 0.10 and r.ratio_full <= 1.5 for r in rated), 12)
    assert t["level"] == (sum(r.nrmse_full <= 0.02 for r in level), 4)
    assert format_targets(table) in format_table(table)
    heave = [r for r in table if r.scenario.name == "car_heave"]
    assert targets(heave) == {"ratio": (0, 0), "level": (0, 0)}
    assert format_targets(heave).count("none in these scenarios") == 2
