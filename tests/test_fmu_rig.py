"""The rig FMUs against their Python references: QoVPlant's realism options, SensorChain and
the structured HinfObserver (continuous and discrete gains)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cosim.design.observer_model import ObserverStructure, gain_names, observer_model
from cosim.fmu import declarations
from cosim.vehicle.dampers import plant_defaults
from cosim.vehicle.params import load_parameters
from fmu_host import enter, rel_error, slave, start
from oracles import reference as ref
from oracles import rig_reference as rref


def test_hysteretic_defaults_are_table1_scaled() -> None:
    """QoVPlant's Bouc-Wen and Spencer defaults are the documented rescaling of Table 1."""
    decl = declarations(models=["qov"])["qov"]
    for name, value in plant_defaults(load_parameters()).items():
        assert decl.variable(name).start == pytest.approx(value, rel=1e-12), name


PLANT_CASES = {
    "tanh, lag on the field": {"damper_model": 0, "damper_lag": 1},
    "bouc-wen": {"damper_model": 1, "damper_lag": 1},
    "bouc-wen, lag on the force": {"damper_model": 1, "damper_lag": 0},
    "spencer": {"damper_model": 2, "damper_lag": 1},
    "tanh, lift-off": {"damper_model": 0, "damper_lag": 0, "tyre_liftoff": 1},
}


@pytest.mark.parametrize("case", list(PLANT_CASES))
def test_plant_realism_matches_solve_ivp(fmus: dict[str, Path], tmp_path: Path,
                                         case: str) -> None:
    p = load_parameters()
    opts = {"damper_model": 0, "damper_lag": 0, "tyre_liftoff": 0, "g": 9.80665,
            **plant_defaults(p), **PLANT_CASES[case]}
    h, n = 1e-3, 400
    times = h * np.arange(n + 1)
    # a 1.5 cm pothole (the wheel leaves the road with lift-off) and a duty sequence
    dz_r = np.array([-ref.bumps(t, 0.015, 0.05, 1, 1.0, 0.1)[1] for t in times])
    u = np.array([ref.pwm(t, mode=1, hold=0.1, seed=3) for t in times])
    names = ["F_D", "F_ER", "F_tyre", "z_def", "dz_def", "acc_s_clean", "acc_us_clean", "u_eff"]
    got = {k: np.empty(n + 1) for k in names}
    ints = {k: int(opts[k]) for k in ("damper_model", "damper_lag", "tyre_liftoff")}
    ints["road_input"] = 1
    reals = {k: v for k, v in opts.items() if k not in ints}
    with slave(fmus["qov"], tmp_path) as (s, vr):
        reals.update(u=u[0], dz_r=dz_r[0], noise_std_s=0.0, noise_std_us=0.0)
        start(s, vr, reals, ints)
        out = [vr[k] for k in names]
        got_rows = [s.getReal(out)]
        for k in range(n):
            s.doStep(times[k], h)
            s.setReal([vr["dz_r"], vr["u"]], [dz_r[k + 1], u[k + 1]])
            got_rows.append(s.getReal(out))
    arr = np.array(got_rows)
    for j, k in enumerate(names):
        got[k] = arr[:, j]
    want = rref.run_rig_plant(p, opts, times, dz_r, u)
    if opts["tyre_liftoff"]:
        assert np.min(want["F_tyre"]) == pytest.approx(-(p.m_s + p.m_us) * 9.80665)
    # the contact force has a kink where the wheel leaves or meets the road: RK4 loses its
    # order inside such a sub-step, hence the looser bound with lift-off
    tol = 5e-5 if opts["tyre_liftoff"] else 2e-6
    for k in names:
        err = rel_error(got[k], want[k])
        print(f"{case} {k}: relative error {err:.2e}")
        assert err < tol, (k, err)


def test_plant_rejects_bad_realism_parameters(fmus: dict[str, Path], tmp_path: Path) -> None:
    bad = [({"damper_model": 3}, {}), ({"damper_lag": 2}, {}),
           ({"damper_model": 2, "damper_lag": 0}, {}), ({"tyre_liftoff": 2}, {}),
           ({}, {"bw_A": 0.0}), ({}, {"bw_gamma": 2e8}), ({}, {"sp_c1a": -1.0}),
           ({}, {"g": 0.0})]
    for ints, reals in bad:
        with slave(fmus["qov"], tmp_path, "bad") as (s, vr):
            enter(s, vr, reals, ints)
            with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
                s.exitInitializationMode()


SENSOR_CASES = {
    "filter": {},
    "filter, held input": {"input_hold": 0},
    "filter, delay, bias, noise, ADC": {"delay": 0.0023, "bias": 0.05, "noise_std": 0.1,
                                        "noise_seed": 7, "adc": 1, "adc_bits": 10,
                                        "adc_range": 4.0},
    "no filter, delay": {"filter": 0, "delay": 0.002},
    "no filter": {"filter": 0, "noise_std": 0.2},
    "scale factor 3 % high, noise": {"scale": 1.03, "noise_std": 0.1},
}


@pytest.mark.parametrize("case", list(SENSOR_CASES))
def test_sensor_chain_matches_reference(fmus: dict[str, Path], tmp_path: Path,
                                        case: str) -> None:
    opts = SENSOR_CASES[case]
    rng = np.random.default_rng(3)
    hs = rng.choice([5e-4, 1e-3, 2e-3], size=300)
    times = np.concatenate([[0.0], np.cumsum(hs)])
    a = 3.0 * np.sin(2 * np.pi * 30 * times) + np.where(times > 0.1, 2.0, 0.0)
    ints = {k: v for k, v in opts.items() if k in ("filter", "noise_seed", "adc", "adc_bits",
                                                  "input_hold")}
    reals = {k: v for k, v in opts.items() if k not in ints}
    hold = opts.get("input_hold", 1)
    got = []
    with slave(fmus["sensor"], tmp_path) as (s, vr):
        start(s, vr, {**reals, "a": a[0]}, ints)
        got.append(s.getReal([vr["y"], vr["y_analog"]]))
        for k in range(len(hs)):
            s.setReal([vr["a"]], [a[k + 1] if hold == 1 else a[k]])
            s.doStep(times[k], hs[k])
            if hold == 0:
                s.setReal([vr["a"]], [a[k + 1]])
            got.append(s.getReal([vr["y"], vr["y_analog"]]))
    got_a = np.array(got)
    want = rref.run_sensor_chain(times, a, filter_=opts.get("filter", 1),
                                 **{k: v for k, v in opts.items() if k != "filter"})
    assert rel_error(got_a[:, 1], want["y_analog"]) < 1e-12
    if opts.get("adc"):  # quantised: equal up to a level where rounding ties differ
        q = 2 * opts["adc_range"] / 2 ** opts["adc_bits"]
        assert np.max(np.abs(got_a[:, 0] - want["y"])) <= q * (1 + 1e-9)
        assert np.mean(got_a[:, 0] == want["y"]) > 0.99
        assert np.max(got_a[:, 0]) <= opts["adc_range"]  # clipped
    else:
        assert rel_error(got_a[:, 0], want["y"]) < 1e-12


def test_sensor_chain_rejects_bad_parameters(fmus: dict[str, Path], tmp_path: Path) -> None:
    bad = [({"cutoff": 0.0}, {}), ({"cutoff": -5.0}, {}), ({"adc_range": 0.0}, {}),
           ({"delay": -1e-3}, {}), ({}, {"adc_bits": 0}), ({}, {"adc_bits": 33}),
           ({"damping": 0.0}, {}), ({}, {"filter": 2})]
    for reals, ints in bad:
        with slave(fmus["sensor"], tmp_path, "bad") as (s, vr):
            enter(s, vr, reals, ints)
            with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
                s.exitInitializationMode()


def _stable_gain(structure: ObserverStructure, design_step: float) -> np.ndarray:
    """A stabilising gain for the structure: Kalman (discrete) or pole placement."""
    from scipy.linalg import expm as _expm
    from scipy.linalg import solve_continuous_are, solve_discrete_are

    m = observer_model(load_parameters(), structure)
    Q = m.G @ np.diag([1e-3] + [1e2] + [1e-2] * (m.G.shape[1] - 2)) @ m.G.T + 1e-9 * np.eye(m.n)
    R = np.diag([0.01, 0.01])
    if design_step > 0:
        ad = _expm(m.A * design_step)
        P = solve_discrete_are(ad.T, m.C.T, Q * design_step, R)
        K = P @ m.C.T @ np.linalg.inv(m.C @ P @ m.C.T + R)
        return K / design_step
    P = solve_continuous_are(m.A.T, m.C.T, Q, R * 1e-3)
    return P @ m.C.T @ np.linalg.inv(R * 1e-3)


OBSERVER_CASES = {
    "paper structure, continuous": (ObserverStructure(), 0.0, 1),
    "field lag, filter, bias, continuous": (
        ObserverStructure(damper_lag="field", filter_cutoff=200.0, bias_states=True), 0.0, 1),
    "paper structure, discrete 5 ms": (ObserverStructure(), 5e-3, 1),
    "field lag, filter, bias, discrete 5 ms": (
        ObserverStructure(damper_lag="field", filter_cutoff=200.0, bias_states=True), 5e-3, 1),
    "bias, discrete 1 ms, held (Jacobi)": (ObserverStructure(bias_states=True), 1e-3, 0),
    "field lag, discrete 5 ms": (ObserverStructure(damper_lag="field"), 5e-3, 1),
}


@pytest.mark.parametrize("case", list(OBSERVER_CASES))
def test_structured_observer_matches_reference(fmus: dict[str, Path], tmp_path: Path,
                                               case: str) -> None:
    structure, design_step, hold = OBSERVER_CASES[case]
    p = load_parameters()
    L = _stable_gain(structure, design_step)
    names = gain_names(structure)
    n = 400
    h = design_step or 1e-3
    times = h * np.arange(n + 1)
    rng = np.random.default_rng(1)
    acc_s = 2.0 * np.sin(2 * np.pi * 3 * times) + rng.normal(0, 0.1, n + 1) + 0.05
    acc_us = 15.0 * np.sin(2 * np.pi * 20 * times) + rng.normal(0, 0.1, n + 1)
    u = np.clip(0.2 + 0.15 * np.sign(np.sin(2 * np.pi * 2 * times)), 0, 1)
    x0 = [0.001, 0.02, 0.0, 0.0, 1.0]
    reals = {**dict(zip(names, L.ravel(), strict=True)), "design_step": design_step,
             **{k: v for k, v in structure.fmu_parameters().items()
                if k in ("force_lag", "filter_cutoff", "filter_damping")},
             **{f"xhat0_{k}": v for k, v in zip(("z_def", "dz_s", "t_def", "dz_us", "F_ER"),
                                                 x0, strict=True)},
             "acc_s": acc_s[0], "acc_us": acc_us[0], "u": u[0]}
    ints = {k: v for k, v in structure.fmu_parameters().items()
            if k in ("damper_lag", "sensor_filter", "bias_states")}
    ints["input_hold"] = hold
    out = ["F_D_hat", "bias_s_hat", "bias_us_hat"]
    rows = []
    with slave(fmus["observer"], tmp_path) as (s, vr):
        start(s, vr, reals, ints)
        rows.append(s.getReal([vr[k] for k in out]))
        for k in range(n):
            j = k + 1 if hold == 1 else k
            s.setReal([vr["acc_s"], vr["acc_us"], vr["u"]], [acc_s[j], acc_us[j], u[j]])
            s.doStep(times[k], h)
            rows.append(s.getReal([vr[k] for k in out]))
    got = np.array(rows)
    want = rref.run_structured_observer(p, structure, L, design_step, times, acc_s, acc_us, u,
                                        x0, input_hold=hold)
    for j, k in enumerate(out):
        if not structure.bias_states and k != "F_D_hat":
            assert np.all(got[:, j] == 0.0)
            continue
        err = rel_error(got[:, j], want[k])
        print(f"{case} {k}: relative error {err:.2e}")
        assert err < 1e-9, (k, err)


def test_observer_rejects_an_unstable_discrete_gain(fmus: dict[str, Path],
                                                    tmp_path: Path) -> None:
    with slave(fmus["observer"], tmp_path) as (s, vr):
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setReal([vr["design_step"], vr["L_51"]], [1e-3, 1e6])
        with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
            s.exitInitializationMode()


def test_build_bakes_a_discrete_structured_design(tmp_path: Path) -> None:
    """cosim build --design: the FMU's start values are the design's, structure included."""
    from cosim.design import design
    from cosim.design.settings import DesignSettings
    from cosim.fmu import build_fmus

    p = load_parameters()
    s = DesignSettings(time="discrete", sample_time=5e-3, method="h2", model_error_weight=300.0,
                       damper_lag="field", filter_cutoff=200.0, bias_states=True)
    d = design(p, s)
    fmu = build_fmus(tmp_path / "b", observer_starts=d.fmu_parameters(),
                     models=["observer"])["observer"]
    n, h = 300, 5e-3
    times = h * np.arange(n + 1)
    acc_s = 2.0 * np.sin(2 * np.pi * 3 * times) + 0.05
    acc_us = 15.0 * np.sin(2 * np.pi * 20 * times)
    u = np.full(n + 1, 0.3)
    got = np.empty(n + 1)
    with slave(fmu, tmp_path) as (sl, vr):
        start(sl, vr, {"acc_s": acc_s[0], "acc_us": acc_us[0], "u": u[0]}, {"input_hold": 1})
        got[0] = sl.getReal([vr["F_D_hat"]])[0]
        for k in range(n):
            sl.setReal([vr["acc_s"], vr["acc_us"], vr["u"]],
                       [acc_s[k + 1], acc_us[k + 1], u[k + 1]])
            sl.doStep(times[k], h)
            got[k + 1] = sl.getReal([vr["F_D_hat"]])[0]
    want = rref.run_structured_observer(p, s.structure, d.L, 5e-3, times, acc_s, acc_us, u)
    assert rel_error(got, want["F_D_hat"]) < 1e-9


@pytest.fixture(scope="module")
def scheduled() -> tuple[object, Path]:
    """A scheduled, sub-stepped discrete design (5 points, 0.5 ms sub-steps at 5 ms) and an
    observer FMU built with it."""
    import tempfile

    from cosim.design import design
    from cosim.design.settings import DesignSettings
    from cosim.fmu import build_fmus

    s = DesignSettings(time="discrete", sample_time=5e-3, method="h2", model_error_weight=300.0,
                       damper_lag="field", filter_cutoff=200.0, bias_states=True,
                       predict_substep=5e-4, schedule_points=5)
    d = design(load_parameters(), s)
    out = Path(tempfile.mkdtemp(prefix="cosim-sched-"))
    fmu = build_fmus(out, observer_starts=d.fmu_parameters(), models=["observer"])["observer"]
    return d, fmu


def _full_range_signals(n: int, h: float) -> tuple[np.ndarray, ...]:
    times = h * np.arange(n + 1)
    acc_s = 2.0 * np.sin(2 * np.pi * 3 * times) + 0.05
    acc_us = 15.0 * np.sin(2 * np.pi * 20 * times)
    u = np.where(np.sin(2 * np.pi * 4 * times) > 0, 1.0, 0.0)  # on/off: the whole range
    late = times > 0.5 * times[-1]
    u[late] = 0.5 + 0.5 * np.sin(2 * np.pi * 1.5 * times[late])
    return times, acc_s, acc_us, u


def _run_observer(fmu: Path, tmp: Path, times: np.ndarray, acc_s: np.ndarray,
                  acc_us: np.ndarray, u: np.ndarray, ints: dict[str, int]) -> np.ndarray:
    got = np.empty(len(times))
    with slave(fmu, tmp) as (sl, vr):
        start(sl, vr, {"acc_s": acc_s[0], "acc_us": acc_us[0], "u": u[0]}, ints)
        got[0] = sl.getReal([vr["F_D_hat"]])[0]
        for k in range(len(times) - 1):
            sl.setReal([vr["acc_s"], vr["acc_us"], vr["u"]],
                       [acc_s[k + 1], acc_us[k + 1], u[k + 1]])
            sl.doStep(times[k], times[k + 1] - times[k])
            got[k + 1] = sl.getReal([vr["F_D_hat"]])[0]
    return got


def test_scheduled_observer_matches_reference(scheduled: tuple, tmp_path: Path) -> None:
    """The duty schedule (gains interpolated on the lagged duty) and the sub-stepped
    prediction: the FMU against its Python reference, over duties from 0 to 1."""
    d, fmu = scheduled
    times, acc_s, acc_us, u = _full_range_signals(400, 5e-3)
    got = _run_observer(fmu, tmp_path, times, acc_s, acc_us, u, {"input_hold": 1})
    want = rref.run_structured_observer(
        load_parameters(), d.settings.structure, d.L, 5e-3, times, acc_s, acc_us, u,
        predict_substep=5e-4, schedule=(d.schedule_duty, d.schedule_L))
    assert rel_error(got, want["F_D_hat"]) < 1e-9


def test_own_clock_equals_stepping_at_the_sample_time(scheduled: tuple, tmp_path: Path) -> None:
    """sampling 1: stepped every 1 ms, the observer samples every 5 ms on its own clock and
    holds between; at the samples it equals the same FMU stepped at 5 ms on those samples."""
    _, fmu = scheduled
    fine, acc_s, acc_us, u = _full_range_signals(2000, 1e-3)
    got = _run_observer(fmu, tmp_path, fine, acc_s, acc_us, u,
                        {"input_hold": 1, "sampling": 1})
    coarse = fine[::5]
    want = _run_observer(fmu, tmp_path / "b", coarse, acc_s[::5], acc_us[::5], u[::5],
                         {"input_hold": 1})
    np.testing.assert_allclose(got[::5], want, rtol=0, atol=1e-9 * np.abs(want).max())
    assert np.all(got[1:5] == got[0]) and np.all(got[6:10] == got[5])  # held between


def test_plant_fade_is_the_duty_scaled_down(fmus: dict[str, Path], tmp_path: Path) -> None:
    """fade: the damper's field sees u (1 - fade t / fade_time); at a step's start the faded
    plant equals a plant whose duty is already scaled (the same RK4 arithmetic)."""
    n, h, fade, fade_time = 400, 1e-3, 0.25, 0.4
    times = h * np.arange(n + 1)
    z_r = 0.003 * np.sin(2 * np.pi * 5 * times)
    runs = {}
    for name, faded in (("fade", True), ("scaled", False)):
        rows = []
        with slave(fmus["qov"], tmp_path, name) as (s, vr):
            reals = {"fade": fade, "fade_time": fade_time} if faded else {}
            start(s, vr, {**reals, "u": 0.8}, {})
            for k in range(n):
                u = 0.8 if faded else 0.8 * (1 - fade * min(times[k] / fade_time, 1.0))
                s.setReal([vr["z_r"], vr["u"]], [z_r[k], u])
                s.doStep(times[k], h)
                rows.append(s.getReal([vr["z_def"], vr["dz_def"]]))
        runs[name] = np.array(rows)
    np.testing.assert_array_equal(runs["fade"], runs["scaled"])
    assert np.abs(runs["fade"]).max() > 0


def test_the_bank_takes_the_design_of_the_step(tmp_path: Path) -> None:
    """An FMU carrying designs for 1 and 5 ms: stepped at 5 ms it is, bit for bit, the FMU
    built with the 5 ms design alone; at 1 ms the 1 ms one; a step with no design of its own
    takes the nearest and warns once."""
    from cosim.design import design
    from cosim.design.bank import bank_parameters
    from cosim.design.settings import DesignSettings
    from cosim.fmu import build_fmus

    p = load_parameters()
    s = DesignSettings(time="discrete", method="h2", model_error_weight=300.0,
                       bias_states=True, predict_substep=5e-4, schedule_points=3)
    d1, d5 = (design(p, replace(s, sample_time=ts)) for ts in (1e-3, 5e-3))
    bank = build_fmus(tmp_path / "bank", observer_starts=bank_parameters([d1, d5]),
                      models=["observer"])["observer"]
    for d, h in ((d5, 5e-3), (d1, 1e-3)):
        alone = build_fmus(tmp_path / f"alone{h}", observer_starts=d.fmu_parameters(),
                           models=["observer"])["observer"]
        times, acc_s, acc_us, u = _full_range_signals(200, h)
        got = _run_observer(bank, tmp_path / f"g{h}", times, acc_s, acc_us, u, {"input_hold": 1})
        want = _run_observer(alone, tmp_path / f"w{h}", times, acc_s, acc_us, u,
                             {"input_hold": 1})
        np.testing.assert_array_equal(got, want)
    from tests.test_fmu_api import WARNING, host

    with host(bank) as h:
        assert h.start({"acc_s": 0.1}) == 0
        assert [h.step(k * 3e-3, 3e-3) for k in range(3)] == [0, 0, 0]
    warned = [m for st, _, m in h.log if st == WARNING]
    assert len(warned) == 1 and "taking the one for 0.005 s" in warned[0], warned
