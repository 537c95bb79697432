"""The quarter-of-vehicle with the ER damper: matrices of eq (7) and the damper force, eqs (2)-(6).

State vector, as the matrix A of eq (7) reads it (the paper's list says z_us for x4): x =
[z_def, dz_s, t_def, dz_us, F_ER] with z_def = z_s - z_us (suspension deflection), dz_s, dz_us
the absolute velocities of the sprung and unsprung masses, t_def = z_us - z_r (tire deflection)
and F_ER the controllable ER force.
The road input is w1 = dz_r (road velocity), so dB = [0, 0, -1, 0, 0]^T.
Outputs y = [acc_s, acc_us] = C x + dC w2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: params reads the design settings, which need this module
    from cosim.vehicle.params import Parameters

STATE_NAMES = ("z_def", "dz_s", "t_def", "dz_us", "F_ER")
STATE_UNITS = ("m", "m/s", "m", "m/s", "N")
OUTPUT_NAMES = ("acc_s", "acc_us")


@dataclass(frozen=True)
class StateSpace:
    """The matrices of eq (7): dx = A x + dB w1 + B F_NL u,  y = C x + dC w2."""

    A: np.ndarray  # 5x5
    dB: np.ndarray  # 5x1, road velocity input
    B: np.ndarray  # 5x1, input F_NL * u
    C: np.ndarray  # 2x5
    dC: np.ndarray  # 2x1, sensor noise std (eq 7)


def state_space(p: Parameters) -> StateSpace:
    """Matrices A, dB, B, C, dC of eq (7) for parameter set ``p``."""
    ks0 = p.k_s + p.k_0
    row_s = [-ks0 / p.m_s, -p.c_0 / p.m_s, 0.0, p.c_0 / p.m_s, -1.0 / p.m_s]
    row_us = [ks0 / p.m_us, p.c_0 / p.m_us, -p.k_t / p.m_us, -p.c_0 / p.m_us, 1.0 / p.m_us]
    A = np.array(
        [
            [0.0, 1.0, 0.0, -1.0, 0.0],
            row_s,
            [0.0, 0.0, 0.0, 1.0, 0.0],
            row_us,
            [0.0, 0.0, 0.0, 0.0, -1.0 / p.tau],
        ]
    )
    dB = np.array([[0.0], [0.0], [-1.0], [0.0], [0.0]])
    B = np.array([[0.0], [0.0], [0.0], [0.0], [1.0 / p.tau]])
    C = np.array([row_s, row_us])
    dC = np.array([[p.dC[0]], [p.dC[1]]])
    return StateSpace(A=A, dB=dB, B=B, C=C, dC=dC)


def force_row(p: Parameters) -> np.ndarray:
    """Row vector c_F with F_D = c_F x (eq 2): [k_0, c_0, 0, -c_0, 1] (1x5)."""
    return np.array([[p.k_0, p.c_0, 0.0, -p.c_0, 1.0]])


def f_nl(p: Parameters, z_def: np.ndarray | float, dz_def: np.ndarray | float) -> np.ndarray:
    """Nonlinear ER force of eq (5), N: f_c tanh(a_vel dz_def + a_disp z_def)
    (Table 1's a1 = a_vel multiplies the velocity, a2 = a_disp the deflection)."""
    return p.f_c * np.tanh(p.a_vel * np.asarray(dz_def) + p.a_disp * np.asarray(z_def))


def damper_force(
    p: Parameters,
    z_def: np.ndarray | float,
    dz_def: np.ndarray | float,
    f_er: np.ndarray | float,
) -> np.ndarray:
    """Total damper force of eq (2), N: k_0 z_def + c_0 dz_def + F_ER."""
    return p.k_0 * np.asarray(z_def) + p.c_0 * np.asarray(dz_def) + np.asarray(f_er)


def derivatives(p: Parameters, x: np.ndarray, dz_r: float, u: float) -> np.ndarray:
    """Nonlinear dynamics of eqs (1)-(6) in the state vector above."""
    z_def, dz_s, t_def, dz_us, f_er = x
    dz_def = dz_s - dz_us
    f_d = damper_force(p, z_def, dz_def, f_er)
    acc_s = (-p.k_s * z_def - f_d) / p.m_s
    acc_us = (p.k_s * z_def + f_d - p.k_t * t_def) / p.m_us
    df_er = (f_nl(p, z_def, dz_def) * u - f_er) / p.tau
    return np.array([dz_def, acc_s, dz_us - dz_r, acc_us, df_er])
