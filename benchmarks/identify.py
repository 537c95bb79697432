"""cosim identify: coverage of the reported standard errors over seeds, and the chain
identify -> design -> replay on the shipped example beside the Table 1 observer.

Run: python benchmarks/identify.py [--seeds N] [--duration S] [--chain-only] [--ranking]
Targets (issue 13): >= 80 % of the 2-sigma intervals hold the true value (over seeds x the six
damper parameters, recordings of the example's damper with the package's own plant); the
observer of the identified parameters estimates the example's validation part better than the
Table 1 observer of the same design method. ``--ranking`` also fits and ranks every damper
structure on the example (``cosim identify identify_example --model all``) and times it.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, __file__.rsplit("/", 1)[0])

import numpy as np

from _common import header
from cosim.experiments.experiment import design_for, ensure_fmus
from cosim.hil.replay import Recording, load_recording, replay
from cosim.identify.example import EXAMPLE, EXAMPLE_DAMPER, rig_recording
from cosim.identify.fit import identify, prepare
from cosim.vehicle.design_settings import settings_from
from cosim.vehicle.params import load_parameter_file, load_parameters


def coverage(seeds: int, duration: float, fmus: dict[str, Path]) -> bool:
    base = load_parameters()
    names = tuple(EXAMPLE_DAMPER)
    z = np.zeros((seeds, len(names)))
    t0 = time.perf_counter()
    for k in range(seeds):
        d = rig_recording(duration=duration, plant=EXAMPLE_DAMPER, seed=1000 + k, fmus=fmus)
        rec = Recording(Path(f"seed{1000 + k}"), d["time"], d["acc_s"], d["acc_us"], d["u"],
                        d["F_D"], extra={"z_r": d["z_r"], "z_def": d["z_def"]})
        fit = identify(prepare(rec), base, fmus["qov"], models=("tanh",)).best
        z[k] = [(fit.values[n] - EXAMPLE_DAMPER[n]) / fit.std_errors[n] for n in names]
    inside = np.abs(z) <= 2.0
    print(f"\ncoverage of the 2-sigma intervals: {seeds} seeds (1000...{999 + seeds}) of "
          f"{duration:g} s recordings, tanh fit ({time.perf_counter() - t0:.0f} s)")
    print(f"{'parameter':<10} {'inside':>8} {'rms z':>7}")
    for j, n in enumerate(names):
        print(f"{n:<10} {inside[:, j].mean():>7.0%} {np.sqrt(np.mean(z[:, j] ** 2)):>7.2f}")
    total = inside.mean()
    print(f"{'all':<10} {total:>7.1%}   (target >= 80 %: {'met' if total >= 0.8 else 'MISSED'};"
          f" rms z: the scatter in standard errors, 1 exact, below 1 conservative)")
    return bool(total >= 0.8)


def chain(fmus: dict[str, Path], ranking: bool) -> bool:
    from cosim.cli import main as cosim

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "id.toml"
        args = ["identify", str(EXAMPLE), "--out", str(out), "--no-figure"]
        t0 = time.perf_counter()
        if cosim(args) != 0:
            return False
        took = time.perf_counter() - t0
        validation = load_recording(Path(tmp) / "id_validation.csv", force_required=True)
        identified = load_parameter_file(out)
        table1 = load_parameter_file(None)
        print(f"\nchain on {EXAMPLE.name} (identify: {took:.0f} s): replay of the validation "
              f"part ({validation.time[0]:g} ... {validation.time[-1]:g} s), 1 s transient")
        print(f"{'parameters':<12} {'method':<7} {'H-inf':>7} {'H2 N':>7} {'ESR':>8} "
              f"{'NRMSE':>8}")
        esr = {}
        for label, pfile in (("identified", identified), ("Table 1", table1)):
            for method in ("hinf", "mixed"):
                settings = settings_from({"method": method}, base=pfile.design)
                d = design_for(pfile.params, settings)
                res = replay(validation, d, fmus["observer"], transient=1.0)
                esr[label, method] = res.esr
                print(f"{label:<12} {method:<7} {d.hinf_force:>7.3f} {d.h2_force:>7.3f} "
                      f"{res.esr:>8.4f} {100 * res.nrmse:>7.2f}%")
        if ranking:
            t0 = time.perf_counter()
            if cosim(["identify", str(EXAMPLE), "--out", str(Path(tmp) / "all.toml"),
                      "--model", "all", "--no-figure"]) != 0:
                return False
            print(f"--model all: {time.perf_counter() - t0:.0f} s")
    met = esr["identified", "mixed"] < esr["Table 1", "mixed"]
    print(f"identified (mixed) better than Table 1 (mixed): {'met' if met else 'MISSED'}")
    return met


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--chain-only", action="store_true")
    ap.add_argument("--ranking", action="store_true")
    args = ap.parse_args()
    print(header("cosim identify benchmark"))
    fmus = ensure_fmus()
    ok = chain(fmus, args.ranking)
    if not args.chain_only:
        ok = coverage(args.seeds, args.duration, fmus) and ok
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
