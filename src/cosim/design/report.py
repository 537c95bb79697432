"""Plain-text reports of designs and results, for the terminal."""

from __future__ import annotations

import math

import numpy as np

from cosim.design.lmi import VERIFY_RTOL
from cosim.design.record import ObserverDesign


def format_design(design: ObserverDesign, source: str = "") -> str:
    """Readable table of a verified design: settings, gain, norms, poles, verdict."""
    s = design.settings
    st = s.structure
    model = (["damper lag on the field (force lag " f"{1e3 * st.force_lag:g} ms)"]
             if st.damper_lag == "field" else ["damper lag on the force (eq 4)"])
    if st.filter:
        model.append(f"anti-alias filter {st.filter_cutoff:g} Hz (damping "
                     f"{st.filter_damping:.4g})")
    if st.bias_states:
        model.append("sensor offsets")
    lines = ["H-infinity observer design" + (f"  (parameters: {source})" if source else "")]
    if design.discrete:
        lines += [
            f"  discrete, a posteriori at {1e3 * design.sample_time:g} ms   method "
            f"{s.method}" + (f" (H-inf bound {s.mixed_bound:g} x the best)"
                             if s.method == "mixed" else ""),
            f"  weights       road {s.road_weight:g} m2/s, model error "
            f"{s.model_error_weight:g} N2/s" + (f", offsets {s.bias_weight:g} m2/s5"
                                                 if st.bias_states else ""),
            f"  decay         {s.decay:g} 1/s   " + (
                f"scheduled on the duty: {s.schedule_points} points over [0, 1], each gain "
                "made for every slope of the damper at its duty" if design.scheduled else
                f"robust to the damper slope up to duty {s.robust_duty:g}"),
            "  prediction    " + (f"sub-steps of at most {1e3 * s.predict_substep:g} ms, the "
                                   "damper's force evaluated anew at each"
                                   if s.predict_substep > 0 else
                                   "one step per sample, the damper's force held"),
        ]
    else:
        lines += [
            f"  continuous    formulation {s.formulation:<10} performance output "
            f"{s.performance}",
            f"  alpha         {s.alpha:<10g} 1/s   radius  {s.radius:g} rad/s",
        ]
        if s.model_error_weight > 0:
            lines.append(f"  weights       model error {s.model_error_weight:g} N2/s against "
                         f"road {s.road_weight:g} m2/s")
    lines += [
        f"  model         {', '.join(model)}",
        f"  solver        {design.solver} ({design.solver_status}, {design.solve_time:.3f} s)",
        "",
        "  Observer gain L (eq 8)     y1 = acc_s      y2 = acc_us"
        + ("   (FMU convention: K = Ts L)" if design.discrete else ""),
    ]
    for name, row in zip(st.state_names(), np.asarray(design.L), strict=True):
        lines.append(f"    {name:<8}              {row[0]:>14.6g}  {row[1]:>14.6g}")
    if design.scheduled:
        lines += ["", "  (the gain at duty 0; the schedule's points, FMU parameters L<k>_*):",
                  "    duty   gain column norms (acc_s, acc_us)" + (
                      "   gamma" if design.schedule_gamma.size else "")]
        for k, (u, g) in enumerate(zip(design.schedule_duty, design.schedule_L,
                                       strict=True)):
            tail = (f"   {design.schedule_gamma[k]:.6g}" if design.schedule_gamma.size
                    else "")
            lines.append(f"    {u:<6g} {np.linalg.norm(g[:, 0]):>14.6g}  "
                         f"{np.linalg.norm(g[:, 1]):>14.6g}{tail}")
    lines.append("")
    if not math.isnan(design.gamma):
        lines.append(f"  {'gamma (H-inf bound of the LMIs)':<38}{design.gamma:.6g}")
    lines.append(f"  {'H-inf norm w -> z (' + design.performance + ')':<38}"
                 f"{design.hinf_norm:.6g}" if not design.discrete else
                 f"  {'H-inf norm w -> F_D_hat - F_D':<38}{design.hinf_force:.6g}")
    if not design.discrete:
        lines.append(f"  {'H-inf norm w -> F_D_hat - F_D':<38}{design.hinf_force:.6g}")
    if not math.isnan(design.h2_force):
        lines.append(f"  {'RMS force error (H2, noise model)':<38}{design.h2_force:.6g} N")
    lines += ["", _poles(design), "",
              "  Verification (independent of the solver, rtol "
              f"{VERIFY_RTOL:g}): PASSED"]
    if design.discrete:
        r = math.exp(-s.decay * design.sample_time)
        lines.append(f"    max |z|      = {max(abs(z) for z in design.poles):.6g} <= "
                     f"e^(-decay Ts) = {r:.6g}" + (
                         "   (at duty 0; at every point and midpoint of the schedule, eleven "
                         "slopes each)" if design.scheduled else ""))
    else:
        lines += [
            f"    max Re(pole) = {max(z.real for z in design.poles):.6g} <= -alpha = "
            f"{-s.alpha:g}",
            f"    max |pole|   = {max(abs(z) for z in design.poles):.6g} <= radius = "
            f"{s.radius:g}",
        ]
    if not math.isnan(design.gamma):
        norm = design.hinf_force if design.discrete else design.hinf_norm
        lines.append(f"    H-inf norm   = {norm:.6g} <= gamma = {design.gamma:.6g}" + (
            " (+1e-12: w decoupled to rounding)" if design.gamma == 0.0 else ""))
    return "\n".join(lines)


def _poles(design: ObserverDesign) -> str:
    if design.discrete:
        head = "  Eigenvalues of (I - K C) e^(A Ts)     |z|     as s: Re        Im"
        rows = []
        for z in sorted(design.poles, key=lambda c: -abs(c)):
            s = np.log(z + 0j) / design.sample_time if abs(z) > 0 else complex(-math.inf, 0)
            rows.append(f"    {z.real:>14.6g} {z.imag:>+12.6g}j  {abs(z):>9.6g}  "
                        f"{s.real:>11.5g} {s.imag:>10.5g}")
        return "\n".join([head, *rows])
    head = "  Poles of A - L C              Re            Im          |s|"
    rows = [f"    {z.real:>26.6g}  {z.imag:>12.6g}  {abs(z):>11.6g}"
            for z in sorted(design.poles, key=lambda c: (c.real, c.imag))]
    return "\n".join([head, *rows])
