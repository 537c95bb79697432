"""The closed-loop targets: the observer's estimate fed back to semi-active control.

Run: python benchmarks/closedloop.py [SCENARIO ...]
Targets (issue 19): with the estimated force, each law's comfort (RMS body acceleration) and
road holding (RMS tyre-load variation) are within 10 % of the same law on the true force, and
better than the best fixed duty; the loop with the observer in it is stable. Prints the rows
of `cosim closedloop` (which also writes closedloop.md, closedloop.csv and the figures) and
the tally.
"""

from __future__ import annotations

import sys

sys.path.insert(0, __file__.rsplit("/", 1)[0])

from _common import header
from cosim.closedloop import DEFAULT_SCENARIOS
from cosim.closedloop.report import TOLERANCE, verdicts
from cosim.closedloop.run import run_scenario
from cosim.experiments.experiment import ensure_fmus, scenario_design
from cosim.experiments.scenario import load_scenario


def main() -> int:
    names = sys.argv[1:] or list(DEFAULT_SCENARIOS)
    print(header("cosim closed-loop benchmark: control laws on the true and the estimated "
                 "force"))
    fmus = ensure_fmus()
    rows = []
    for name in names:
        sc = load_scenario(name)
        rows += [r.row for r in run_scenario(sc, scenario_design(sc), fmus)]
    print(f"{'scenario':<16} {'controller':<11} {'force':<10} {'acc m/s2':>9} {'tyre N':>8} "
          f"{'ESR':>7} {'stable':>6}")
    for r in rows:
        print(f"{r.scenario:<16} {r.controller:<11} {r.force_source:<10} {r.rms_acc_s:>9.4f} "
              f"{r.rms_tyre_load:>8.4f} {r.esr:>7.4f} {'yes' if r.stable else 'NO':>6}")
    v = verdicts(rows)
    within = [x for x in v if abs(x["acc_vs_true"]) <= TOLERANCE  # type: ignore[operator]
              and abs(x["tyre_vs_true"]) <= TOLERANCE]  # type: ignore[operator]
    comfort = [x for x in v if x["acc_vs_fixed"] < 0]  # type: ignore[operator]
    holding = [x for x in v if x["tyre_vs_fixed"] < 0]  # type: ignore[operator]
    both = [x for x in v if x["acc_vs_fixed"] < 0 and x["tyre_vs_fixed"] < 0]  # type: ignore
    print(f"{'scenario':<16} {'law':<11} {'acc vs true':>11} {'tyre vs true':>12} "
          f"{'acc vs fixed':>12} {'tyre vs fixed':>13}")
    for x in v:
        print(f"{x['scenario']:<16} {x['law']:<11} {x['acc_vs_true']:>+11.1%} "
              f"{x['tyre_vs_true']:>+12.1%} {x['acc_vs_fixed']:>+12.1%} "
              f"{x['tyre_vs_fixed']:>+13.1%}")
    print(f"within {TOLERANCE:.0%} of the true force in both: {len(within)} of {len(v)}; "
          f"better than the best fixed duty in comfort {len(comfort)}, in road holding "
          f"{len(holding)}, in both {len(both)} of {len(v)}; stable "
          f"{sum(bool(x['stable']) for x in v)} of {len(v)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
