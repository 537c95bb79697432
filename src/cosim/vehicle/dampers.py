"""Hysteretic damper models for a plant that is not the observer's model.

Two published phenomenological forms, both from B.F. Spencer Jr., S.J. Dyke, M.K. Sain and
J.D. Carlson, "Phenomenological model for magnetorheological dampers", J. Eng. Mech.
123(3):230-238, 1997:

- **Bouc-Wen** (their eqs 1-2, after Wen 1976): F = k_0 x + c_0 dx + alpha z,
  dz = -gamma |dx| z |z|^(n-1) - beta dx |z|^n + A dx;
- **modified Bouc-Wen** (their eqs 3-6): F = c1 dy + k1 x, with an internal displacement y,
  dy = (alpha z + c0 dx + k0 (x - y)) / (c0 + c1) and z driven by dx - dy; alpha, c0 and c1
  are linear in the field.

Their Table 1 (a 3 kN MR damper) is rescaled here to the INOVE rig's damper, by rules that
keep each model comparable to Table 1's damper rather than to Spencer's:

- lengths by 1/5, the rig's scale (beta, gamma by 25; n = 2 and A unchanged), so the
  hysteretic variable saturates at z_max = sqrt(A / (beta + gamma)) = 1.29 mm;
- the yield force per unit duty alpha(1) z_max equals Table 1's f_c, and alpha is 0 at zero
  duty (an ER fluid has no yield stress without field, eq 3);
- Spencer's viscous coefficients (c0, c1, k0) by c_0 / 21 N.s/cm, so its c0 at zero field is
  Table 1's c_0, and its accumulator stiffness k1 is Table 1's k_0;
- duty 1 is Spencer's top command of 2.25 V (the field-dependent parts per unit duty).

The QoVPlant FMU declares these values as its defaults (tests check they agree).
"""

from __future__ import annotations

import math

from cosim.vehicle.params import Parameters

#: Spencer et al. (1997), Table 1, in SI units (N/cm -> 100 N/m, cm^-2 -> 1e4 m^-2).
SPENCER_TABLE1 = {
    "c0a": 2100.0,  # N s/m (21.0 N s/cm)
    "c0b": 350.0,  # N s/(m V) (3.50 N s/(cm V))
    "k0": 4690.0,  # N/m (46.9 N/cm)
    "c1a": 28300.0,  # N s/m (283 N s/cm)
    "c1b": 295.0,  # N s/(m V) (2.95 N s/(cm V))
    "k1": 500.0,  # N/m (5.00 N/cm); replaced by Table 1's k_0 here
    "alpha_a": 14000.0,  # N/m (140 N/cm); 0 here (ER: no yield without field)
    "alpha_b": 69500.0,  # N/(m V) (695 N/(cm V))
    "gamma": 363e4,  # 1/m^2 (363 cm^-2)
    "beta": 363e4,  # 1/m^2 (363 cm^-2)
    "A": 301.0,  # 1
    "n": 2.0,  # 1, fixed at 2 in the FMU
}
#: The rig's length scale against Spencer's full-size damper (the INOVE car is 1:5).
LENGTH_SCALE = 0.2
#: Spencer's top command voltage, taken as duty 1, V.
TOP_VOLTAGE = 2.25


def hysteresis_shape() -> tuple[float, float, float]:
    """(A, beta, gamma) of both hysteretic models, with lengths scaled by LENGTH_SCALE."""
    t = SPENCER_TABLE1
    return t["A"], t["beta"] / LENGTH_SCALE**2, t["gamma"] / LENGTH_SCALE**2


def saturation(A: float, beta: float, gamma: float) -> float:
    """z_max = sqrt(A / (beta + gamma)), m: where dz = 0 for a steady motion (n = 2)."""
    return math.sqrt(A / (beta + gamma))


def plant_defaults(p: Parameters) -> dict[str, float]:
    """QoVPlant's Bouc-Wen (``bw_*``) and Spencer (``sp_*``) parameters for parameter set ``p``."""
    t = SPENCER_TABLE1
    A, beta, gamma = hysteresis_shape()
    alpha = p.f_c / saturation(A, beta, gamma)  # yield force per unit duty = f_c
    kv = p.c_0 / t["c0a"]  # viscous scale
    return {
        "bw_alpha": alpha, "bw_A": A, "bw_beta": beta, "bw_gamma": gamma,
        "sp_c0a": t["c0a"] * kv, "sp_c0b": t["c0b"] * kv * TOP_VOLTAGE,
        "sp_k0": t["k0"] * kv, "sp_c1a": t["c1a"] * kv, "sp_c1b": t["c1b"] * kv * TOP_VOLTAGE,
        "sp_k1": p.k_0, "sp_alpha_a": 0.0, "sp_alpha_b": alpha,
        "sp_A": A, "sp_beta": beta, "sp_gamma": gamma,
    }
