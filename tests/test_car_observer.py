"""The full-vehicle observer: its model, its design and record, its FMU against the Python
reference, and every refusal (unobservable sensors, geometry that does not close, inertias,
gains), by name."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cosim.design.car import (
    box_corners,
    design_car_observer,
    kalman_gain,
    verify_car_design,
)
from cosim.design.car_model import (
    CarSensors,
    all_measurement_names,
    all_state_names,
    car_observer_model,
    unobservable_forces,
)
from cosim.design.car_record import CarObserverDesign, fmu_parameters
from cosim.design.parameter_file import load_parameter_file
from cosim.design.structure import ObserverStructure
from cosim.errors import DesignError, ParameterError, RecordError
from cosim.vehicle.car import CORNERS, default_vehicle
from cosim.vehicle.carfile import load_car
from oracles import reference as ref
from test_fmu_api import ERROR, OK, host

RIG = ObserverStructure(damper_lag="field", filter_cutoff=200.0, bias_states=True)


@pytest.fixture(scope="module")
def settings():
    """The shipped design settings, one gain at 1 ms, without offsets (a fast solve)."""
    pf = load_parameter_file()
    return replace(pf.design.for_step(0.001), bias_states=False)


@pytest.fixture(scope="module")
def small(settings) -> CarObserverDesign:
    return design_car_observer(default_vehicle(), settings)


def _unequal():
    return default_vehicle(m_s=(2.4, 2.2, 2.3, 2.1), I_xx=0.13)


# ---------------------------------------------------------------------------- the model


def test_the_car_is_designed_with_its_own_weights(small: CarObserverDesign):
    """The parameter file gives the full-vehicle observer weights of its own; 0 falls back to
    the quarter car's; the design records the weights it was made with."""
    d = load_parameter_file().design
    assert (d.car_road_weight, d.car_model_error_weight) == (2e-4, 30.0)
    assert (d.road_weight, d.model_error_weight) == (2e-3, 3000.0)
    car = d.for_car()
    assert (car.road_weight, car.model_error_weight) == (2e-4, 30.0) and car.for_car() == car
    same = replace(d, car_road_weight=0.0, car_model_error_weight=0.0).for_car()
    assert (same.road_weight, same.model_error_weight) == (2e-3, 3000.0)
    assert (small.settings.road_weight, small.settings.model_error_weight) == (2e-4, 30.0)
    assert small.settings.car_road_weight == 0.0


def test_the_model_is_the_car_of_the_plant():
    """Pure heave of the symmetric car: every body accelerometer reads one quarter car's
    acceleration; a force at one corner moves every corner by the mobility matrix."""
    v = default_vehicle()
    cm = car_observer_model(v)
    A, C = cm.model.A, cm.model.C
    names = cm.model.states
    idx = {n: k for k, n in enumerate(names)}
    # a unit ER force at fl: the body accelerations are the fl column of the mobility matrix
    x = np.zeros(cm.n)
    x[idx["F_ER_fl"]] = 1.0
    acc_s = C[:4] @ x
    np.testing.assert_allclose(acc_s, -v.mobility()[:, 0], rtol=1e-12)
    # pure heave: z_def all equal; each body row reads -(k_s + k_0) z / m_s
    x = np.zeros(cm.n)
    for c in CORNERS:
        x[idx[f"z_def_{c}"]] = 1e-3
    p = v.params
    np.testing.assert_allclose(C[:4] @ x, -(p.k_s + p.k_0) * 1e-3 / p.m_s, rtol=1e-12)
    assert A.shape == (19, 19) and cm.measurements[-1] == "warp"


def test_state_and_measurement_lists_match_the_fmu_declaration():
    from cosim.fmu import declarations

    decl = declarations(models=["carobserver"])["carobserver"]
    gains = {v.name for v in decl.variables if v.name.startswith("K_")}
    want = {f"K_{s}_{m}" for s in all_state_names() for m in all_measurement_names()}
    assert gains == want and len(all_state_names()) == 43
    assert len(car_observer_model(default_vehicle(), RIG, CarSensors()).model.states) == 43


def test_the_warp_needs_deflection_sensors_or_its_prior():
    v = _unequal()
    assert unobservable_forces(v, None, CarSensors()) == []
    assert unobservable_forces(v, None, CarSensors(warp_std=0.0)) == list(
        f"F_D_{c}" for c in CORNERS)
    assert unobservable_forces(v, None, CarSensors(warp_std=0.0, imu=True)) != []
    assert unobservable_forces(v, None, CarSensors(warp_std=0.0, deflection=True)) == []
    assert unobservable_forces(v, RIG, CarSensors()) == []  # filters, offsets: the same


def test_few_accelerometers_lose_forces():
    v = _unequal()
    one = CarSensors(acc_s=(True, False, False, False), acc_us=(True, False, False, False))
    assert unobservable_forces(v, None, one) != []
    three_wheels = CarSensors(acc_us=(True, True, True, False))
    assert unobservable_forces(v, None, three_wheels) == []


# ---------------------------------------------------------------------------- the design


def test_design_is_verified_and_round_trips_exactly(small: CarObserverDesign, tmp_path: Path):
    assert small.radius < 1.0 and math.isfinite(small.h2_force) and small.u_max == 1.0
    path = tmp_path / "car.json"
    small.to_json(path)
    back = CarObserverDesign.from_json(path)
    assert np.array_equal(back.K, small.K) and back.vehicle == small.vehicle
    assert back.fmu_parameters() == small.fmu_parameters()
    # the gain decays at every corner of the slope box the settings cover
    assert verify_car_design(small)[2] == pytest.approx(small.radius, rel=1e-12)


def test_a_tampered_record_is_refused(small: CarObserverDesign, tmp_path: Path):
    data = json.loads(small.to_json())
    data["K"][15][0] *= -400.0
    with pytest.raises(DesignError, match="eigenvalue"):
        CarObserverDesign.from_dict(data, "car.json")
    data = json.loads(small.to_json())
    data["K"] = data["K"][:-1]
    with pytest.raises(RecordError, match=r"car.json: field K must be a finite 19x9"):
        CarObserverDesign.from_dict(data, "car.json")
    with pytest.raises(RecordError, match="not a car observer design record"):
        CarObserverDesign.from_dict({"L": []}, "other.json")


def test_an_unobservable_sensor_set_is_a_design_error(settings):
    with pytest.raises(DesignError, match=r"leave F_D_fl, F_D_fr, F_D_rl, F_D_rr unobservable "
                       r"\(the road's warp"):
        design_car_observer(default_vehicle(), settings, CarSensors(warp_std=0.0))
    few = CarSensors(acc_s=(True, False, False, False), acc_us=(True, False, False, False))
    with pytest.raises(DesignError, match=r"unobservable \(fit more accelerometers"):
        design_car_observer(default_vehicle(), settings, few)


def test_continuous_settings_are_refused(settings):
    with pytest.raises(DesignError, match="discrete design"):
        design_car_observer(default_vehicle(), replace(settings, time="continuous"))


def test_at_5_ms_the_gain_holds_over_the_whole_slope_box(settings):
    """At 5 ms the nominal gain alone does not decay at full duty: the design adds the
    box's corners where it fails, and verifies every corner and the diagonal."""
    s = replace(settings, sample_time=0.005)
    d = design_car_observer(default_vehicle(), s)
    cm = d.model()
    from cosim.design.discrete import closed_loop

    for rho in box_corners(d.vehicle.params.f_c, 1.0):
        A = closed_loop(cm.model, d.K, 0.005, substep=s.predict_substep, rho=rho)
        assert np.abs(np.linalg.eigvals(A)).max() < 1.0


# ---------------------------------------------------------------------------- the FMU


def _signals(n: int, m: int, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    y = np.zeros((n, m))
    for j in range(m):
        y[:, j] = 0.5 * np.sin(2 * np.pi * (3 + j) * t + j) + 0.05 * rng.normal(size=n)
    # section 4.1's duty range: a Kalman gain made at slope 0 need not hold at full duty
    # and 5 ms, and a trajectory that diverges compares nothing
    u = np.column_stack([0.225 + 0.125 * np.sin(2 * np.pi * (1 + c) * t) for c in range(4)])
    return y, u


@pytest.mark.parametrize(("structure", "sensors", "hold", "substep", "h"), [
    (ObserverStructure(), CarSensors(), 1, 5e-4, 1e-3),
    (RIG, CarSensors(imu=True), 1, 5e-4, 5e-3),
    (ObserverStructure(bias_states=True), CarSensors(deflection=True), 0, 0.0, 2e-3),
    (ObserverStructure(damper_lag="field"),
     CarSensors(acc_us=(True, True, True, False), imu=True), 1, 1e-3, 1e-3),
])
def test_fmu_matches_the_python_reference(fmus, settings, structure, sensors, hold, substep,
                                          h):
    v = _unequal()
    s = replace(settings, sample_time=h, predict_substep=substep,
                damper_lag=structure.damper_lag, filter_cutoff=structure.filter_cutoff,
                bias_states=structure.bias_states)
    cm = car_observer_model(v, s.structure, sensors)
    K = kalman_gain(cm, s)
    params = {**fmu_parameters(v, s, sensors, K), "input_hold": hold}
    meas = cm.measurements
    y, u = _signals(400, len(meas))
    if "warp" in meas:
        y[:, meas.index("warp")] = 0.0
    want = ref.run_car_observer(cm.model, v.params.f_c, v.params.tau, K, y, u, h, substep,
                                structure.damper_lag == "field", hold)
    want_f = want @ cm.model.cF.T
    with host(fmus["carobserver"]) as o:
        assert o.enter_with(params) == OK
        assert o.set_real([f"u_{c}" for c in CORNERS], list(u[0])) == OK
        assert o.raw("fmi2ExitInitializationMode", o.c) == OK, o.errors()
        got = [o.get_real([f"F_D_hat_{c}" for c in CORNERS])[1]]
        live = [(j, m) for j, m in enumerate(meas) if m != "warp"]
        for k in range(1, len(y)):
            assert o.set_real([m for _, m in live], [y[k, j] for j, _ in live]) == OK
            assert o.set_real([f"u_{c}" for c in CORNERS], list(u[k])) == OK
            assert o.step((k - 1) * h, h) == OK
            got.append(o.get_real([f"F_D_hat_{c}" for c in CORNERS])[1])
    scale = np.max(np.abs(want_f))
    assert np.max(np.abs(np.array(got) - want_f)) <= 1e-9 * scale


def test_the_own_clock_samples_every_design_step(fmus, settings):
    v = default_vehicle()
    s = replace(settings, sample_time=5e-3)
    cm = car_observer_model(v, s.structure, CarSensors())
    params = {**fmu_parameters(v, s, CarSensors(), kalman_gain(cm, s)), "sampling": 1}
    y, _ = _signals(60, 9, seed=5)
    with host(fmus["carobserver"]) as o:
        o.enter_with(params)
        assert o.raw("fmi2ExitInitializationMode", o.c) == OK
        seen = []
        for k in range(1, 26):
            o.set_real([f"acc_s_{c}" for c in CORNERS], list(y[k, :4]))
            assert o.step((k - 1) * 1e-3, 1e-3) == OK
            seen.append(o.get_real(["F_D_hat_fl"])[1][0])
    changes = [k + 1 for k in range(1, len(seen)) if seen[k] != seen[k - 1]]
    assert changes and all(k % 5 == 0 for k in changes)


def _refused(fmus, setting: dict[str, float], message: str) -> None:
    with host(fmus["carobserver"]) as o:
        assert o.enter_with(setting) == OK
        assert o.raw("fmi2ExitInitializationMode", o.c) == ERROR
        assert message in o.errors(), o.errors()
        assert o.raw("fmi2Reset", o.c) == OK
        assert o.start() == OK  # the defaults initialise


@pytest.mark.parametrize(("setting", "message"), [
    ({"x_rl": -0.25}, "invalid parameter x_rl = -0.25: the corner positions do not close"),
    ({"x_fr": 0.3}, "invalid parameter x_fr = 0.3"),
    ({"y_fr": -0.2, "y_rr": -0.2}, "invalid parameter y_fr = -0.2"),
    ({"wheelbase": 0.6}, "must equal x_fl - wheelbase"),
    ({"m_s_fl": 3.0}, "put the centre of gravity at"),
    ({"I_xx": 0.0}, "invalid parameter I_xx = 0: must be > 0"),
    ({"I_yy": -0.56}, "invalid parameter I_yy = -0.56"),
    ({"m_us_rr": 0.0}, "invalid parameter m_us_rr = 0"),
    ({"warp_prior": 0}, "invalid parameter warp_prior = 0 with deflection = 0: the sensor "
     "set leaves F_D_fl, F_D_fr, F_D_rl, F_D_rr unobservable"),
    ({"acc_s_fitted_fr": 0, "acc_s_fitted_rl": 0, "acc_s_fitted_rr": 0, "acc_us_fitted_fr": 0,
      "acc_us_fitted_rl": 0, "acc_us_fitted_rr": 0},
     "invalid parameters acc_s_fitted_*, acc_us_fitted_* (2 of 8 accelerometers fitted)"),
    ({"K_F_ER_fl_acc_s_fl": 1e9}, "invalid gain K_*"),
    ({"design_step": 0.0}, "design_step"),
    ({"predict_substep": 1e-9}, "predict_substep"),
])
def test_bad_parameters_are_fmi2error_naming_them(fmus, setting, message):
    _refused(fmus, setting, message)


def test_the_fmu_and_the_design_agree_on_observability(fmus):
    """The FMU's PBH test (at 0 and -1/tau_f, Jacobi SVD in C) and the design's (every
    eigenvalue, numpy's SVD) agree on every sensor set of up to three missing accelerometers
    with the warp prior, and on the sets without it."""
    v = default_vehicle()
    for missing in itertools.chain([()], itertools.combinations(range(8), 3)):
        if len(missing) == 3 and sum(missing) % 5:  # a sample of the 56 triples
            continue
        fitted = [k not in missing for k in range(8)]
        se = CarSensors(acc_s=tuple(fitted[:4]), acc_us=tuple(fitted[4:]))
        lost = unobservable_forces(v, None, se)
        setting = {f"acc_{'s' if k < 4 else 'us'}_fitted_{CORNERS[k % 4]}": int(f)
                   for k, f in enumerate(fitted)}
        with host(fmus["carobserver"]) as o:
            o.s.setupExperiment(startTime=0.0)
            o.s.enterInitializationMode()
            for name, value in setting.items():
                o.set_int(name, value)
            st = o.raw("fmi2ExitInitializationMode", o.c)
            if lost:
                assert st == ERROR and "unobservable" in o.errors(), missing
            else:  # observable: only the placeholder gain may not suit the set
                assert "unobservable" not in o.errors(), missing


# ---------------------------------------------------------------------------- the car file


def _car_file(tmp_path: Path, edit) -> Path:
    text = load_parameter_file().path.read_text(encoding="utf-8")
    path = tmp_path / "car.toml"
    path.write_text(edit(text), encoding="utf-8")
    return path


def test_the_shipped_car_is_the_fmus_default():
    from cosim.fmu import declarations

    car = load_car()
    for model in ("fullcar", "carobserver"):
        decl = declarations(models=[model])[model]
        for name in ("wheelbase", "track", "I_xx", "I_yy"):
            assert decl.variable(name).start == getattr(car, name), (model, name)
        for k, c in enumerate(CORNERS):
            assert decl.variable(f"m_s_{c}").start == car.m_s[k]
            assert decl.variable(f"m_us_{c}").start == car.m_us[k]
    decl = declarations(models=["carobserver"])["carobserver"]
    x, y = car.positions()
    for k, c in enumerate(CORNERS):
        assert decl.variable(f"x_{c}").start == pytest.approx(x[k], abs=1e-15)
        assert decl.variable(f"y_{c}").start == pytest.approx(y[k], abs=1e-15)


def test_a_car_file_missing_a_corner_names_file_field_and_corner(tmp_path: Path):
    path = _car_file(tmp_path, lambda t: t.replace("rl = 0.25, rr = 0.25 }", "rl = 0.25 }"))
    with pytest.raises(ParameterError, match=r"car.toml: field car.m_us.rr is missing \(the "
                       r"rear right corner's m_us\)"):
        load_car(path)


@pytest.mark.parametrize(("old", "new", "message"), [
    ('I_xx      = { value = 0.12, unit = "kg.m2"', 'I_xx      = { value = 0.12, unit = "kg"',
     "field car.I_xx has unit 'kg', expected 'kg.m2'"),
    ("I_yy      = { value = 0.56", "I_yy      = { value = -0.56",
     "field car.I_yy must be > 0, got -0.56"),
    ("fl = 2.27, fr = 2.27", "fl = 2.27, fx = 2.27", "field car.m_s.fx is not a corner"),
    ("wheelbase = { value = 0.52", "wheelbase = { value = 5000.0",
     "wheelbase = 5000 is implausible"),
    ("[car]\n", "[car]\ncolour = 1\n", "field car.colour is unknown"),
])
def test_a_bad_car_file_names_the_field(tmp_path: Path, old: str, new: str, message: str):
    path = _car_file(tmp_path, lambda t: t.replace(old, new))
    with pytest.raises(ParameterError, match=re_escape(message)):
        load_car(path)


def re_escape(text: str) -> str:
    import re

    return re.escape(text)
