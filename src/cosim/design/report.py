"""Plain-text reports of designs and results, for the terminal."""

from __future__ import annotations

import numpy as np

from cosim.design.lmi import VERIFY_RTOL
from cosim.design.record import ObserverDesign
from cosim.vehicle.model import STATE_NAMES


def format_design(design: ObserverDesign, source: str = "") -> str:
    """Readable table of a verified design: settings, L, gamma, norms, poles, verdict."""
    lines = [
        "H-infinity observer design" + (f"  (parameters: {source})" if source else ""),
        f"  formulation   {design.formulation:<10} performance output  {design.performance}",
        f"  alpha         {design.alpha:<10g} 1/s   radius  {design.radius:g} rad/s",
        f"  solver        {design.solver} ({design.solver_status}, {design.solve_time:.3f} s)",
        "",
        "  Observer gain L (eq 8)     y1 = acc_s      y2 = acc_us",
    ]
    for name, row in zip(STATE_NAMES, np.asarray(design.L), strict=True):
        lines.append(f"    {name:<8}              {row[0]:>14.6g}  {row[1]:>14.6g}")
    lines += [
        "",
        f"  {'gamma (LMI 19 bound)':<38}{design.gamma:.6g}",
        f"  {'H-inf norm w -> z (' + design.performance + ')':<38}{design.hinf_norm:.6g}",
        f"  {'H-inf norm w -> F_D_hat - F_D':<38}{design.hinf_force:.6g}",
        "",
        "  Poles of A - L C              Re            Im          |s|",
    ]
    for z in sorted(design.poles, key=lambda c: (c.real, c.imag)):
        lines.append(f"    {z.real:>26.6g}  {z.imag:>12.6g}  {abs(z):>11.6g}")
    worst_re = max(z.real for z in design.poles)
    worst_abs = max(abs(z) for z in design.poles)
    lines += [
        "",
        "  Verification (independent of the solver, rtol "
        f"{VERIFY_RTOL:g}): PASSED",
        f"    max Re(pole) = {worst_re:.6g} <= -alpha = {-design.alpha:g}",
        f"    max |pole|   = {worst_abs:.6g} <= radius = {design.radius:g}",
        f"    H-inf norm   = {design.hinf_norm:.6g} <= gamma = {design.gamma:.6g}",
    ]
    return "\n".join(lines)
