"""cosim identify on recordings of an independent quarter car: accuracy, coverage of the
reported standard errors over seeds, and the chain identify -> design -> replay beside the
Table 1 observer.

Run: python benchmarks/identify.py [--seeds N] [--duration S] [--quick] [--chain-only]
[--ranking] [--misspecified SEEDS] [--misspecified-only]

The recordings come from :mod:`cosim.identify.independent` (not the QoVPlant FMU): its own
continuous ISO road, the duty acting from its sample, DOP853/LSODA at 1e-10, the recording
starting in motion, white noise 0.05 m/s2 on both accelerometers, 0.2 N on the load cell,
10 um on the LVDT. Targets (issue 21):

1. on the tanh recordings, every fitted parameter within 3 reported standard errors of the
   truth or within 5 %;
2. >= 90 % of the 2-sigma intervals hold the truth over >= 20 seeds;
3. on every recording (tanh over the whole duty range, on/off duty, a duty on a free clock,
   and the hysteretic dampers, which the tanh only approximates) the observer designed from
   the identified file (`cosim design --params id.toml`, its defaults) estimates the
   validation part with an ESR <= that of Table 1's observer (the shipped defaults).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import sys
import tempfile
import time
import tomllib
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, __file__.rsplit("/", 1)[0])

import numpy as np

from _common import header
from cosim.design.cache import design_for
from cosim.design.parameter_file import load_parameter_file
from cosim.design.settings import settings_from
from cosim.experiments.experiment import ensure_fmus
from cosim.hil.replay import Recording, load_recording, replay
from cosim.identify.fit import identify, prepare
from cosim.identify.independent import independent_recording
from cosim.identify.recording import IdentificationError
from cosim.vehicle.params import load_parameters

#: The damper of the recordings: the tanh with values off Table 1 (the issue's).
TRUTH = {"f_c": 35.0, "a_vel": 17.0, "a_disp": 10.0, "tau": 0.04, "k_0": 170.0, "c_0": 26.0}


def _recording(data: np.ndarray, name: str) -> Recording:
    return Recording(Path(name), data["time"], data["acc_s"], data["acc_us"], data["u"],
                     data["F_D"], extra={"z_r": data["z_r"], "z_def": data["z_def"]})


def coverage(seeds: int, duration: float, fmus: dict[str, Path]) -> tuple[bool, bool]:
    base = load_parameters()
    truth = replace(base, **TRUTH)
    names = (*TRUTH, "u_delay")
    true = {**TRUTH, "u_delay": 0.0}
    z = np.zeros((seeds, len(names)))
    off = np.zeros((seeds, len(names)))
    noise = np.zeros((seeds, 4))
    t0 = time.perf_counter()
    for k in range(seeds):
        d = independent_recording("tanh", parameters=truth, duration=duration, seed=100 + k)
        fit = identify(prepare(_recording(d, f"seed{100 + k}")), base, fmus["qov"],
                       models=("tanh",)).best
        z[k] = [(fit.values[n] - true[n]) / fit.std_errors[n] for n in names]
        off[k] = [abs(fit.values[n] / true[n] - 1) if true[n] else 0.0 for n in names]
        noise[k] = [fit.sigma[c] for c in ("F_D", "z_def", "acc_s", "acc_us")]
    inside = np.abs(z) <= 2.0
    print(f"\ncoverage: {seeds} seeds (100...{99 + seeds}) of {duration:g} s independent tanh "
          f"recordings, default fit ({time.perf_counter() - t0:.0f} s)")
    print(f"{'parameter':<10} {'in 2 sigma':>10} {'rms z':>7} {'max |z|':>8} {'max off':>8}")
    for j, n in enumerate(names):
        print(f"{n:<10} {inside[:, j].mean():>10.0%} {np.sqrt(np.mean(z[:, j] ** 2)):>7.2f} "
              f"{np.max(np.abs(z[:, j])):>8.2f} "
              + (f"{100 * np.max(off[:, j]):>7.2f}%" if true[n] else f"{'':>8}"))
    total = inside.mean()
    physical = slice(0, len(TRUTH))  # the delay is 0: no relative criterion, counted apart
    each = bool(np.all((np.abs(z[:, physical]) <= 3.0) | (off[:, physical] <= 0.05)))
    delay_ok = float(np.mean(np.abs(z[:, -1]) <= 3.0))
    print("residual RMS / noise (F_D 0.2 N, z_def 10 um, acc 0.05 m/s2): "
          + ", ".join(f"{c} {np.median(noise[:, j]) / s:.3f}" for j, (c, s) in enumerate(
              (("F_D", 0.2), ("z_def", 1e-5), ("acc_s", 0.05), ("acc_us", 0.05)))))
    print(f"target 1, every damper parameter within 3 sigma or 5 %: "
          f"{'met' if each else 'MISSED'} (the duty's delay, true 0: within 3 sigma in "
          f"{delay_ok:.0%} of the seeds)")
    print(f"target 2, 2-sigma coverage {total:.1%} >= 90 %: "
          f"{'met' if total >= 0.9 else 'MISSED'} (rms z: 1 exact, below 1 conservative)")
    return each, bool(total >= 0.9)


#: The damper structures the tanh forms are fitted to without a truth, and the tanh form the
#: identification picks for each (the chain's ranking: the tanh on the force for both).
MISSPECIFIED = (("bouc-wen", "tanh"), ("spencer", "tanh"))
MISSPECIFIED_COLUMNS = "damper     model       seeds in 2 sigma   rms z  max |z|"
QUIET = {"acc_s": 0.0, "acc_us": 0.0, "F_D": 0.0, "z_def": 0.0}


def misspecified(seeds: int, duration: float, fmus: dict[str, Path]) -> float:
    """Coverage where the tanh is the wrong structure: no true tanh parameters, so each noisy
    fit is judged against the pseudo-true values, the fit of the same recording without its
    noise (what the noisy fit would converge to with endless data of that motion). The
    noise-free fit starts at the noisy fit's values, near its optimum; a seed whose fit does
    not converge is counted apart, with the reason."""
    print(f"\nmisspecified: the tanh fitted to hysteretic dampers, {seeds} seeds of "
          f"{duration:g} s; each noisy fit against the noise-free fit of the same motion\n"
          + MISSPECIFIED_COLUMNS)
    base = load_parameters()
    truth = replace(base, **TRUTH)
    inside = []
    for damper, model in MISSPECIFIED:
        z, failed = [], []
        for k in range(seeds):
            start = base
            fits = []
            for noise in (None, QUIET):
                d = independent_recording(damper, parameters=truth, duration=duration,
                                          seed=200 + k, noise=noise)
                try:
                    fits.append(identify(prepare(_recording(d, f"{damper}{k}")), start,
                                         fmus["qov"], models=(model,),
                                         max_evaluations=400).best)
                except IdentificationError as exc:
                    failed.append(f"seed {200 + k} {'noisy' if noise is None else 'noise-free'}"
                                  f": {str(exc).split(':')[1].strip()}")
                    break
                start = replace(base, **{n: fits[0].values[n] for n in TRUTH})
            if len(fits) < 2:
                continue
            noisy, clean = fits
            z += [(noisy.values[n] - clean.values[n]) / noisy.std_errors[n] for n in TRUTH]
        za = np.abs(np.array(z))
        inside += list(za <= 2.0)
        done = len(za) // len(TRUTH)
        print(f"{damper:<10} {model:<11} {done:>5} "
              + (f"{np.mean(za <= 2.0):>10.0%} {np.sqrt(np.mean(za ** 2)):>7.2f} "
                 f"{np.max(za):>8.2f}" if done else f"{'-':>10} {'-':>7} {'-':>8}"))
        for reason in failed:
            print(f"  not measured, {reason}")
    share = float(np.mean(inside)) if inside else float("nan")
    print(f"all: {share:.1%} of the 2-sigma intervals hold the pseudo-true value (reported; "
          "the target of 90 % is the tanh recordings')")
    return share


#: The chain's recordings: (label, damper, independent_recording options).
CASES = (
    ("tanh, random duty", "tanh", {}),
    ("tanh, 30 s (issue 21's case)", "tanh", {"duration": 30.0}),
    ("tanh, on/off duty 20 ms", "tanh", {"duty": "onoff", "hold": 0.02}),
    ("tanh, duty on a free clock", "tanh", {"duty_clock": "free"}),
    ("tanh, 5 ms sampling", "tanh", {"rate": 200.0}),
    ("tanh-field", "tanh-field", {}),
    ("bouc-wen", "bouc-wen", {}),
    ("spencer", "spencer", {}),
)


def chain(duration: float, fmus: dict[str, Path], quick: bool) -> bool:
    from cosim.cli import main as cosim

    base = load_parameters()
    truth = replace(base, **TRUTH)
    print(f"\nchain: cosim identify REC --out id.toml, then the observer of id.toml (its "
          f"defaults) and Table 1's on the validation part; {duration:g} s recordings")
    print(f"{'recording':<29} {'model':<11} {'identify':>8} {'ESR identified':>15} "
          f"{'ESR Table 1':>12} {'NRMSE id.':>10} {'NRMSE T1':>9}")
    ok = True
    table1 = load_parameter_file(None)
    for label, damper, options in CASES[:2] if quick else CASES:
        with tempfile.TemporaryDirectory() as tmp:
            d = independent_recording(damper, parameters=truth, seed=7,
                                      **{"duration": duration, **options})
            rec = Path(tmp) / "rec.csv"
            np.savetxt(rec, np.column_stack([d[n] for n in d.dtype.names]), delimiter=",",
                       header=",".join(d.dtype.names), comments="", fmt="%.9g")
            out = Path(tmp) / "id.toml"
            t0 = time.perf_counter()
            with contextlib.redirect_stdout(io.StringIO()):  # its report: in id_report.md
                status = cosim(["identify", str(rec), "--out", str(out), "--no-figure"])
            if status != 0:
                print(f"{label}: cosim identify failed")
                ok = False
                continue
            took = time.perf_counter() - t0
            validation = load_recording(Path(tmp) / "id_validation.csv", force_required=True)
            identified = load_parameter_file(out)
            scores = []
            for pfile in (identified, table1):
                dsg = design_for(pfile.params, settings_from({}, base=pfile.design))
                res = replay(validation, dsg, fmus["observer"], transient=1.0)
                scores.append((res.esr, res.nrmse))
            model = identified.design.damper_lag
            met = scores[0][0] <= scores[1][0]
            ok = ok and met
            truth_note = ""
            if damper.startswith("tanh"):  # a truth to compare with: the worst parameter
                raw = tomllib.loads(out.read_text())["damper"]
                z = max(abs(raw[n]["value"] - t) / raw[n]["std_error"] for n, t in TRUTH.items())
                off = max(abs(raw[n]["value"] / t - 1) for n, t in TRUTH.items())
                truth_note = f"  worst: {z:.1f} sigma, {100 * off:.2f} %"
            print(f"{label:<29} {'tanh/' + model:<11} {took:>7.0f}s {scores[0][0]:>15.4f} "
                  f"{scores[1][0]:>12.4f} {100 * scores[0][1]:>9.2f}% {100 * scores[1][1]:>8.2f}%"
                  + ("" if met else "  MISSED") + truth_note)
    print(f"target 3, identified observer's ESR <= Table 1's on every recording: "
          f"{'met' if ok else 'MISSED'}")
    return ok


def example(fmus: dict[str, Path], ranking: bool) -> bool:
    """The shipped example through the README's commands: the ranking, the fitted values
    against the truth, and both observers on its validation part."""
    from cosim.cli import main as cosim
    from cosim.identify.example import EXAMPLE, EXAMPLE_DAMPER
    from cosim.identify.fit import DUTY_DELAY

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "id.toml"
        args = ["identify", str(EXAMPLE), "--out", str(out), "--no-figure"]
        args += ["--model", "all"] if ranking else []
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()) as printed:
            status = cosim(args)
        took = time.perf_counter() - t0
        if status != 0:
            print("cosim identify identify_example failed")
            return False
        report = printed.getvalue()
        # the ranking: its header and one row per candidate
        table = [r for r in report.splitlines() if r.startswith("| rank")
                 or re.match(r"\| \d+ \| ", r)]
        raw = tomllib.loads(out.read_text())
        print(f"\nexample: cosim identify identify_example{' --model all' if ranking else ''} "
              f"({took:.0f} s)")
        print("\n".join(table))
        print(f"{'parameter':<9} {'true':>8} {'fitted':>11} {'std error':>10} {'z':>6}")
        for n, true in EXAMPLE_DAMPER.items():
            e = raw["damper"][n]
            print(f"{n:<9} {true:>8g} {e['value']:>11.6g} {e['std_error']:>10.3g} "
                  f"{(e['value'] - true) / e['std_error']:>6.2f}")
        ident = raw["identification"]
        print(f"{DUTY_DELAY:<9} {0:>8g} {ident['duty_delay']:>11.3g}   noise "
              + ", ".join(f"{c} {v:.3g}" for c, v in ident["noise"].items()))
        validation = load_recording(Path(tmp) / "id_validation.csv", force_required=True)
        table1 = load_parameter_file(None)
        identified = load_parameter_file(out)
        esr = []
        for label, pfile in (("identified", identified), ("Table 1", table1)):
            d = design_for(pfile.params, settings_from({}, base=pfile.design))
            res = replay(validation, d, fmus["observer"], transient=1.0)
            esr.append(res.esr)
            print(f"observer of {label:<10}: H2 {d.h2_force:.3f} N, validation ESR "
                  f"{res.esr:.4f}, NRMSE {100 * res.nrmse:.2f} %")
    return esr[0] <= esr[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--quick", action="store_true", help="5 seeds, two chain recordings")
    ap.add_argument("--chain-only", action="store_true", help="only the chain's recordings")
    ap.add_argument("--misspecified", type=int, default=0, metavar="SEEDS",
                    help="also the coverage of tanh fits to hysteretic dampers over SEEDS "
                    "seeds of 4 s (slow: two fits a seed)")
    ap.add_argument("--misspecified-only", action="store_true",
                    help="only the coverage of --misspecified (default 20 seeds)")
    ap.add_argument("--ranking", action="store_true",
                    help="fit every damper structure on the shipped example (slow)")
    args = ap.parse_args()
    print(header("cosim identify benchmark"))
    fmus = ensure_fmus()
    seeds = 5 if args.quick else args.seeds
    if args.misspecified_only:
        share = misspecified(args.misspecified or 20, 4.0, fmus)
        return 0 if share == share else 1  # NaN: no seed measured
    if args.chain_only:
        ok = chain(args.duration, fmus, args.quick)
        if args.misspecified:
            misspecified(args.misspecified, 4.0, fmus)
        return 0 if ok else 1
    each, covered = coverage(seeds, args.duration, fmus)
    ok = chain(args.duration, fmus, args.quick)
    ok = example(fmus, args.ranking) and ok
    if args.misspecified:
        misspecified(args.misspecified, 4.0, fmus)
    return 0 if (each and covered and ok) else 1


if __name__ == "__main__":
    raise SystemExit(main())
