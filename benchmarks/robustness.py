"""The robustness targets: the default design against the Kalman baselines on rig-like plants.

Run: python benchmarks/robustness.py [--cases PATTERN]
Targets (issue 19): over the suite's cases sampled at 1, 2 and 5 ms (10 ms is reported, not
targeted) the default design's ESR is <= 0.10 in every case, the whole duty range and on/off
switching included, and at or below the better Kalman baseline in every case; its RMS error at
duties 0.8-1 is at most twice that at 0-0.2. Prints, per case, the default design's ESR, the
better baseline's, their ratio, and the targets' tally; the same numbers as `cosim
robustness`, which also writes the full report.
"""

from __future__ import annotations

import argparse
import fnmatch
import sys

sys.path.insert(0, __file__.rsplit("/", 1)[0])

from _common import header
from cosim.experiments.experiment import ensure_fmus
from cosim.robustness import load_suite, run_suite, targets
from cosim.robustness.report import TARGET_SAMPLE_TIMES
from cosim.robustness.spec import replace_estimators


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="*", help="shell-style pattern of case names")
    args = ap.parse_args()
    suite = load_suite()
    suite = replace_estimators(suite, [suite.default] + [b.name for b in suite.baselines])
    cases = tuple(c for c in suite.cases if fnmatch.fnmatch(c.name, args.cases))
    print(header("cosim robustness benchmark: the default design on rig-like plants"))
    results = run_suite(suite, ensure_fmus(), cases)
    d, base = suite.default, [b.name for b in suite.baselines]
    print(f"{'case':<52} {'default':>8} {'best baseline':>14} {'ratio':>6} "
          f"{'<=' + format(suite.target_esr, 'g'):>6} {'<=base':>6}")
    for r in results:
        b = min(base, key=lambda n: r.esr.get(n, float("inf")))
        ratio = r.esr[d] / r.esr[b]
        targeted = any(abs(r.scenario.sample_time - t) < 1e-12 for t in TARGET_SAMPLE_TIMES)
        print(f"{r.case.name:<52} {r.esr[d]:>8.4f} {r.esr[b]:>8.4f} {b:>5} {ratio:>6.2f} "
              f"{('yes' if r.esr[d] <= suite.target_esr else 'NO') if targeted else '-':>6} "
              f"{('yes' if ratio <= 1.0 else 'NO') if targeted else '-':>6}")
    t = targets(suite, results)
    ratios = t["duty_ratio"]
    print(f"default ESR <= {suite.target_esr:g} in {t['target']} of {t['cases']} cases at "
          f"1, 2 and 5 ms, <= {suite.stretch_esr:g} in {t['stretch']}, <= the better "
          f"baseline in {t['beats_baselines']} of {t['cases']}; worst {t['worst']:.4f} "
          f"({t['worst_case']})")
    print("RMS error at duties 0.8-1 / at 0-0.2: " + ", ".join(
        f"{v:.2f} at {1e3 * k:g} ms" for k, v in ratios.items()))  # type: ignore[union-attr]
    met = (t["target"] == t["cases"] and t["beats_baselines"] == t["cases"]
           and all(v <= 2.0 for k, v in ratios.items()  # type: ignore[union-attr]
                   if any(abs(k - x) < 1e-12 for x in TARGET_SAMPLE_TIMES)))
    print("all targets met" if met else "TARGET MISSED where a row says NO")
    return 0


if __name__ == "__main__":
    sys.exit(main())
