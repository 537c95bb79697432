"""Python references of the rig FMUs' algorithms, used to test the C code.

* QoVPlant with its realism options (damper model, lag on the field, tyre lift-off),
  integrated with scipy ``solve_ivp``;
* SensorChain: noise, the exactly discretised anti-alias filter, delay, bias and ADC;
* HinfObserver with a structure (:class:`~cosim.design.observer_model.ObserverStructure`):
  the continuous-gain and the discrete-gain steps.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm, matrix_balance

from cosim.design.observer_model import ObserverStructure, observer_model
from cosim.vehicle.params import Parameters
from oracles.reference import counter, gauss, key

# ---------------------------------------------------------------- QoVPlant with realism


def _bouc_wen(z: float, v: float, A: float, beta: float, gamma: float) -> float:
    return -gamma * abs(v) * z * abs(z) - beta * v * z * z + A * v


def _damper(p: Parameters, o: Mapping[str, float], s: np.ndarray, z: float, dz: float,
            u: float) -> tuple[float, float, list[float]]:
    """(F_D, F_ER, rates of [F_ER, u_eff, z_bw, y_sp]) of QoVPlant's damper."""
    field = o["damper_lag"] == 1
    ue = s[6] if field else u
    due = (u - s[6]) / p.tau if field else 0.0
    if o["damper_model"] == 2:
        c0 = o["sp_c0a"] + o["sp_c0b"] * ue
        c1 = o["sp_c1a"] + o["sp_c1b"] * ue
        alpha = o["sp_alpha_a"] + o["sp_alpha_b"] * ue
        dy = (alpha * s[7] + c0 * dz + o["sp_k0"] * (z - s[8])) / (c0 + c1)
        dzb = _bouc_wen(s[7], dz - dy, o["sp_A"], o["sp_beta"], o["sp_gamma"])
        f_d = c1 * dy + o["sp_k1"] * z
        return f_d, f_d - p.k_0 * z - p.c_0 * dz, [0.0, due, dzb, dy]
    dzb = 0.0
    if o["damper_model"] == 1:
        dzb = _bouc_wen(s[7], dz, o["bw_A"], o["bw_beta"], o["bw_gamma"])
        f_ctrl = o["bw_alpha"] * ue * s[7]
    else:
        f_ctrl = p.f_c * math.tanh(p.a_vel * dz + p.a_disp * z) * ue
    if field:
        return p.k_0 * z + p.c_0 * dz + f_ctrl, f_ctrl, [0.0, due, dzb, 0.0]
    return (p.k_0 * z + p.c_0 * dz + s[4], s[4],
            [(f_ctrl - s[4]) / p.tau, 0.0, dzb, 0.0])


def damper(p: Parameters, o: Mapping[str, float], s: np.ndarray, z: float, dz: float,
           u: float) -> tuple[float, float, list[float]]:
    """(F_D, F_ER, rates of [F_ER, u_eff, z_bw, y_sp]) of QoVPlant's damper for its state
    vector s (F_ER, u_eff, z_bw, y_sp at s[4], s[6], s[7], s[8]); FullVehiclePlant's dampers
    are the same (fmu_src/shared/er_damper.h)."""
    return _damper(p, o, s, z, dz, u)


def _tyre(p: Parameters, o: Mapping[str, float], t_def: float) -> float:
    f = -p.k_t * t_def
    return max(f, -(p.m_s + p.m_us) * o["g"]) if o["tyre_liftoff"] == 1 else f


def rig_plant_rates(p: Parameters, o: Mapping[str, float], s: np.ndarray, dz_r: float,
                    u: float) -> tuple[np.ndarray, float, float, float]:
    """(ds, F_D, F_ER, tyre force) for s = [z_s, dz_s, z_us, dz_us, F_ER, road, u_eff, z_bw,
    y_sp] with road_input 1 (the road integrated from dz_r)."""
    z, dz = s[0] - s[2], s[1] - s[3]
    f_d, f_er, rates = _damper(p, o, s, z, dz, u)
    f_t = _tyre(p, o, s[2] - s[5])
    ds = np.array([s[1], (-p.k_s * z - f_d) / p.m_s, s[3], (p.k_s * z + f_d + f_t) / p.m_us,
                   rates[0], dz_r, rates[1], rates[2], rates[3]])
    return ds, f_d, f_er, f_t


def run_rig_plant(p: Parameters, options: Mapping[str, float], times: Sequence[float],
                  dz_r: Sequence[float], u: Sequence[float], rtol: float = 1e-9
                  ) -> dict[str, np.ndarray]:
    """QoVPlant (road_input 1, road starting at 0, the plant at rest) with dz_r[k], u[k] held
    over [times[k], times[k+1]); outputs at every grid point."""
    s = np.zeros(9)
    s[6] = u[0]
    names = ("F_D", "F_ER", "F_tyre", "z_def", "dz_def", "acc_s_clean", "acc_us_clean",
             "u_eff")

    def outputs(state: np.ndarray, k: int) -> list[float]:
        ds, f_d, f_er, f_t = rig_plant_rates(p, options, state, dz_r[k], u[k])
        ue = state[6] if options["damper_lag"] == 1 else u[k]
        return [f_d, f_er, f_t, state[0] - state[2], state[1] - state[3], ds[1], ds[3], ue]

    rows = [outputs(s, 0)]
    for k in range(len(times) - 1):
        sol = solve_ivp(lambda _t, y, k=k: rig_plant_rates(p, options, y, dz_r[k], u[k])[0],
                        (times[k], times[k + 1]), s, method="LSODA", rtol=rtol, atol=1e-14)
        s = sol.y[:, -1]
        rows.append(outputs(s, min(k + 1, len(times) - 1)))
    arr = np.array(rows)
    return {n: arr[:, j] for j, n in enumerate(names)}


# ---------------------------------------------------------------- SensorChain


def run_sensor_chain(times: Sequence[float], a: Sequence[float], *, filter_: int = 1,
                     cutoff: float = 200.0, damping: float = 1 / math.sqrt(2),
                     delay: float = 0.0, bias: float = 0.0, noise_std: float = 0.0,
                     noise_dt: float = 1e-3, noise_seed: int = 1, adc: int = 0,
                     adc_bits: int = 16, adc_range: float = 100.0, input_hold: int = 1,
                     scale: float = 1.0) -> dict[str, np.ndarray]:
    """SensorChain over the grid ``times`` with the input samples ``a`` (a[k] at times[k])."""
    t = np.asarray(times, dtype=float)

    def inp(k: int) -> float:
        n = noise_std * gauss(key(noise_seed, 0, counter(t[k], noise_dt))) if noise_std else 0.0
        return scale * float(a[k]) + n

    w = 2.0 * math.pi * cutoff
    A = np.array([[0.0, 1.0], [-w * w, -2.0 * damping * w]])
    b = np.array([0.0, w * w])
    x = np.array([inp(0), 0.0])
    filt = [inp(0)]
    cache: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for k in range(len(t) - 1):
        h = t[k + 1] - t[k]
        a1 = inp(k + 1) if input_hold == 1 else inp(k)
        a0 = inp(k)
        if filter_:
            if h not in cache:
                m = np.zeros((6, 6))
                m[:2, :2] = A * h
                m[:2, 2:4] = np.eye(2) * h
                m[2:4, 4:] = np.eye(2)
                e = expm(m)
                cache[h] = (e[:2, :2], e[:2, 2:4] @ b, e[:2, 4:] @ b)
            phi, g1, g2 = cache[h]
            x = phi @ x + g1 * a0 + g2 * (a1 - a0)
            filt.append(float(x[0]))
        else:
            filt.append(a1)
    filt_a = np.array(filt)
    if delay > 0.0:
        v = np.interp(t - delay, t, filt_a, left=filt_a[0])
    elif filter_:
        v = filt_a
    else:
        v = np.array([inp(k) for k in range(len(t))])
    analog = v + bias
    y = analog.copy()
    if adc:
        q = 2.0 * adc_range / 2.0**adc_bits
        top = 2.0 ** (adc_bits - 1)
        y = np.clip(np.floor(analog / q + 0.5), -top, top - 1.0) * q
    return {"y": y, "y_analog": analog}


# ---------------------------------------------------------------- HinfObserver, structured


def run_structured_observer(p: Parameters, s: ObserverStructure, L: np.ndarray,
                            design_step: float, times: Sequence[float],
                            acc_s: Sequence[float], acc_us: Sequence[float],
                            u: Sequence[float], x0: Sequence[float] | None = None,
                            input_hold: int = 1, *, predict_substep: float = 0.0,
                            schedule: tuple[Sequence[float], np.ndarray] | None = None,
                            sampling: int = 0) -> dict[str, np.ndarray]:
    """HinfObserver with structure ``s`` and gain ``L`` (n x 2) over the grid ``times``.

    Samples k+1 are given before the step to times[k+1] (input_hold 1, as under Gauss-Seidel);
    with input_hold 0 the step to times[k+1] gets the samples k. Index 0 is the initial
    estimate. ``design_step`` 0: continuous gain; > 0: discrete gain K = design_step L, the
    prediction in sub-steps of at most ``predict_substep``, the gain interpolated on the
    duty between the points of ``schedule`` (duties, gains k x n x 2), and with ``sampling``
    1 a sample only at the steps that reach the next multiple of design_step.
    """
    from cosim.design.prediction import substeps

    m = observer_model(p, s)
    n = m.n
    L = np.asarray(L, dtype=float).reshape(n, 2)
    x = np.zeros(n)
    x[:5] = np.zeros(5) if x0 is None else np.asarray(x0, dtype=float)
    if s.filter:
        x[5], x[7] = acc_s[0], acc_us[0]
    ue = u[0]
    y0 = np.array([acc_s[0], acc_us[0]])
    out_f, out_b = [float(m.cF[0] @ x)], [_bias(s, x)]
    cache: dict[float, tuple[np.ndarray, ...]] = {}
    t_last = times[0]
    for k in range(len(times) - 1):
        j = k + 1 if input_hold == 1 else k
        h = times[k + 1] - times[k]
        if sampling == 1:
            if times[k + 1] < t_last + design_step * (1.0 - 1e-6):
                out_f.append(out_f[-1])
                out_b.append(out_b[-1])
                continue
            h = times[k + 1] - t_last
            t_last = times[k + 1]
        y = np.array([acc_s[j], acc_us[j]])
        uk = min(max(u[j], 0.0), 1.0)
        if h not in cache:
            cache[h] = _matrices(m, L, design_step, h, substeps(h, predict_substep))
        udrive = ue if s.damper_lag == "field" else uk

        def fnl(xx: np.ndarray, ud: float = udrive) -> float:
            return p.f_c * math.tanh(p.a_vel * (xx[1] - xx[3]) + p.a_disp * xx[0]) * ud

        if design_step > 0.0:
            ad, bd = cache[h]
            K = design_step * (L if schedule is None else _scheduled(schedule, udrive))
            if input_hold == 0:
                x = x + K @ (y - m.C @ x)
            for _ in range(substeps(h, predict_substep)):
                x = ad @ x + bd * fnl(x)
            if input_hold == 1:
                x = x + K @ (y - m.C @ x)
        else:
            phi, gam, gam2 = cache[h]
            yy0 = y0 if input_hold == 1 else y
            v = L @ yy0
            v[4] += fnl(x) / m.tau_f
            x = phi @ x + gam @ v + gam2 @ (L @ (y - yy0))
        if s.damper_lag == "field":
            ue += (uk - ue) * -math.expm1(-h / p.tau)
        y0 = y
        out_f.append(float(m.cF[0] @ x))
        out_b.append(_bias(s, x))
    return {"F_D_hat": np.array(out_f), "bias_s_hat": np.array([b[0] for b in out_b]),
            "bias_us_hat": np.array([b[1] for b in out_b])}


def _scheduled(schedule: tuple[Sequence[float], np.ndarray], u: float) -> np.ndarray:
    """The gain at duty u, interpolated linearly between the schedule's points."""
    duties, gains = np.asarray(schedule[0], dtype=float), np.asarray(schedule[1], dtype=float)
    u = min(max(u, 0.0), 1.0)
    k = 1
    while k < len(duties) - 1 and u > duties[k]:
        k += 1
    a = min(max((u - duties[k - 1]) / (duties[k] - duties[k - 1]), 0.0), 1.0)
    return gains[k - 1] + a * (gains[k] - gains[k - 1])


def _bias(s: ObserverStructure, x: np.ndarray) -> tuple[float, float]:
    if not s.bias_states:
        return 0.0, 0.0
    b0 = 5 + 4 * s.filter
    return float(x[b0]), float(x[b0 + 1])


def _expm(a: np.ndarray) -> np.ndarray:
    """expm on the balanced matrix (as the FMU's cosim_expm_balanced)."""
    b, (scale, _) = matrix_balance(a, permute=False, separate=True)
    return expm(b) * scale[:, None] / scale[None, :]


def _matrices(m, L: np.ndarray, design_step: float, h: float, ns: int = 1
              ) -> tuple[np.ndarray, ...]:
    n = m.n
    if design_step > 0.0:
        big = np.zeros((n + 1, n + 1))
        big[:n, :n] = m.A * (h / ns)
        big[:n, n] = m.B[:, 0] * (h / ns)
        e = _expm(big)
        return e[:n, :n], e[:n, n]
    big = np.zeros((3 * n, 3 * n))
    big[:n, :n] = (m.A - L @ m.C) * h
    big[:n, n:2 * n] = np.eye(n) * h
    big[n:2 * n, 2 * n:] = np.eye(n)
    e = _expm(big)
    return e[:n, :n], e[:n, n:2 * n], e[:n, 2 * n:]
