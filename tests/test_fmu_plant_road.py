"""QoVPlant's continuous road (road_input = 1): the road height integrated from dz_r."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from cosim.vehicle.params import load_parameters
from fmu_host import slave
from oracles import reference as ref

STATES = ("z_def", "dz_s", "t_def", "dz_us", "F_ER")


def _run_fmu(fmu: Path, tmp: Path, times: np.ndarray, z_r: np.ndarray, dz_r: np.ndarray,
             u: np.ndarray, x0: tuple[float, ...], names: list[str], mode: int
             ) -> dict[str, np.ndarray]:
    got = {n: np.empty(len(times)) for n in names}
    with slave(fmu, tmp, "q") as (s, vr):
        s.setupExperiment(startTime=0.0)
        s.setInteger([vr["road_input"]], [mode])
        s.enterInitializationMode()
        s.setReal([vr[f"x0_{n}"] for n in STATES], list(x0))
        s.setReal([vr["z_r"], vr["dz_r"], vr["u"]], [z_r[0], dz_r[0], u[0]])
        s.exitInitializationMode()
        out = [vr[n] for n in names]
        for n, v in zip(names, s.getReal(out), strict=True):
            got[n][0] = v
        for k in range(len(times) - 1):
            s.doStep(times[k], times[k + 1] - times[k])
            s.setReal([vr["z_r"], vr["dz_r"], vr["u"]], [z_r[k + 1], dz_r[k + 1], u[k + 1]])
            for n, v in zip(names, s.getReal(out), strict=True):
                got[n][k + 1] = v
    return got


def _bump_road(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    zr = np.array([ref.bumps(t, height=0.01, length=0.2, count=2, spacing=0.4, start=0.1)
                   for t in times])
    return zr[:, 0], zr[:, 1]


def test_velocity_road_matches_solve_ivp(fmus: dict[str, Path], tmp_path: Path) -> None:
    p = load_parameters()
    times = 1e-3 * np.arange(801)
    z_r, dz_r = _bump_road(times)
    u = np.array([ref.pwm(t, mode=1, hold=0.1, seed=3) for t in times])
    x0 = (0.002, 0.0, -0.001, 0.05, 1.0)
    names = [*STATES, "F_D", "acc_s_clean", "acc_us_clean", "z_us"]
    got = _run_fmu(fmus["qov"], tmp_path, times, z_r, dz_r, u, x0, names, mode=1)
    want = ref.run_plant_velocity_road(p, times, z_r[0], dz_r, u, x0=x0)
    for n in names:
        scale = np.abs(want[n]).max()
        assert np.abs(got[n] - want[n]).max() <= 1e-6 * scale, n


def test_velocity_road_is_close_to_the_continuous_road(fmus: dict[str, Path],
                                                       tmp_path: Path) -> None:
    """A held z_r is a staircase the tire feels; integrating dz_r gives a continuous road.

    The unsprung acceleration, which the observer measures, shows it: reference is the plant
    under the continuous bump profile (solve_ivp, tight tolerances).
    """
    p = load_parameters()
    times = 1e-3 * np.arange(601)
    z_r, dz_r = _bump_road(times)
    u = np.full_like(times, 0.1)

    def road(t: float) -> float:
        return ref.bumps(t, height=0.01, length=0.2, count=2, spacing=0.4, start=0.1)[0]

    def rhs(t: float, y: np.ndarray) -> list[float]:
        return ref._plant_rhs(p, road(t), 0.1)(t, y)

    sol = solve_ivp(rhs, (0.0, 0.6), np.zeros(5), t_eval=times, method="DOP853", rtol=1e-11,
                    atol=1e-14, max_step=1e-3)
    true_acc = np.array([ref.plant_outputs(p, y, road(t), 0.1)["acc_us_clean"]
                         for t, y in zip(times, sol.y.T, strict=True)])
    err = {}
    for mode in (0, 1):
        got = _run_fmu(fmus["qov"], tmp_path / str(mode), times, z_r, dz_r, u, (0.0,) * 5,
                       ["acc_us_clean"], mode)
        err[mode] = np.abs(got["acc_us_clean"] - true_acc).max() / np.abs(true_acc).max()
    assert err[0] > 0.3  # the staircase: errors of the order of the signal itself
    assert err[1] < 0.1
    assert err[1] < 0.2 * err[0]


def test_unknown_road_input_mode_fails_initialization(fmus: dict[str, Path],
                                                      tmp_path: Path) -> None:
    with slave(fmus["qov"], tmp_path, "q") as (s, vr):
        s.setupExperiment(startTime=0.0)
        s.setInteger([vr["road_input"]], [2])
        s.enterInitializationMode()
        try:
            s.exitInitializationMode()
        except Exception as exc:  # fmpy raises FMICallException on fmi2Error
            assert "fmi2ExitInitializationMode" in str(exc)
        else:
            raise AssertionError("road_input = 2 was accepted")


def test_substeps_follow_the_communication_step(fmus: dict[str, Path], tmp_path: Path) -> None:
    """max_substep keeps the plant within 1e-6 of solve_ivp at 5 and 10 ms steps too."""
    p = load_parameters()
    for h in (5e-3, 1e-2):
        times = h * np.arange(round(0.8 / h) + 1)
        z_r, dz_r = _bump_road(times)
        u = np.full_like(times, 0.2)
        got = _run_fmu(fmus["qov"], tmp_path / f"h{h}", times, z_r, dz_r, u, (0.0,) * 5,
                       ["F_D", "acc_us_clean"], mode=1)
        want = ref.run_plant_velocity_road(p, times, z_r[0], dz_r, u)
        for n in ("F_D", "acc_us_clean"):
            assert np.abs(got[n] - want[n]).max() <= 1e-6 * np.abs(want[n]).max(), (h, n)
