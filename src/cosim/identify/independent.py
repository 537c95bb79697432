"""Recordings from an independent quarter car: the test data of ``cosim identify``.

A fit judged on recordings of the model it fits proves the code, not the estimator. This
module simulates the rig's quarter car separately from the QoVPlant FMU's C, with what a rig
has and the FMU's co-simulation does not:

- **a continuous road**: its own ISO 8608 profile (:func:`road_table`: sinusoids on a
  jittered logarithmic grid, seeded by numpy, not RoadProfile's), evaluated exactly at 20 us
  knots and as a cubic Hermite curve between them;
- **a duty that acts from its sample on** (a digital controller's zero-order hold), or,
  with ``duty_clock="free"``, one that changes between samples (a controller on its own
  clock): the recording shows it at the next sample;
- **another integrator at a finer step**: scipy's DOP853 (LSODA for the stiff hysteretic
  dampers), tolerance 1e-10, restarted at every change of the duty;
- **the recording starting in motion**, ``warmup`` seconds after the car left rest;
- four dampers, written here from their papers: the tanh damper with the lag on the force
  (eqs 2-6) or on the field, Bouc-Wen and Spencer's modified Bouc-Wen (Spencer et al.
  1997, eqs 1-6; parameter values from :func:`cosim.vehicle.dampers.plant_defaults`, the
  rig's rescaling of their Table 1);
- seeded white noise on every recorded channel.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from cosim.identify.fit import FIELDS
from cosim.vehicle.dampers import plant_defaults
from cosim.vehicle.params import Parameters, load_parameters

#: The dampers it simulates (the names of cosim.identify.models' candidates).
DAMPERS = ("tanh", "tanh-field", "bouc-wen", "spencer")
#: ISO 8608's reference spatial frequency n0, cycles/m (written here apart from the road
#: FMU's C and its test oracle).
ISO_N0 = 0.1
#: Noise std of each channel by default: 0.05 m/s2 on both accelerometers, 0.2 N on the load
#: cell (0.7 % of the +-30 N range), 10 um on the LVDT, none on the actuator position.
NOISE = {"acc_s": 0.05, "acc_us": 0.05, "F_D": 0.2, "z_def": 1e-5, "z_r": 0.0}
#: s, spacing of the road's exact knots (its Hermite error at 50 Hz is 1e-10 of the value).
ROAD_KNOT = 2e-5
RTOL = 1e-10


def iso_gd0(iso_class: int) -> float:
    """ISO 8608's class mean Gd(n0), m^3: 16e-6 * 4^(class - 1), class 1..8 = A..H."""
    return 16e-6 * 4.0 ** (iso_class - 1)


def road_table(seed: int, *, iso_class: str = "C", speed: float = 10.0, scale: float = 0.2,
               n_min: float = 0.02, n_max: float = 5.0, count: int = 300
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(amplitude m, omega rad/s, phase) of an ISO 8608 road: ``count`` sinusoids, one in
    each bin of a logarithmic grid of [n_min, n_max] cycles/m at a random place, amplitude
    scale sqrt(2 Gd(n) dn), Gd(n) = Gd(n0) (n / n0)^-2 (defaults: class C at 1:5 and 10 m/s,
    0.2-50 Hz, the scenarios' road)."""
    rng = np.random.default_rng([seed, 1])
    edges = np.geomspace(n_min, n_max, count + 1)
    n = edges[:-1] * (edges[1:] / edges[:-1]) ** rng.random(count)
    gd0 = iso_gd0("ABCDEFGH".index(iso_class.upper()) + 1)
    amp = scale * np.sqrt(2.0 * gd0 * (ISO_N0 / n) ** 2 * np.diff(edges))
    return amp, 2.0 * math.pi * n * speed, 2.0 * math.pi * rng.random(count)


def _road(table: tuple[np.ndarray, np.ndarray, np.ndarray], stop: float
          ) -> Callable[[float], float]:
    amp, omega, phase = table
    knots = np.arange(0.0, stop + 3 * ROAD_KNOT, ROAD_KNOT)
    z, v = np.empty(len(knots)), np.empty(len(knots))
    for a in range(0, len(knots), 4096):  # in chunks: 4096 x count angles at a time
        arg = np.outer(knots[a:a + 4096], omega) + phase
        z[a:a + 4096] = np.cos(arg) @ amp
        v[a:a + 4096] = -(np.sin(arg) @ (amp * omega)) * ROAD_KNOT
    z, v = z.tolist(), v.tolist()
    last = len(z) - 2

    def road(t: float) -> float:
        i = min(int(t / ROAD_KNOT), last)
        s = t / ROAD_KNOT - i
        s2 = s * s
        return ((2 * s - 3) * s2 + 1) * z[i] + ((s - 2) * s + 1) * s * v[i] \
            + (3 - 2 * s) * s2 * z[i + 1] + (s - 1) * s2 * v[i + 1]

    return road


def duty_sequence(seed: int, stop: float, rate: float, *, kind: str = "random",
                  hold: float = 0.5, clock: str = "sample") -> tuple[np.ndarray, np.ndarray]:
    """(change times, levels): ``random`` levels uniform in [0, 1], or ``onoff`` 0 / 1
    alternating, each held ``hold`` s; ``clock`` "sample" changes at samples (a multiple of
    1/rate: those of :func:`independent_recording` are snapped to its samples), "free"
    anywhere (jittered by up to a third of the hold)."""
    rng = np.random.default_rng([seed, 2])
    n = int(stop / hold) + 2
    times = hold * np.arange(n, dtype=float)
    if clock == "free":
        times[1:] += rng.uniform(-hold / 3, hold / 3, n - 1)
    elif clock == "sample":
        times = np.round(times * rate) / rate
    else:
        raise ValueError(f"clock: 'sample' or 'free', got {clock!r}")
    if kind == "random":
        levels = rng.uniform(0.0, 1.0, n)
    elif kind == "onoff":
        levels = (np.arange(n) % 2).astype(float)
    else:
        raise ValueError(f"kind: 'random' or 'onoff', got {kind!r}")
    return times, levels


def _damper_rates(damper: str, p: Parameters, h: Mapping[str, float]
                  ) -> tuple[int, Callable[[float, float, float, np.ndarray], tuple[float, list]]]:
    """(extra states, f(z, dz, u, extra) -> (F_D, their rates)) of one damper."""
    if damper == "tanh":
        def tanh_force(z: float, dz: float, u: float, x: np.ndarray) -> tuple[float, list]:
            fnl = p.f_c * math.tanh(p.a_vel * dz + p.a_disp * z)
            return p.k_0 * z + p.c_0 * dz + x[0], [(fnl * u - x[0]) / p.tau]
        return 1, tanh_force
    if damper == "tanh-field":
        def tanh_field(z: float, dz: float, u: float, x: np.ndarray) -> tuple[float, list]:
            fnl = p.f_c * math.tanh(p.a_vel * dz + p.a_disp * z)
            return p.k_0 * z + p.c_0 * dz + fnl * x[0], [(u - x[0]) / p.tau]
        return 1, tanh_field
    if damper == "bouc-wen":
        def bouc_wen(z: float, dz: float, u: float, x: np.ndarray) -> tuple[float, list]:
            ue, w = x
            dw = -h["bw_gamma"] * abs(dz) * w * abs(w) - h["bw_beta"] * dz * w * w \
                + h["bw_A"] * dz
            return (p.k_0 * z + p.c_0 * dz + h["bw_alpha"] * ue * w,
                    [(u - ue) / p.tau, dw])
        return 2, bouc_wen
    if damper == "spencer":
        def spencer(z: float, dz: float, u: float, x: np.ndarray) -> tuple[float, list]:
            ue, w, y = x
            c0 = h["sp_c0a"] + h["sp_c0b"] * ue
            c1 = h["sp_c1a"] + h["sp_c1b"] * ue
            alpha = h["sp_alpha_a"] + h["sp_alpha_b"] * ue
            dy = (alpha * w + c0 * dz + h["sp_k0"] * (z - y)) / (c0 + c1)
            v = dz - dy
            dw = -h["sp_gamma"] * abs(v) * w * abs(w) - h["sp_beta"] * v * w * w \
                + h["sp_A"] * v
            return c1 * dy + h["sp_k1"] * z, [(u - ue) / p.tau, dw, dy]
        return 3, spencer
    raise ValueError(f"damper: one of {DAMPERS}, got {damper!r}")


def independent_recording(damper: str = "tanh", *, parameters: Parameters | None = None,
                          duration: float = 8.0, rate: float = 1000.0, warmup: float = 1.0,
                          seed: int = 1, duty: str = "random", hold: float = 0.5,
                          duty_clock: str = "sample", noise: Mapping[str, float] | None = None,
                          road: Mapping[str, float | str] | None = None) -> np.ndarray:
    """A recording (the fields of :data:`~cosim.identify.fit.FIELDS`) of ``duration`` s at
    ``rate`` Hz from the independent quarter car with ``damper`` and ``parameters`` (default
    Table 1's; the hysteretic dampers take :func:`plant_defaults` of them), starting
    ``warmup`` s after the car left rest on its road. ``noise``: std per channel (default
    :data:`NOISE`; 0 for none), drawn with ``seed``; ``road``: :func:`road_table` options."""
    from scipy.integrate import solve_ivp

    p = parameters if parameters is not None else load_parameters()
    extra, force = _damper_rates(damper, p, plant_defaults(p))
    stop = warmup + duration
    z_r = _road(road_table(seed, **(road or {})), stop)
    changes, levels = duty_sequence(seed, stop, rate, kind=duty, hold=hold, clock=duty_clock)
    if duty_clock == "sample":  # on the samples' own floating-point times
        changes = warmup + np.round((changes - warmup) * rate) / rate

    def rates(t: float, s: np.ndarray, u: float) -> list[float]:
        zs, vs, zu, vu = s[:4]
        z, dz = zs - zu, vs - vu
        f, dx = force(z, dz, u, s[4:])
        return [vs, (-p.k_s * z - f) / p.m_s, vu, (p.k_s * z + f - p.k_t * (zu - z_r(t))) / p.m_us,
                *dx]

    samples = warmup + np.arange(round(duration * rate) + 1) / rate
    states = np.empty((len(samples), 4 + extra))
    # the level acting at each sample (a change at a sample shows there)
    duty_at = levels[np.searchsorted(changes, samples, side="right") - 1]
    s = np.zeros(4 + extra)
    s[0] = s[2] = z_r(0.0)
    method = "DOP853" if damper.startswith("tanh") else "LSODA"
    bounds = [*(c for c in changes if 0.0 < c < stop), stop]
    t0, level = 0.0, levels[0]
    for j, t1 in enumerate(bounds):
        inside = (samples >= t0) & (samples < t1) if j < len(bounds) - 1 else samples >= t0
        sol = solve_ivp(rates, (t0, t1), s, method=method, rtol=RTOL, atol=1e-12,
                        args=(level,), dense_output=True)
        if not sol.success:
            raise RuntimeError(f"the independent plant failed near t = {sol.t[-1]:.6g} s "
                               f"({sol.message})")
        if inside.any():
            states[inside] = sol.sol(samples[inside]).T
        s = sol.y[:, -1]
        t0, level = t1, levels[min(j + 1, len(levels) - 1)]
    return _sensors(states, samples, duty_at, z_r, force, p, warmup, seed, noise)


def _sensors(states: np.ndarray, samples: np.ndarray, duty_at: np.ndarray,
             z_r: Callable[[float], float], force: Callable, p: Parameters, warmup: float,
             seed: int, noise: Mapping[str, float] | None) -> np.ndarray:
    out = np.zeros(len(samples), dtype=[(n, "f8") for n in FIELDS])
    road = np.array([z_r(t) for t in samples])
    z = states[:, 0] - states[:, 2]
    dz = states[:, 1] - states[:, 3]
    f = np.array([force(a, b, u, x)[0] for a, b, u, x in zip(z, dz, duty_at, states[:, 4:],
                                                              strict=True)])
    clean = {"time": samples - warmup, "u": duty_at, "z_r": road, "F_D": f, "z_def": z,
             "acc_s": (-p.k_s * z - f) / p.m_s,
             "acc_us": (p.k_s * z + f - p.k_t * (states[:, 2] - road)) / p.m_us}
    std = {**NOISE, **(noise or {})}
    draws = np.random.default_rng([seed, 3]).standard_normal((len(samples), len(std)))
    for n in FIELDS:
        out[n] = clean[n]
    for j, (n, sd) in enumerate(std.items()):
        out[n] = out[n] + sd * draws[:, j]
    return out
