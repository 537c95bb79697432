"""FullVehiclePlant against its references: solve_ivp of the 7-DOF model (with every realism
option), four QoVPlants where the car moves as four quarter cars, the coupling where it does
not, the noise of the matching quarter car, and bad geometry (the FMU's own checks are in
test_fmu_api's bad-parameter cases)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave

from cosim.vehicle.car import CORNERS, Vehicle, VehicleError, default_vehicle
from cosim.vehicle.dampers import plant_defaults
from fmu_host import rel_error, slave, start
from oracles import reference as ref
from oracles.fullcar_reference import run_fullcar

G = 9.80665
INTS = ("damper_model", "damper_lag", "tyre_liftoff", "road_input", "noise_seed",
        "n_substeps")




def _init(s: FMU2Slave, vr: dict[str, int], values: dict[str, float | int]) -> None:
    start(s, vr, {k: float(v) for k, v in values.items() if k not in INTS},
          {k: int(v) for k, v in values.items() if k in INTS})


def _run(fmu: Path, tmp: Path, values: dict[str, float | int], times: np.ndarray,
         inputs: dict[str, np.ndarray], names: list[str], name: str = "car"
         ) -> dict[str, np.ndarray]:
    """The FMU over ``times`` with ``inputs[var][k]`` set before the step from times[k]."""
    rows = []
    with slave(fmu, tmp, name) as (s, vr):
        _init(s, vr, {**values, **{k: v[0] for k, v in inputs.items()}})
        out = [vr[n] for n in names]
        ins = [vr[n] for n in inputs]
        rows.append(s.getReal(out))
        for k in range(len(times) - 1):
            s.doStep(times[k], times[k + 1] - times[k])
            s.setReal(ins, [float(v[k + 1]) for v in inputs.values()])
            rows.append(s.getReal(out))
    arr = np.array(rows)
    return {n: arr[:, j] for j, n in enumerate(names)}


CASES = {
    "paper's damper, unequal corners": ({"damper_model": 0, "damper_lag": 0,
                                         "tyre_liftoff": 0}, (2.27, 2.6, 1.9, 2.4)),
    "spencer, lift-off": ({"damper_model": 2, "damper_lag": 1, "tyre_liftoff": 1},
                          (2.27,) * 4),
    "bouc-wen, lag on the force": ({"damper_model": 1, "damper_lag": 0, "tyre_liftoff": 0},
                                   (2.27, 2.0, 2.27, 2.5)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_full_vehicle_matches_solve_ivp(fmus: dict[str, Path], tmp_path: Path,
                                        case: str) -> None:
    opts, m_s = CASES[case]
    car = default_vehicle(m_s=m_s)
    o = {"g": G, **plant_defaults(car.params), **opts}
    h, n = 1e-3, 300
    times = h * np.arange(n + 1)
    # a 1.5 cm pothole under the front left wheel (it leaves the road with lift-off), the
    # same 4 cm later under the rear left one, bumps on the right, a duty sequence per corner
    dz_r = np.array([-ref.bumps(t - d, 0.015, 0.05, 1, 0.05, 0.1)[1] for d in (0.0, 0.04)
                     for t in times])
    right = np.array([ref.bumps(t - d, 0.008, 0.1, 2, 0.1, 0.05)[1] for d in (0.0, 0.04)
                      for t in times])
    dz_r = np.vstack([dz_r[:n + 1], right[:n + 1], dz_r[n + 1:], right[n + 1:]])
    u = np.array([[ref.pwm(t, mode=1, hold=0.05, seed=3 + c) for t in times]
                  for c in range(4)])
    inputs = {f"{v}_{c}": (dz_r if v == "dz_r" else u)[j] for j, c in enumerate(CORNERS)
              for v in ("dz_r", "u")}
    want = run_fullcar(car, o, times, dz_r, u)
    values = {**car.fmu_parameters(), **o, "road_input": 1, "noise_std_s": 0.0,
              "noise_std_us": 0.0}
    got = _run(fmus["fullcar"], tmp_path, values, times, inputs, list(want))
    if opts["tyre_liftoff"]:
        assert np.min(want["F_tyre_fl"]) == pytest.approx(-(m_s[0] + car.m_us[0]) * G)
    # RK4 at 0.2 ms sub-steps on the 5 cm pothole (4x finer steps pass 2e-6); as for
    # QoVPlant, the contact force's kink costs RK4 its order inside one sub-step
    tol = 5e-5 if opts["tyre_liftoff"] else 5e-6
    for name in want:
        assert rel_error(got[name], want[name]) < tol, (name, rel_error(got[name], want[name]))
    assert np.ptp(want["theta"]) > 0 and np.ptp(want["phi"]) > 0  # the body pitches and rolls


def test_symmetric_heave_is_four_quarter_cars(fmus: dict[str, Path], tmp_path: Path) -> None:
    """The same road and duty under every wheel of a symmetric car: the body heaves only, and
    each corner is the QoVPlant of Table 1 (the one motion where the quarter car is exact)."""
    h, n = 1e-3, 1500
    times = h * np.arange(n + 1)
    zr = np.array([ref.bumps(t, 0.01, 0.2, 2, 0.6, 0.1) for t in times])
    u = np.array([ref.pwm(t, mode=1, hold=0.1, seed=5) for t in times])
    car = default_vehicle()
    names = ["F_D", "z_def", "acc_s", "acc_us", "t_def"]
    values = {**car.fmu_parameters(), "road_input": 1, "noise_seed": 7}
    inputs = {f"{v}_{c}": x for c in CORNERS for v, x in
              (("z_r", zr[:, 0]), ("dz_r", zr[:, 1]), ("u", u))}
    got = _run(fmus["fullcar"], tmp_path, values, times, inputs,
               [f"{v}_{c}" for c in CORNERS for v in names] + ["theta", "phi"])
    assert np.max(np.abs(got["theta"])) < 1e-12 and np.max(np.abs(got["phi"])) < 1e-12
    for j, c in enumerate(CORNERS):
        # QoVPlant with the seed of corner j: the same noise, the same quarter car
        qov = _run(fmus["qov"], tmp_path, {"road_input": 1, "noise_seed": 7 + j}, times,
                   {"z_r": zr[:, 0], "dz_r": zr[:, 1], "u": u}, names, f"qov{j}")
        for v in names:
            assert rel_error(got[f"{v}_{c}"], qov[v]) < 1e-9, (c, v)


def test_one_corner_moves_the_others(fmus: dict[str, Path], tmp_path: Path) -> None:
    """A bump under the front left wheel only: the body pitches and rolls and every damper
    works. The front left corner compresses, its neighbours extend and the diagonal one
    compresses too (the warp a rigid body cannot follow: with these inertias the body point
    there is pushed down, G_rr,fl < 0), where a quarter car would not move. The body's
    acceleration is G F, its mobility matrix times the suspension forces."""
    car = default_vehicle()
    h, n = 1e-3, 400
    times = h * np.arange(n + 1)
    zr = np.array([ref.bumps(t, 0.01, 0.2, 1, 1.0, 0.05) for t in times])
    names = [f"{v}_{c}" for c in CORNERS for v in ("F_D", "z_def", "acc_s_clean")]
    got = _run(fmus["fullcar"], tmp_path, {"road_input": 1}, times,
               {"z_r_fl": zr[:, 0], "dz_r_fl": zr[:, 1]}, [*names, "theta", "phi"])
    for c in CORNERS:
        assert np.max(np.abs(got[f"F_D_{c}"])) > 0.05, c
    assert np.max(np.abs(got["theta"])) > 1e-4 and np.max(np.abs(got["phi"])) > 1e-4
    G = car.mobility()
    assert G[3, 0] < 0 < G[1, 0] and G[2, 0] > 0
    k = int(0.1 / h)  # on the rising bump
    assert got["z_def_fl"][k] < 0 < min(got["z_def_fr"][k], got["z_def_rl"][k])
    assert got["z_def_rr"][k] < 0
    forces = np.array([-car.params.k_s * got[f"z_def_{c}"] - got[f"F_D_{c}"]
                       for c in CORNERS])
    acc = np.array([got[f"acc_s_clean_{c}"] for c in CORNERS])
    np.testing.assert_allclose(acc, G @ forces, rtol=1e-9, atol=1e-9)


def test_vehicle_rejects_inconsistent_geometry() -> None:
    for changes, what in (({"wheelbase": -0.5}, "wheelbase"), ({"I_xx": 0.0}, "I_xx"),
                          ({"m_s": (2.27, 0.0, 2.27, 2.27)}, "m_s_fr"),
                          ({"m_us": (0.25, 0.25, -1.0, 0.25)}, "m_us_rl"),
                          ({"m_us": (1e-9, 0.25, 0.25, 0.25)}, "m_us_fl = 1e-09 is implaus"),
                          ({"m_s": (2.27, 2.27, 2.27, 1e12)}, "m_s_rr = 1e.12 is implaus"),
                          ({"wheelbase": 1e12}, r"wheelbase = 1e\+12 is implausible: outside "
                                                r"\[0.01, 100\] m"),
                          ({"I_yy": 1e-30}, "I_yy = 1e-30 is implausible")):
        with pytest.raises(VehicleError, match=what):
            default_vehicle(**changes)
    with pytest.raises(VehicleError, match="unknown vehicle parameters"):
        default_vehicle(wheel_base=0.5)
    assert isinstance(default_vehicle(), Vehicle)
