"""A Python reference of FullVehiclePlant, integrated with scipy ``solve_ivp``, for the tests.

The same equations as ``fmu_src/fullcar/model.c`` written independently: the rigid body
(heave, pitch, roll) on four suspensions, each damper the one of QoVPlant's Python reference
(:func:`oracles.rig_reference.damper`), road_input 1 (each road integrated from its
velocity), the car at rest on a level road at t = 0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from cosim.vehicle.car import CORNERS, Vehicle
from oracles.rig_reference import damper

#: Recorded outputs per corner (FullVehiclePlant's names without the _<corner> suffix).
CORNER_OUTPUTS = ("F_D", "F_ER", "z_def", "dz_def", "t_def", "F_tyre", "acc_s_clean",
                  "acc_us_clean")
BODY_OUTPUTS = ("z_b", "theta", "phi", "acc_b", "ddtheta", "ddphi")
_NB, _NC = 6, 7  # body states; per corner: z_us, dz_us, road, F_ER, u_eff, z_bw, y_sp


def rates(car: Vehicle, options: Mapping[str, float], s: np.ndarray, dz_r: Sequence[float],
          u: Sequence[float]) -> tuple[np.ndarray, dict[str, float]]:
    """(ds, outputs) of the state s = [z_b, dz_b, theta, dtheta, phi, dphi, then per corner
    z_us, dz_us, road, F_ER, u_eff, z_bw, y_sp]."""
    x, y = car.positions()
    p = car.params
    ds = np.zeros_like(s)
    out: dict[str, float] = {}
    forces = np.zeros(4)
    for c, name in enumerate(CORNERS):
        w = s[_NB + _NC * c:_NB + _NC * (c + 1)]
        z_s = s[0] - x[c] * s[2] + y[c] * s[4]
        dz_s = s[1] - x[c] * s[3] + y[c] * s[5]
        z, dz = z_s - w[0], dz_s - w[1]
        qov_state = np.array([0.0, 0.0, 0.0, 0.0, w[3], 0.0, w[4], w[5], w[6]])
        cp = car.corner_params(c)
        f_d, f_er, r = damper(cp, options, qov_state, z, dz, u[c])
        t_def = w[0] - w[2]
        f_t = -p.k_t * t_def
        if options.get("tyre_liftoff", 0) == 1:
            f_t = max(f_t, -(car.m_s[c] + car.m_us[c]) * options["g"])
        f_body = -p.k_s * z - f_d
        forces[c] = f_body
        d = ds[_NB + _NC * c:_NB + _NC * (c + 1)]
        d[:] = [w[1], (p.k_s * z + f_d + f_t) / car.m_us[c], dz_r[c], *r]
        out.update({f"F_D_{name}": f_d, f"F_ER_{name}": f_er, f"z_def_{name}": z,
                    f"dz_def_{name}": dz, f"t_def_{name}": t_def, f"F_tyre_{name}": f_t,
                    f"acc_us_clean_{name}": d[1]})
    ds[0], ds[2], ds[4] = s[1], s[3], s[5]
    ds[1] = forces.sum() / car.mass
    ds[3] = -(x * forces).sum() / car.I_yy
    ds[5] = (y * forces).sum() / car.I_xx
    for c, name in enumerate(CORNERS):
        out[f"acc_s_clean_{name}"] = ds[1] - x[c] * ds[3] + y[c] * ds[5]
    out.update({"z_b": s[0], "theta": s[2], "phi": s[4], "acc_b": ds[1], "ddtheta": ds[3],
                "ddphi": ds[5]})
    return ds, out


def run_fullcar(car: Vehicle, options: Mapping[str, float], times: Sequence[float],
                dz_r: np.ndarray, u: np.ndarray, rtol: float = 1e-10
                ) -> dict[str, np.ndarray]:
    """FullVehiclePlant (road_input 1, level road at rest at t = 0) with dz_r[c, k] and
    u[c, k] held over [times[k], times[k+1]); every output at every grid point."""
    s = np.zeros(_NB + 4 * _NC)
    for c in range(4):
        s[_NB + _NC * c + 4] = u[c, 0]  # the field settled to the first duty
    rows = [rates(car, options, s, dz_r[:, 0], u[:, 0])[1]]
    for k in range(len(times) - 1):
        sol = solve_ivp(lambda _t, st, k=k: rates(car, options, st, dz_r[:, k], u[:, k])[0],
                        (times[k], times[k + 1]), s, method="LSODA", rtol=rtol, atol=1e-14)
        s = sol.y[:, -1]
        j = min(k + 1, len(times) - 1)
        rows.append(rates(car, options, s, dz_r[:, j], u[:, j])[1])
    return {name: np.array([row[name] for row in rows]) for name in rows[0]}
