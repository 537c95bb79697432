"""The full-vehicle observer's estimation targets, on the nominal and the rig-like cars.

Run: python benchmarks/fullcar.py [--no-rig]
Targets (issue 20): on car_rough, car_rough_random and car_pitch every corner's ESR is <= 0.10
and <= 1.5x the same corner as a quarter car; on one-sided events the level-side corners'
NRMSE is <= 2 %; on the rig-like cars (5 ms) the ESR is <= 0.15 at every corner. Prints each
rated corner's full-vehicle ESR and ratio, and the tallies of `cosim fullcar` and `cosim
fullcar --rig` (the same runs; the rig-like cars' designs take minutes the first time). The
per-step cost is benchmarks/car_observer_step.py's.
"""

from __future__ import annotations

import argparse
import sys

sys.path.insert(0, __file__.rsplit("/", 1)[0])

from _common import header
from cosim.experiments.experiment import ensure_fmus
from cosim.fullcar.rig import TARGET_ESR as RIG_TARGET_ESR
from cosim.fullcar.rig import run_rig
from cosim.fullcar.rig import targets as rig_targets
from cosim.fullcar.table import (
    format_targets,
    level_met,
    level_rows,
    rated_met,
    rated_rows,
    run_table,
    targets,
)
from cosim.vehicle.car import CORNERS


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-rig", action="store_true", help="the nominal cars only")
    args = ap.parse_args()
    print(header("cosim full-vehicle observer benchmark: the four corners' estimation"))
    fmus = ensure_fmus()
    runs = run_table(fmus=fmus)
    print(f"{'scenario':<20} {'corner':<7} {'ESR full-vehicle':>16} {'quarter car':>12} "
          f"{'ratio':>6} {'met':>4}")
    for r in rated_rows(runs):
        print(f"{r.scenario:<20} {r.corner:<7} {r.esr_full:>16.4f} {r.esr_quarter:>12.4f} "
              f"{r.ratio_full:>6.2f} {'yes' if rated_met(r) else 'NO':>4}")
    for r in level_rows(runs):
        print(f"{r.scenario:<20} {r.corner:<7} {'NRMSE':>16} {100 * r.nrmse_full:>11.2f}% "
              f"{'':>6} {'yes' if level_met(r) else 'NO':>4}")
    print(format_targets(runs))
    t = targets(runs)
    met = t["ratio"][0] == t["ratio"][1] and t["level"][0] == t["level"][1]
    if not args.no_rig:
        rig = run_rig(fmus=fmus)
        for r in rig:
            print(f"{r.scenario.name:<20} ESR full-vehicle "
                  + ", ".join(f"{c} {r.esr['full-vehicle'][c]:.4f}" for c in CORNERS))
        rt = rig_targets(rig)
        print(f"rig-like cars: full-vehicle ESR <= {RIG_TARGET_ESR:g} at {rt['esr'][0]} of "
              f"{rt['esr'][1]} corners; <= the Kalman baseline at {rt['kalman'][0]} of "
              f"{rt['kalman'][1]}")
        met = met and rt["esr"][0] == rt["esr"][1]
    print("all targets met" if met else "TARGET MISSED where a row says NO or a tally falls "
          "short")
    return 0


if __name__ == "__main__":
    sys.exit(main())
