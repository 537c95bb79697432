"""The literal design's limit gamma -> 0 (eq 19 with the lumped w): the cone of the decoupled
region LMIs and its analytic centre.

With one lumped w, every gain with L dC = dB whose poles lie in the pole region makes the w
channel vanish, and LMI (19) holds for (P0, Y0) / gamma at every gamma > 0: the limit is a
homogeneous cone in (P0, Y0). :class:`LimitCone` is that cone on its slice P0 dB + Y0 dC = 0,
trace(W P0) = 1, with its log-det barrier and the Newton iteration to the barrier's unique
minimiser, the analytic centre; :func:`placed_start` a strictly feasible point by pole
placement, without a solver. :func:`cosim.design.lmi.design_continuous` takes the gain there.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.errors import DesignError


def placed_start(A: np.ndarray, C: np.ndarray, Gw: np.ndarray, dC: np.ndarray, alpha: float,
                  radius: float) -> tuple[np.ndarray, np.ndarray] | None:
    """A strictly feasible (P, Y) of the limit cone without a solver, or None: the decoupling
    gain L = Gw dC^+ + k e^T (e^T dC = 0) whose k places the poles at n distinct reals across
    the region, by the one output e^T y that carries no w; P = V^-T V^-1 from its
    eigenvectors V makes both region LMIs diagonal, each entry inside."""
    n, d = A.shape[0], dC.ravel()
    e = np.array([[d[1], -d[0]]]) / float(np.linalg.norm(d))
    L0 = Gw @ dC.T / float(d @ d)
    A0, c = A - L0 @ C, e @ C  # A - L C = A0 - k c
    poles = -alpha - (radius - alpha) * np.arange(1, n + 1) / (n + 1)
    # det(s I - A0 + k c) = det(s I - A0) (1 + c (s I - A0)^-1 k): zero at each pole
    try:
        M = np.vstack([c @ np.linalg.solve(p * np.eye(n) - A0, np.eye(n)) for p in poles])
        k = np.linalg.solve(M, -np.ones(n))
    except np.linalg.LinAlgError:  # a mode the output e^T y does not see
        return None
    L = L0 + k.reshape(n, 1) @ e
    lam, V = np.linalg.eig(A - L @ C)
    if not np.all(np.isfinite(V)) or np.abs(lam.imag).max() > 0.0:
        return None
    Vi = np.linalg.inv(V.real)
    P = Vi.T @ Vi
    return P, -P @ L


#: Newton's decrement squared at which the analytic centre counts as reached: the point is
#: within 3e-9 of it in the barrier's own metric (its floor from rounding is about 1e-19 on
#: the paper's request, 1e-17 at alpha = 30, radius = 1000).
CENTRE_TOL = 1e-17
#: The decrement squared accepted when rounding stops Newton's progress above CENTRE_TOL:
#: within 1e-6 of the centre in the barrier's metric.
CENTRE_FLOOR = 1e-12
#: The most Newton steps towards the centre (about 40 from the placed start here).
MAX_NEWTON = 200


class LimitCone:
    """The limit cone of LMI (19) (balanced coordinates), parametrised on its affine slice
    P dB + Y dC = 0, trace(W P) = 1 as z = (upper triangle of P, Y by rows)."""

    def __init__(self, A: np.ndarray, C: np.ndarray, Gw: np.ndarray, dC: np.ndarray,
                 W: np.ndarray, alpha: float, radius: float) -> None:
        from scipy.linalg import null_space

        self.A, self.C, self.alpha, self.radius = A, C, alpha, radius
        self.n, self.p = A.shape[0], C.shape[0]
        self.iu = np.triu_indices(self.n)
        m = len(self.iu[0]) + self.n * self.p
        rows = []
        for e in np.eye(m):
            P_e, Y_e = self.unpack(e)
            rows.append(np.concatenate([(P_e @ Gw + Y_e @ dC).ravel(), [np.trace(W @ P_e)]]))
        self.M = np.array(rows).T
        self.rhs = np.zeros(self.M.shape[0])
        self.rhs[-1] = 1.0
        self.N = null_space(self.M)
        self.basis = [np.stack(b) for b in zip(*(self.blocks(v) for v in self.N.T),
                                               strict=True)]

    def unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = len(self.iu[0])
        P = np.zeros((self.n, self.n))
        P[self.iu] = z[:k]
        P = P + np.triu(P, 1).T
        return P, z[k:].reshape(self.n, self.p)

    def point(self, P: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """z of a strictly feasible (P, Y) on the slice: scaled to trace(W P) = 1 (the cone
        is homogeneous), any residual of P dB + Y dC = 0 projected away."""
        P = 0.5 * (P + P.T)
        z = np.concatenate([P[self.iu], Y.ravel()])
        z = z / float(self.M[-1] @ z)
        return z - np.linalg.lstsq(self.M, self.M @ z - self.rhs, rcond=None)[0]

    def blocks(self, z: np.ndarray) -> list[np.ndarray]:
        """P, -(He(P A + Y C) + 2 alpha P) and -disk at z: positive definite inside."""
        P, Y = self.unpack(z)
        PA = P @ self.A + Y @ self.C
        return [P, -(PA + PA.T + 2.0 * self.alpha * P),
                np.block([[self.radius * P, -PA], [-PA.T, self.radius * P]])]

    def barrier(self, z: np.ndarray) -> float:
        try:
            return -sum(2.0 * float(np.sum(np.log(np.diag(np.linalg.cholesky(symm(F))))))
                        for F in self.blocks(z))
        except np.linalg.LinAlgError:
            return math.inf

    def centre(self, z: np.ndarray) -> np.ndarray:
        """Newton's method on the barrier from the strictly feasible z, each step's length
        the exact minimiser along it (the barrier is a sum of -log(1 + h mu) there)."""
        def congruent(R: np.ndarray, B: np.ndarray) -> np.ndarray:
            """R^-1 B_i R^-T for every B_i of the stack B."""
            Ri = np.linalg.inv(R)
            return Ri @ B @ Ri.T

        last = math.inf
        for _ in range(MAX_NEWTON):
            try:
                Rs = [np.linalg.cholesky(symm(F)) for F in self.blocks(z)]
            except np.linalg.LinAlgError:
                raise DesignError("design failed: a point of the decoupled LMI (19) is not "
                                  "strictly feasible") from None
            # the Newton step as least squares, min |J dx - vec I| with J's columns
            # R^-1 B_k R^-T (F = R R^T): the Hessian is J^T J, whose condition squares J's
            J = np.concatenate([congruent(R, B).reshape(len(B), -1)
                                for R, B in zip(Rs, self.basis, strict=True)], axis=1).T
            target = np.concatenate([np.eye(len(R)).ravel() for R in Rs])
            d = np.linalg.norm(J, axis=0)  # column scaling: entries of P and Y differ widely
            step = np.linalg.lstsq(J / d, target, rcond=None)[0] / d
            lam2 = float(np.sum((J @ step) ** 2))  # Newton's decrement squared
            if lam2 < CENTRE_TOL or (lam2 < CENTRE_FLOOR and lam2 > 0.25 * last):
                return z  # reached, or at rounding's floor (no quadratic progress left)
            last = lam2
            dz = self.N @ step
            mu = np.concatenate([np.linalg.eigvalsh(symm(congruent(R, F[None])[0]))
                                 for R, F in zip(Rs, self.blocks(dz), strict=True)])
            h = line_minimum(mu)
            while not math.isfinite(self.barrier(z + h * dz)) and h > 0.0:
                h *= 0.5  # rounding put the minimiser at the boundary: back off
            z = z + h * dz
        raise DesignError("design failed: Newton's method did not reach the analytic centre "
                          f"of the decoupled LMI (19) in {MAX_NEWTON} steps")


def line_minimum(mu: np.ndarray) -> float:
    """The h > 0 minimising -sum(log(1 + h mu)) (sum(mu) > 0), by bisection on its slope."""
    # (at most 0.99 of the way to the boundary, which rounding may misplace)
    lo, hi = 0.0, (0.99 * float(np.min(-1.0 / mu[mu < 0.0])) if np.any(mu < 0.0) else 1e6)
    for _ in range(100):  # to the last bit of h
        h = 0.5 * (lo + hi)
        if h in (lo, hi):
            break
        if float(np.sum(mu / (1.0 + h * mu))) > 0.0:
            lo = h
        else:
            hi = h
    return lo


def symm(M: np.ndarray) -> np.ndarray:
    return 0.5 * (M + M.T)
