"""Pure-Python reference implementations of the FMUs' algorithms, used to test the C code.

* the counter-based generator of ``fmu_src/shared/numerics.h`` (splitmix64, Box-Muller);
* the PWM sequence (PwmSignal), the road profiles (RoadProfile), the sensor noise (QoVPlant);
* the discrete observer (HinfObserver): exact zero-order hold of the linear part of eq (8)
  without the road term (the road velocity is unknown);
* the plant under a zero-order-hold road, integrated with scipy ``solve_ivp``;
* the full-vehicle observer (FullVehicleObserver): its sub-stepped prediction with the four
  dampers' forces and the a posteriori correction.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from cosim.vehicle.model import force_row, state_space
from cosim.vehicle.params import Parameters

_M64 = (1 << 64) - 1
ISO_N0 = 0.1  # cycles/m, ISO 8608 reference spatial frequency
ISO_LANES = 4  # sub-grids of the ISO road's frequencies (ISO_LANES in fmu_src/road/model.c)


def mix64(z: int) -> int:
    """splitmix64 finaliser on 64-bit unsigned integers (as cosim_mix64)."""
    z = (z + 0x9E3779B97F4A7C15) & _M64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
    return z ^ (z >> 31)


def key(seed: int, channel: int, counter: int) -> int:
    """Key of (seed, channel, counter), signed values taken modulo 2^64 (as cosim_key)."""
    h = mix64(seed & _M64)
    h = mix64(h ^ (channel & _M64))
    return mix64(h ^ (counter & _M64))


def uniform(k: int, j: int = 0) -> float:
    """Draw j of key k, uniform in [0, 1) (as cosim_uniform)."""
    return (mix64(k ^ j) >> 11) * (1.0 / 9007199254740992.0)


def gauss(k: int) -> float:
    """Standard normal from key k by Box-Muller (as cosim_gauss)."""
    u1 = 1.0 - uniform(k, 1)
    u2 = uniform(k, 2)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


#: cosim_counter's tolerance (fmu_src/shared/numerics.h): a time this fraction of dt before a
#: grid instant is that instant.
COUNTER_RTOL = 1e-3


def counter(t: float, dt: float) -> int:
    """floor(t / dt + COUNTER_RTOL) (as cosim_counter)."""
    return math.floor(t / dt + COUNTER_RTOL)


# ---------------------------------------------------------------- PwmSignal


def pwm(
    t: float,
    mode: int = 0,
    duty: float = 0.10,
    rand_low: float = 0.05,
    rand_high: float = 0.40,
    sat_low: float = 0.10,
    sat_high: float = 0.35,
    hold: float = 0.5,
    seed: int = 1,
) -> float:
    """The PwmSignal output u at time t."""
    if mode in (1, 2):
        x = uniform(key(seed, 0, counter(t, hold)), 0)
        if mode == 2:  # on/off: either level with equal probability
            return min(max(sat_low if x < 0.5 else sat_high, 0.0), 1.0)
        v = rand_low + (rand_high - rand_low) * x
        return min(max(v, sat_low), sat_high)
    return min(max(duty, 0.0), 1.0)


# ---------------------------------------------------------------- RoadProfile


def bumps(
    t: float,
    height: float = 0.01,
    length: float = 0.2,
    count: int = 3,
    spacing: float = 2.0,
    start: float = 1.0,
) -> tuple[float, float]:
    """(z_r, dz_r) of the bumps profile at time t."""
    z = dz = 0.0
    w = 2.0 * math.pi / length
    for k in range(count):
        tk = start + k * spacing
        if t < tk:
            break
        if t <= tk + length:
            z += 0.5 * height * (1.0 - math.cos(w * (t - tk)))
            dz += 0.5 * height * w * math.sin(w * (t - tk))
    return z, dz


def iso_gd0(iso_class: int) -> float:
    """ISO 8608 class mean Gd(n0) in m^3: 16e-6 * 4^(class-1), class 1..8 = A..H."""
    return 16e-6 * 4.0 ** (iso_class - 1)


def iso_table(
    iso_class: int = 3,
    speed: float = 10.0,
    seed: int = 1,
    scale: float = 0.2,
    n_min: float = 0.02,
    n_max: float = 5.0,
    count: int = 1000,
    track: int = 0,
    coherence_decay: float = 4.0 * math.log(2.0),
    track_width: float = 0.3,
) -> np.ndarray:
    """Sinusoid table (amplitude, omega rad/s, phase) of the ISO road, shape (count, 3).

    Sinusoid k lies in bin k of the ``count`` equal bins of [n_min, n_max] at the offset s_r of
    its lane r = k mod ISO_LANES: n_k = n_min + (k + s_r) dn, s_r = uniform(key(seed, 1, r)),
    so every lane is a uniform grid (the FMU sums each lane by Horner; here term by term).
    ``track`` 1 is the right track: each coefficient a_k e^(j phi_k) becomes a_k (g_k e^(j
    phi_k) + sqrt(1 - g_k^2) e^(j psi_k)), psi_k = 2 pi uniform(key(seed, 3, k)), g_k^2 =
    exp(-coherence_decay n_k track_width) (RoadProfile's track, coherence_decay,
    track_width).
    """
    dn = (n_max - n_min) / count
    gd0 = iso_gd0(iso_class)
    out = np.empty((count, 3))
    offsets = [uniform(key(seed, 1, r), 0) for r in range(ISO_LANES)]
    for k in range(count):
        jit = offsets[k % ISO_LANES]
        phi = 2.0 * math.pi * uniform(key(seed, 2, k), 0)
        nk = n_min + (k + jit) * dn
        gd = gd0 * (ISO_N0 / nk) * (ISO_N0 / nk)
        a = scale * math.sqrt(2.0 * gd * dn)
        if track == 1:
            g = math.exp(-0.5 * coherence_decay * nk * track_width)
            psi = 2.0 * math.pi * uniform(key(seed, 3, k), 0)
            c = a * (g * complex(math.cos(phi), math.sin(phi))
                     + math.sqrt(1.0 - g * g) * complex(math.cos(psi), math.sin(psi)))
            a, phi = abs(c), math.atan2(c.imag, c.real)
        out[k] = (a, 2.0 * math.pi * nk * speed, phi)
    return out


def iso_coherence(n: np.ndarray, coherence_decay: float = 4.0 * math.log(2.0),
                  track_width: float = 0.3) -> np.ndarray:
    """The squared coherence of RoadProfile's two tracks at n cycles/m."""
    return np.exp(-coherence_decay * np.asarray(n) * track_width)


def iso_road(t: np.ndarray, table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(z_r, dz_r) of the ISO road at the times t from :func:`iso_table`."""
    t = np.asarray(t, dtype=float)
    arg = np.outer(t, table[:, 1]) + table[:, 2]
    z = np.cos(arg) @ table[:, 0]
    dz = -np.sin(arg) @ (table[:, 0] * table[:, 1])
    return z, dz


def iso_psd(n: np.ndarray, iso_class: int = 3, scale: float = 0.2) -> np.ndarray:
    """Target displacement PSD scale^2 Gd(n0) (n/n0)^-2, m^3 (one-sided, spatial)."""
    return scale**2 * iso_gd0(iso_class) * (np.asarray(n) / ISO_N0) ** -2


def chirp(
    t: float,
    f0: float = 0.5,
    f1: float = 50.0,
    amplitude: float = 0.002,
    duration: float = 20.0,
    start: float = 0.0,
) -> tuple[float, float]:
    """(z_r, dz_r) of the linear chirp at time t."""
    tau = t - start
    if not 0.0 <= tau <= duration:
        return 0.0, 0.0
    ph = 2.0 * math.pi * (f0 * tau + (f1 - f0) * tau * tau / (2.0 * duration))
    return (
        amplitude * math.sin(ph),
        amplitude * math.cos(ph) * 2.0 * math.pi * (f0 + (f1 - f0) * tau / duration),
    )


# ---------------------------------------------------------------- HinfObserver


@dataclass
class DiscreteObserver:
    """The HinfObserver algorithm: x(t+h) = Phi x + Gam (L y + B F_NL(x) u), N = A - L C.

    ``input_hold`` 1 (first-order hold): y is the sample at t+h and varies linearly from the
    previous sample ``y0`` over the step: + Gam2 L (y - y0).
    """

    p: Parameters
    L: np.ndarray
    x: np.ndarray = field(default_factory=lambda: np.zeros(5))
    input_hold: int = 0
    y0: np.ndarray = field(default_factory=lambda: np.zeros(2))
    _h: float = field(default=0.0, repr=False)
    _phi: np.ndarray = field(default_factory=lambda: np.zeros((5, 5)), repr=False)
    _gam: np.ndarray = field(default_factory=lambda: np.zeros((5, 5)), repr=False)
    _gam2: np.ndarray = field(default_factory=lambda: np.zeros((5, 5)), repr=False)

    def __post_init__(self) -> None:
        ss = state_space(self.p)
        self.L = np.asarray(self.L, dtype=float).reshape(5, 2)
        self.x = np.asarray(self.x, dtype=float).copy()
        self.A, self.C, self.B = ss.A, ss.C, ss.B[:, 0]
        self.N = self.A - self.L @ self.C

    def _discretise(self, h: float) -> None:
        m = np.zeros((15, 15))
        m[:5, :5] = self.N * h
        m[:5, 5:10] = np.eye(5) * h
        m[5:10, 10:] = np.eye(5)
        e = expm(m)
        self._phi, self._gam, self._gam2, self._h = e[:5, :5], e[:5, 5:10], e[:5, 10:], h

    def step(self, acc_s: float, acc_us: float, u: float, h: float) -> None:
        """Advance over h with y = (acc_s, acc_us) and u held."""
        if h != self._h:
            self._discretise(h)
        p, x = self.p, self.x
        y = np.array([acc_s, acc_us])
        y0 = np.asarray(self.y0, dtype=float) if self.input_hold == 1 else y
        fnl = p.f_c * math.tanh(p.a_vel * (x[1] - x[3]) + p.a_disp * x[0])
        v = self.L @ y0 + self.B * fnl * min(max(u, 0.0), 1.0)
        self.x = self._phi @ x + self._gam @ v + self._gam2 @ (self.L @ (y - y0))
        self.y0 = y

    def outputs(self) -> dict[str, float]:
        """The FMU outputs at the current estimate."""
        x = self.x
        acc = self.C @ x
        out = {
            "F_D_hat": float(force_row(self.p)[0] @ x),
            "acc_s_hat": float(acc[0]),
            "acc_us_hat": float(acc[1]),
        }
        for name, val in zip(("z_def", "dz_s", "t_def", "dz_us", "F_ER"), x, strict=True):
            out[f"xhat_{name}"] = float(val)
        return out


def run_observer(
    p: Parameters,
    L: np.ndarray,
    times: Sequence[float],
    acc_s: Sequence[float],
    acc_us: Sequence[float],
    u: Sequence[float],
    x0: Sequence[float] | None = None,
    input_hold: int = 0,
) -> dict[str, np.ndarray]:
    """Run the reference observer over the grid ``times``; index 0 = initial estimate.

    ``input_hold`` 0: inputs at times[k] held to times[k+1]. 1: the step to times[k+1] gets
    the samples at times[k+1] and interpolates from those at times[k] (u at k+1 held).
    """
    obs = DiscreteObserver(p, np.asarray(L), np.zeros(5) if x0 is None else np.asarray(x0),
                           input_hold=input_hold, y0=np.array([acc_s[0], acc_us[0]]))
    rows = [obs.outputs()]
    for k in range(len(times) - 1):
        j = k + 1 if input_hold == 1 else k
        obs.step(acc_s[j], acc_us[j], u[j], times[k + 1] - times[k])
        rows.append(obs.outputs())
    return {n: np.array([r[n] for r in rows]) for n in rows[0]}


# ---------------------------------------------------------------- QoVPlant


def _plant_rhs(p: Parameters, z_r: float, u: float):
    def rhs(_t: float, s: np.ndarray) -> list[float]:
        z_s, dz_s, z_us, dz_us, f_er = s
        z_def, dz_def = z_s - z_us, dz_s - dz_us
        f_d = p.k_0 * z_def + p.c_0 * dz_def + f_er
        fnl = p.f_c * math.tanh(p.a_vel * dz_def + p.a_disp * z_def)
        return [
            dz_s,
            (-p.k_s * z_def - f_d) / p.m_s,
            dz_us,
            (p.k_s * z_def + f_d - p.k_t * (z_us - z_r)) / p.m_us,
            (fnl * u - f_er) / p.tau,
        ]

    return rhs


def plant_outputs(p: Parameters, s: np.ndarray, z_r: float, u: float) -> dict[str, float]:
    """Clean plant outputs for the absolute state s = [z_s, dz_s, z_us, dz_us, F_ER]."""
    d = _plant_rhs(p, z_r, u)(0.0, s)
    z_def, dz_def = s[0] - s[2], s[1] - s[3]
    return {
        "acc_s_clean": d[1], "acc_us_clean": d[3],
        "F_D": p.k_0 * z_def + p.c_0 * dz_def + s[4],
        "z_def": z_def, "dz_def": dz_def, "dz_s": s[1], "t_def": s[2] - z_r,
        "dz_us": s[3], "F_ER": s[4], "z_s": s[0], "z_us": s[2],
    }


def run_plant(
    p: Parameters,
    times: Sequence[float],
    z_r: Sequence[float],
    u: Sequence[float],
    x0: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0),
    rtol: float = 1e-10,
) -> dict[str, np.ndarray]:
    """The plant of eqs (1)-(6) with z_r and u held over each interval (zero-order hold).

    Inputs at times[k] hold until times[k+1]; outputs are evaluated at every grid point with
    the input of that point (index 0: the initial state). x0 = [z_def, dz_s, t_def, dz_us, F_ER].
    """
    z_us = x0[2] + z_r[0]
    s = np.array([z_us + x0[0], x0[1], z_us, x0[3], x0[4]], dtype=float)
    rows = [plant_outputs(p, s, z_r[0], u[0])]
    for k in range(len(times) - 1):
        uk = min(max(u[k], 0.0), 1.0)
        sol = solve_ivp(_plant_rhs(p, z_r[k], uk), (times[k], times[k + 1]), s,
                        method="DOP853", rtol=rtol, atol=1e-14)
        s = sol.y[:, -1]
        rows.append(plant_outputs(p, s, z_r[k + 1], min(max(u[k + 1], 0.0), 1.0)))
    return {n: np.array([r[n] for r in rows]) for n in rows[0]}


def sensor_noise(t: float, seed: int = 1, channel: int = 0, dt: float = 0.001) -> float:
    """Unit-variance sensor noise sample of QoVPlant at time t (channel 0: acc_s, 1: acc_us)."""
    return gauss(key(seed, channel, counter(t, dt)))


def run_plant_velocity_road(
    p: Parameters,
    times: Sequence[float],
    z_r0: float,
    dz_r: Sequence[float],
    u: Sequence[float],
    x0: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0),
    rtol: float = 1e-10,
) -> dict[str, np.ndarray]:
    """QoVPlant with road_input = 1: the road height starts at z_r0 and integrates dz_r held.

    dz_r[k] and u[k] hold over [times[k], times[k+1]); outputs at every grid point.
    """
    z_us = x0[2] + z_r0
    s = np.array([z_us + x0[0], x0[1], z_us, x0[3], x0[4], z_r0], dtype=float)

    def rhs_of(v_road: float, uk: float):
        def rhs(t: float, y: np.ndarray) -> list[float]:
            return [*_plant_rhs(p, y[5], uk)(t, y[:5]), v_road]

        return rhs

    def outputs(y: np.ndarray, uk: float) -> dict[str, float]:
        return plant_outputs(p, y[:5], y[5], uk)

    rows = [outputs(s, u[0])]
    for k in range(len(times) - 1):
        uk = min(max(u[k], 0.0), 1.0)
        sol = solve_ivp(rhs_of(dz_r[k], uk), (times[k], times[k + 1]), s, method="DOP853",
                        rtol=rtol, atol=1e-14)
        s = sol.y[:, -1]
        rows.append(outputs(s, min(max(u[k + 1], 0.0), 1.0)))
    return {n: np.array([r[n] for r in rows]) for n in rows[0]}


# ---------------------------------------------------------------- SemiActiveController


def controller_duty(law: int, F: float, dz_s: float, dz_us: float, z_def: float,
                    dz_def: float, p: Parameters, *, c_sky: float = 40.0, c_gnd: float = 5.0,
                    k_f: float = 0.5, u_min: float = 0.0, u_max: float = 1.0,
                    duty: float = 0.35, f_full_sky: float = 2.625,
                    f_full_gnd: float = 0.164, tanh_min: float = 0.3) -> tuple[float, float]:
    """(u, F_des) of the SemiActiveController's laws at the inputs: 0 fixed, 1 skyhook and
    2 groundhook by modulated clipped-optimal force feedback (Dyke et al. 1996: on while the
    force has the desired sign and is too small, the duty in proportion to the shortfall up to
    f_full, full beyond it or at any shortfall when f_full is 0), 3 force tracking of the
    skyhook force through the inverse damper model of eqs 2-5 (its tanh not below tanh_min)
    with force feedback."""
    if law == 0:
        return duty, 0.0
    f_des = c_sky * dz_s if law in (1, 3) else -c_gnd * dz_us
    if law == 3:
        th = math.tanh(p.a_vel * dz_def + p.a_disp * z_def)
        if abs(th) < 1e-9:
            return u_min, f_des
        u_ff = (f_des - p.k_0 * z_def - p.c_0 * dz_def) / (
            p.f_c * math.copysign(max(abs(th), tanh_min), th))
        u = u_ff + k_f * (f_des - F) * math.copysign(1.0, th) / p.f_c
        return min(max(u, u_min), u_max), f_des
    if (f_des - F) * F <= 0.0:
        return u_min, f_des
    full = f_full_sky if law == 1 else f_full_gnd
    if full <= 0.0 or abs(f_des - F) >= full:
        return u_max, f_des
    return u_min + (u_max - u_min) * abs(f_des - F) / full, f_des


class ObserverModelLike(Protocol):
    """The matrices of an observer model (:class:`cosim.design.observer_model.ObserverModel`)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    J: np.ndarray


def run_car_observer(model: ObserverModelLike, f_c: float, tau: float, K: np.ndarray,
                     y: np.ndarray, u: np.ndarray, h: float, substep: float = 0.0,
                     field_lag: bool = False, input_hold: int = 1,
                     x0: np.ndarray | None = None) -> np.ndarray:
    """FullVehicleObserver's estimates x^ after each step of h (rows of ``y``: the
    measurements given before each step, in the model's C order; ``u``: the four duties):
    ceil(h / substep) sub-steps x^ <- Ad x^ + Bd f(x^), f_c = f_c tanh(J_c x^) u'_c, and the
    correction x^ += K (y - C x^) after (input_hold 1) or before (0) them. Row 0 is the
    initial estimate."""
    n, k = model.A.shape[0], model.B.shape[1]
    m = math.ceil(h / substep - 1e-9) if substep > 0 and h / substep > 1.0 else 1
    d = h / m
    big = np.zeros((n + k, n + k))
    big[:n, :n], big[:n, n:] = model.A * d, model.B * d
    e = expm(big)
    ad, bd = e[:n, :n], e[:n, n:]
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float)
    ueff = np.array(u[0], dtype=float)
    out = [x.copy()]
    for row in range(1, len(y)):
        if input_hold == 0:
            x = x + K @ (y[row] - model.C @ x)
        duty = ueff if field_lag else u[row]
        for _ in range(m):
            x = ad @ x + bd @ (f_c * np.tanh(model.J @ x) * duty)
        if input_hold == 1:
            x = x + K @ (y[row] - model.C @ x)
        if field_lag:
            ueff = ueff + (u[row] - ueff) * -math.expm1(-h / tau)
        out.append(x.copy())
    return np.array(out)
