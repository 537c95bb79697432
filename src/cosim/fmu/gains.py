"""The HinfObserver's gain parameters: their names, a gain matrix as start values, and the
placeholder gain a build without a design gets."""

from __future__ import annotations

import numpy as np

from cosim.fmu.toolchains import BuildError
from cosim.vehicle.params import Parameters


def gain_names() -> list[str]:
    """Names of the observer gain parameters, L_ij = row i (state), column j (sensor)."""
    return [f"L_{i}{j}" for i in range(1, 6) for j in range(1, 3)]


def gain_starts(L: np.ndarray) -> dict[str, float]:
    """Map a 5x2 gain matrix to the observer start-value dict (``L_11`` ... ``L_52``)."""
    L = np.asarray(L, dtype=float)
    if L.shape != (5, 2):
        raise BuildError(f"observer gain must be 5x2, got shape {L.shape}")
    return {f"L_{i + 1}{j + 1}": float(L[i, j]) for i in range(5) for j in range(2)}


def placeholder_gain(p: Parameters) -> np.ndarray:
    """A stable placeholder observer gain: poles of A - L C placed at -30 ... -70 rad/s.

    Only used when the build is given no design; the H-infinity gain of cosim.design
    (``cosim build --design``) replaces it.
    """
    from scipy.signal import place_poles

    from cosim.vehicle.model import state_space

    ss = state_space(p)
    res = place_poles(ss.A.T, ss.C.T, [-30.0, -40.0, -50.0, -60.0, -70.0])
    return np.asarray(res.gain_matrix).T

