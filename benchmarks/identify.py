"""cosim identify on recordings of an independent quarter car: accuracy, coverage of the
reported standard errors over seeds, and the chain identify -> design -> replay beside the
Table 1 observer.

Run: python benchmarks/identify.py [--seeds N] [--duration S] [--quick] [--chain-only]
[--ranking] [--misspecified SEEDS] [--misspecified-only] [--damper D]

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
from typing import Any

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
MISSPECIFIED_COLUMNS = ("damper     model       seeds  values in 2 sigma   rms z  max |z|  "
                        "at a bound")
QUIET = {"acc_s": 0.0, "acc_us": 0.0, "F_D": 0.0, "z_def": 0.0}


def misspecified(seeds: int, duration: float, fmus: dict[str, Path],
                 dampers: tuple[str, ...] = tuple(d for d, _ in MISSPECIFIED)) -> float:
    """Coverage where the tanh is the wrong structure: no true tanh parameters, so each noisy
    fit is judged against the pseudo-true values, the fit of the same recording without its
    noise weighted by the noise levels the noisy fit settled on (what the noisy fit would
    converge to with endless data of that motion: its expected cost is that one's plus a
    constant; a noise-free fit weighting itself by its own residuals, the model error alone,
    would weigh the channels otherwise and tend elsewhere). The noise-free motion is fitted
    from Table 1's values and from the noisy fit's end, both in the box centred on Table 1's,
    and the lower cost is kept: the reference is the optimum, not a local minimum one start
    fell into (the output says which was kept where they differ). A value on a bound of the
    search in either fit has no interval (the report says the structure does not fit there):
    counted apart. A seed whose fit does not converge is counted apart, with the reason."""
    print(f"\nmisspecified: the tanh fitted to hysteretic dampers, {seeds} seeds of "
          f"{duration:g} s; each noisy fit against the noise-free fit of the same motion "
          "weighted as the noisy fit\n" + MISSPECIFIED_COLUMNS)
    base = load_parameters()
    truth = replace(base, **TRUTH)
    inside = []
    for damper, model in (m for m in MISSPECIFIED if m[0] in dampers):
        z, bounded, failed, notes, done, beyond = [], 0, [], [], 0, 0
        for k in range(seeds):
            fits = _noisy_and_clean(damper, model, 200 + k, duration, truth, base, fmus,
                                    failed, notes)
            print(f"  {damper} seed {200 + k}: {'failed' if fits is None else 'measured'}",
                  file=sys.stderr, flush=True)  # progress of a long run
            if fits is None:
                continue
            done += 1
            noisy, clean = fits
            for n in TRUTH:
                if _at_bound(noisy, n) or _at_bound(clean, n):
                    bounded += 1
                    continue
                z.append((noisy.values[n] - clean.values[n]) / noisy.std_errors[n])
                off = abs(noisy.values[n] / clean.values[n] - 1.0)
                if abs(z[-1]) > 3.0:  # target 1: within 3 standard errors or 5 %
                    beyond += off > 0.05
                    notes.append(_far(200 + k, n, z[-1], off))
        za = np.abs(np.array(z))
        inside += list(za <= 2.0)
        print(f"{damper:<10} {model:<11} {done:>5} {len(za):>7} "
              + (f"{np.mean(za <= 2.0):>10.0%} {np.sqrt(np.mean(za ** 2)):>7.2f} "
                 f"{np.max(za):>8.2f}" if len(za) else f"{'-':>10} {'-':>7} {'-':>8}")
              + f" {bounded:>11}")
        print(f"  target 1: every value inside the box within 3 sigma or 5 % of its "
              f"pseudo-true value: {len(za) - beyond} of {len(za)}, "
              f"{'met' if beyond == 0 else 'MISSED'}")
        for reason in failed:
            print(f"  not measured, {reason}")
        for note in notes:
            print(f"  {note}")
    share = float(np.mean(inside)) if inside else float("nan")
    print(f"target 2 on the hysteretic dampers: {share:.1%} of the 2-sigma intervals of the "
          f"values inside the search box hold the pseudo-true value, >= 90 %: "
          f"{'met' if share >= 0.9 else 'MISSED'} (a value on a bound has none: counted apart)")
    return share


def _far(seed: int, name: str, z: float, off: float) -> str:
    """The note on a value ``z`` standard errors and ``off`` (a fraction) from its
    pseudo-true value, beyond 3 standard errors: whether it is within 5 % (target 1)."""
    return (f"seed {seed}: {name} is {z:+.2f} sigma, {off:.1%} from its pseudo-true value "
            + ("(beyond 3 sigma and 5 %)" if off > 0.05 else "(beyond 3 sigma, within 5 %)"))


#: Two noise-free fits whose costs (half the weighted sum of squares) differ by more than this
#: are different optima, and the benchmark says which one it kept (chosen: 0.5 is a change of
#: 1 in chi-square, the profile likelihood's one-sigma step: below it the data cannot tell the
#: two apart).
COST_TOLERANCE = 0.5


def _noisy_and_clean(damper: str, model: str, seed: int, duration: float, truth: Any,
                     base: Any, fmus: dict[str, Path], failed: list[str],
                     notes: list[str] | None = None) -> tuple | None:
    """The fit of a noisy recording and its pseudo-true reference (:func:`_reference`); None
    (and the reason in ``failed``) when one does not converge. ``notes`` collects which
    reference was kept where the two differ."""
    try:
        noisy = _fit(damper, model, seed, duration, truth, base, fmus, None, None)
        clean = _reference(damper, model, seed, duration, truth, base, fmus, noisy,
                           notes if notes is not None else [])
    except IdentificationError as exc:
        failed.append(f"seed {seed} {exc}")
        return None
    return noisy, clean


def _reference(damper: str, model: str, seed: int, duration: float, truth: Any, base: Any,
               fmus: dict[str, Path], noisy: Any, notes: list[str]) -> Any:
    """The pseudo-true values: the optimum of the noise-free motion weighted by the noisy
    fit's levels, the lower-cost of its fits from Table 1's values and from the noisy fit's
    end (both in the same box, centred on Table 1's): a fit stuck in a local minimum is not
    the optimum."""
    fits = [_fit(damper, model, seed, duration, truth, base, fmus, noisy.weights, start)
            for start in (None, noisy.values)]
    kept = min(fits, key=lambda f: f.cost)
    if abs(fits[0].cost - fits[1].cost) > COST_TOLERANCE:
        notes.append(f"seed {seed}: reference from "
                     f"{'Table 1' if kept is fits[0] else 'the noisy end'} (noise-free cost "
                     f"{fits[0].cost:.6g} from Table 1, {fits[1].cost:.6g} from the noisy end)")
    return kept


def _fit(damper: str, model: str, seed: int, duration: float, truth: Any, base: Any,
         fmus: dict[str, Path], noise: dict[str, float] | None,
         start: dict[str, float] | None) -> Any:
    """One fit of the seed's recording: noisy when ``noise`` (the levels to weigh by) is None,
    else noise-free and weighted by them; from ``start`` (default: Table 1's values)."""
    d = independent_recording(damper, parameters=truth, duration=duration, seed=seed,
                              noise=None if noise is None else QUIET)
    what = "noisy" if noise is None else "noise-free" + (" from the noisy end" if start
                                                          else "")
    try:
        return identify(prepare(_recording(d, f"{damper}{seed}")), base, fmus["qov"],
                        models=(model,), max_evaluations=400, noise=noise, start=start).best
    except IdentificationError as exc:
        raise IdentificationError(f"{what}: {str(exc).split(':')[1].strip()}") from exc


def _at_bound(fit: Any, name: str) -> bool:
    return any(w.startswith(f"{name}: at the bound") for w in fit.warnings)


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


def _dampers(args: argparse.Namespace) -> tuple[str, ...]:
    """The hysteretic dampers of the misspecified coverage: --damper's, or all."""
    return tuple(args.damper or (d for d, _ in MISSPECIFIED))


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
    ap.add_argument("--damper", choices=[d for d, _ in MISSPECIFIED], action="append",
                    help="the misspecified coverage of this damper only (repeatable)")
    ap.add_argument("--ranking", action="store_true",
                    help="fit every damper structure on the shipped example (slow)")
    args = ap.parse_args()
    print(header("cosim identify benchmark"))
    fmus = ensure_fmus()
    seeds = 5 if args.quick else args.seeds
    if args.misspecified_only:
        share = misspecified(args.misspecified or 20, 4.0, fmus, _dampers(args))
        return 0 if share == share else 1  # NaN: no seed measured
    if args.chain_only:
        ok = chain(args.duration, fmus, args.quick)
        if args.misspecified:
            misspecified(args.misspecified, 4.0, fmus, _dampers(args))
        return 0 if ok else 1
    each, covered = coverage(seeds, args.duration, fmus)
    ok = chain(args.duration, fmus, args.quick)
    ok = example(fmus, args.ranking) and ok
    if args.misspecified:
        misspecified(args.misspecified, 4.0, fmus, _dampers(args))
    return 0 if (each and covered and ok) else 1


if __name__ == "__main__":
    raise SystemExit(main())
