"""Design + verification wall time, and gamma from CLARABEL beside gamma from SCS.

Run: python benchmarks/design.py [--repeats N]
Targets (issue 2): median design + verification < 1 s (cvxpy compile included); gamma of
CLARABEL and SCS agree to 1e-4 relative on the same problem (alpha = 10, default radius).
Also reported (no target): the default discrete design, scheduled on 5 duties with the
sub-stepped prediction, at 1 and 5 ms, and the same with one gain: what `cosim design` and
the first run of a sample time spend (kept designs are read back afterwards).
"""

from __future__ import annotations

import argparse
import sys
import time

sys.path.insert(0, __file__.rsplit("/", 1)[0])

from _common import header, median_time
from cosim.design import design_observer, solve_gamma
from cosim.design.settings import DesignSettings
from cosim.vehicle.params import load_parameters

CASES = [
    ("default (separate, force)", {}),
    ("separate, states (I_n)", {"performance": "states"}),
    ("paper (lumped w, I_n)", {"formulation": "paper", "performance": "states"}),
]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    p = load_parameters()
    print(header("cosim design benchmark: design_observer() = cvxpy build + solve + verify"))
    print(f"{'case (alpha = 10)':<27} {'median s':>8} {'<1 s':>4} {'gamma CLARABEL':>14} "
          f"{'gamma SCS':>12} {'SCS status':>18} {'SCS s':>6} {'rel diff':>9} {'1e-4':>4}")
    met = True
    for name, kw in CASES:
        med, _ = median_time(lambda kw=kw: design_observer(p, **kw), args.repeats)
        g_cl = design_observer(p, **kw).gamma
        t0 = time.perf_counter()
        g_scs, status = solve_gamma(p, DesignSettings(**kw), solver="SCS")
        t_scs = time.perf_counter() - t0
        rel = abs(g_scs - g_cl) / abs(g_cl)
        ok_t, ok_g = med < 1.0, rel <= 1e-4
        met &= ok_t and ok_g
        print(f"{name:<27} {med:>8.3f} {'yes' if ok_t else 'NO':>4} {g_cl:>14.8g} "
              f"{g_scs:>12.8g} {status:>18} {t_scs:>6.1f} {rel:>9.2e} "
              f"{'yes' if ok_g else 'NO':>4}")
    print("all targets met" if met else "TARGET MISSED where a row says NO")
    from dataclasses import replace

    from cosim.design import design
    from cosim.design.parameter_file import load_parameter_file

    pf = load_parameter_file()
    print(f"{'discrete design (reported)':<40} {'median s':>8}")
    for ts in (0.001, 0.005):
        for label, extra in (("default: schedule of 5 duties", {}),
                             ("one gain", {"schedule_points": 1})):
            s = replace(pf.design, sample_time=ts, **extra)
            med, _ = median_time(lambda s=s: design(pf.params, s), max(1, args.repeats // 2))
            print(f"{label + f' at {1e3 * ts:g} ms':<40} {med:>8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
