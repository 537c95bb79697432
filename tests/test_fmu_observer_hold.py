"""HinfObserver's first-order input hold (input_hold = 1) against its reference and ODE."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.design import design_observer
from cosim.fmu import gain_starts
from cosim.vehicle.model import f_nl, force_row, state_space
from cosim.vehicle.params import load_parameters
from fmu_host import slave
from oracles import reference as ref

P = load_parameters()
L = np.asarray(design_observer(P).L)


def _signals(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    acc_s = 3.0 * np.sin(2 * np.pi * 2.0 * t)
    acc_us = 20.0 * np.sin(2 * np.pi * (5.0 * t + 20.0 * t * t))  # 5 -> 45 Hz over 1 s
    return acc_s, acc_us, np.full_like(t, 0.2)


def _run(fmu: Path, tmp: Path, times: np.ndarray, hold: int, name: str) -> np.ndarray:
    acc_s, acc_us, u = _signals(times)
    out = np.empty(len(times))
    with slave(fmu, tmp, name) as (s, vr):
        inputs = [vr["acc_s"], vr["acc_us"], vr["u"]]
        s.setupExperiment(startTime=0.0)
        s.setInteger([vr["input_hold"]], [hold])
        s.setReal([vr[k] for k in gain_starts(L)], list(gain_starts(L).values()))
        s.enterInitializationMode()
        s.setReal(inputs, [acc_s[0], acc_us[0], u[0]])
        s.exitInitializationMode()
        out[0] = s.getReal([vr["F_D_hat"]])[0]
        for k in range(len(times) - 1):
            j = k + 1 if hold == 1 else k  # FOH: the sample at the step's end comes first
            s.setReal(inputs, [acc_s[j], acc_us[j], u[j]])
            s.doStep(times[k], times[k + 1] - times[k])
            out[k + 1] = s.getReal([vr["F_D_hat"]])[0]
    return out


@pytest.mark.parametrize("hold", [0, 1])
def test_fmu_matches_reference_at_variable_steps(fmus: dict[str, Path], tmp_path: Path,
                                                 hold: int) -> None:
    rng = np.random.default_rng(7)
    times = np.concatenate([[0.0], np.cumsum(rng.choice([1e-4, 1e-3, 2.5e-3, 1e-2], 400))])
    got = _run(fmus["observer"], tmp_path, times, hold, f"h{hold}")
    acc_s, acc_us, u = _signals(times)
    want = ref.run_observer(P, L, times, acc_s, acc_us, u, input_hold=hold)["F_D_hat"]
    assert np.abs(got - want).max() <= 1e-9 * np.abs(want).max()


def test_first_order_hold_tracks_the_continuous_observer(fmus: dict[str, Path],
                                                         tmp_path: Path) -> None:
    """At 1 ms with a 5-45 Hz input, FOH is far closer to the continuous-time eq (8)."""
    ss = state_space(P)
    N = ss.A - L @ ss.C

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        a_s, a_us, u = _signals(np.array([t]))
        y = np.array([a_s[0], a_us[0]])
        return N @ x + L @ y + ss.B[:, 0] * f_nl(P, x[0], x[1] - x[3]) * u[0]

    times = 1e-3 * np.arange(1001)
    sol = solve_ivp(rhs, (0.0, 1.0), np.zeros(5), t_eval=times, method="DOP853", rtol=1e-10,
                    atol=1e-12, max_step=2e-4)
    exact = force_row(P)[0] @ sol.y
    err = {h: np.sqrt(np.mean((_run(fmus["observer"], tmp_path, times, h, f"c{h}") - exact)
                              ** 2)) for h in (0, 1)}
    # measured: RMS error 0.17 N (ZOH) vs 0.046 N (FOH); F_NL(x^) u stays held in both
    assert err[1] < 0.35 * err[0]


def test_invalid_input_hold_is_refused(fmus: dict[str, Path], tmp_path: Path) -> None:
    with slave(fmus["observer"], tmp_path, "x") as (s, vr):
        s.setupExperiment(startTime=0.0)
        s.setInteger([vr["input_hold"]], [3])
        s.enterInitializationMode()
        with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
            s.exitInitializationMode()
