"""What an identification writes: the parameter file, the report, the residual figure, the
validation part as a recording.

- :func:`parameter_file_text`: a parameter file in the format of ``inove_1to5.toml`` (every
  field ``{ value, unit, description }``, the ``[design]`` table of the base file), the best
  tanh fit's values with ``std_error`` beside each fitted one, ``[design] damper_lag`` set to
  where the fit found the lag and ``model_error_weight`` to what the fit's load-cell residual
  says (:func:`_model_error_entry`), and an ``[identification]`` table: the recording, the parts,
  the scores, the correlations, the warnings and every candidate's fit, ranked. It loads with
  :func:`~cosim.design.parameter_file.load_parameter_file` and drives ``cosim design --params``.
- :func:`format_report`: the terminal report (also written as ``<stem>_report.md``).
- :func:`residual_figure`: measured against simulated, and the residuals, per channel.
- :func:`validation_rows`: the validation part in ``cosim replay``'s columns.
"""

from __future__ import annotations

import json
import math
from datetime import date
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim import __version__
from cosim.identify.fit import CHANNELS, DUTY_DELAY, INITIAL_STATE, UNITS, Identification
from cosim.identify.plant import OUTPUTS

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Sections of the parameter file and their fields, as the loader reads them.
SECTIONS = {"vehicle": ("m_s", "m_us", "k_s", "k_t"),
            "damper": ("k_0", "c_0", "a_vel", "a_disp", "f_c", "tau", "u")}


def toml_value(v: Any) -> str:
    """A TOML literal of a str, bool, number, list or dict (inline table); floats in repr
    precision (the round trip is exact)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else
                                                 ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, np.floating | np.integer):
        return toml_value(v.item())
    raise TypeError(f"no TOML form for {type(v).__name__}")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def parameter_file_text(ident: Identification, base_raw: dict[str, Any], base_path: Path,
                        recording: Path) -> str:
    """The identified parameter file (see the module docstring)."""
    best = ident.best
    rec = recording.name
    lines = [
        f"# Identified by cosim identify (cosim {__version__}, {date.today().isoformat()}) from "
        f"{rec}: {best.candidate.description}.",
        f"# Start values and everything not fitted: {base_path}.",
        "# Each fitted field carries std_error, one standard error from the Jacobian at the "
        "optimum; [identification]",
        "# holds the correlations, the scores on the validation part, the warnings and every "
        "candidate's fit.",
        "",
    ]
    for section, names in SECTIONS.items():
        lines.append(f"[{section}]")
        for n in names:
            entry = base_raw[section][n]
            value = best.values.get(n, float(getattr(ident.base, n)))
            # a base file that is itself identified: its own note goes, this one replaces it
            desc = str(entry["description"]).split("; identified from ")[0]
            desc = desc.split("; not fitted (from ")[0]
            table: dict[str, Any] = {"value": float(value), "unit": entry["unit"]}
            if n in best.values:
                table["std_error"] = best.std_errors[n]
                table["description"] = (f"{desc}; identified from {rec} ({best.candidate.name}"
                                        f" fit, start {best.start[n]:g})")
            else:
                table["description"] = f"{desc}; not fitted (from {base_path.name})"
            lines.append(f"{n} = {toml_value(table)}")
        lines.append("")
    lines.append("[sensors]")
    lines.append(f"dC = {toml_value(_noise_entry(ident, base_raw['sensors']['dC'], rec))}")
    lines.append("")
    lines.append("[design]")
    for name, entry in base_raw["design"].items():
        entry = dict(entry)
        if name == "model_error_weight":
            entry = _model_error_entry(ident, entry, rec)
        if name == "damper_lag":
            entry["value"] = best.candidate.damper_lag
            entry["description"] = (f"{str(entry['description']).split('; set by')[0]}; "
                                    f"set by cosim identify: the "
                                    f"{best.candidate.name} fit, tau on the "
                                    f"{best.candidate.damper_lag}")
        lines.append(f"{name} = {toml_value(entry)}")
    if "damper_lag" not in base_raw["design"]:
        lines.append("damper_lag = " + toml_value({
            "value": best.candidate.damper_lag, "unit": "",
            "description": f"Where tau lags; set by cosim identify (the {best.candidate.name} "
                           "fit)"}))
    lines.append("")
    lines += _identification_tables(ident, rec)
    return "\n".join(lines) + "\n"


def _model_error_entry(ident: Identification, base: dict[str, Any], rec: str
                       ) -> dict[str, Any]:
    """[design] model_error_weight: the intensity q of white noise on the F_ER equation
    (dF_ER/dt = (F_NL u' - F_ER) / tau + w) whose stationary variance, q tau / 2, is the
    load cell's residual variance r^2 on the fit part: q = 2 r^2 / tau, so that the
    observer designed from the file trusts the identified model as far as it fitted (r holds
    the load cell's noise too: an upper bound); the base file's when the fit did not see
    the load cell."""
    r = ident.best.sigma.get("F_D")
    if r is None:
        return base
    tau = float(ident.best.values.get("tau", ident.base.tau))
    desc = str(base["description"]).split("; set by cosim identify")[0]
    return {**base, "value": float(2.0 * r * r / tau),
            "description": f"{desc}; set by cosim identify from {rec}: 2 r^2 / tau, the "
                           f"load cell's residual RMS r = {r:.3g} N on the fit part and "
                           f"tau = {tau:.3g} s"}


def _noise_entry(ident: Identification, base: dict[str, Any], rec: str) -> dict[str, Any]:
    """[sensors] dC: the accelerometers' noise as the fit found it (the residual RMS on the
    fit part), so that the observer designed from the file weighs its sensors by what they
    are; the base file's when the fit did not see both."""
    sigma = ident.best.sigma
    if not all(c in sigma for c in ("acc_s", "acc_us")):
        return dict(base)
    return {"value": [sigma["acc_s"], sigma["acc_us"]], "unit": base["unit"],
            "description": f"Noise std of acc_s and acc_us (eq 7 dC); identified from {rec}: "
            "the residual RMS of the fit"}


def _identification_tables(ident: Identification, rec: str) -> list[str]:
    best, d = ident.best, ident.data
    t = d.time
    summary = {
        "recording": rec,
        "model": best.candidate.name,
        "fitted": list(best.names),
        "channels": list(d.measured),
        "ranked_by": f"validation NRMSE of {d.primary}",
        "fit_part": [float(t[d.first]), float(t[d.n_fit - 1])],
        "validation_part": [float(t[d.n_fit]), float(t[-1])],
        "transient": float(t[d.first] - t[0]),
        "road": d.road,
        "duty_delay": best.u_delay,
        "noise": best.sigma,
        "fit_nrmse": best.fit_nrmse,
        "validation_nrmse": best.validation_nrmse,
        "validation_esr": best.validation_esr,
        "intervals": {n: list(v) for n, v in best.intervals.items()},
        "condition": best.condition,
        "evaluations": best.evaluations,
        "warnings": best.warnings,
        "left_out": ident.left_out,
    }
    lines = ["[identification]",
             "# what the fit saw and how well the fitted model predicts the part it did not see"]
    lines += [f"{k} = {toml_value(v)}" for k, v in summary.items()]
    lines += ["", "[identification.correlation]",
              f"names = {toml_value(list(best.names))}",
              "matrix = ["]
    lines += [f"  {toml_value([_round(x) for x in row])}," for row in best.correlation]
    lines += ["]", ""]
    for rank, f in enumerate(ident.fits, 1):
        lines += ["[[identification.candidates]]",
                  f"rank = {rank}",
                  f"model = {toml_value(f.candidate.name)}",
                  f"description = {toml_value(f.candidate.description)}",
                  f"validation_nrmse = {toml_value(f.validation_nrmse)}",
                  f"values = {toml_value(f.values)}",
                  f"std_errors = {toml_value(f.std_errors)}",
                  f"warnings = {toml_value(f.warnings)}", ""]
    return lines


def _round(x: float) -> float:
    return float(f"{x:.6g}") if math.isfinite(x) else x


#: Sample spacings within this fraction of their median are a uniform clock (a time column
#: written in decimal differs from k h in its last digits).
UNIFORM_RTOL = 1e-6


def sampling(t: np.ndarray) -> str:
    """How the recording was sampled: its rate, and whether its clock jitters (a real DAQ's:
    accepted, the plant is stepped at the recorded times, so it says so)."""
    dt = np.diff(np.asarray(t, dtype=float))
    med = float(np.median(dt))
    if float(np.max(dt) - np.min(dt)) <= UNIFORM_RTOL * med:
        return f"{1.0 / med:.6g} Hz, uniform"
    return (f"{1.0 / med:.6g} Hz median, jittered: spacing {1e3 * float(np.min(dt)):.6g} ... "
            f"{1e3 * float(np.max(dt)):.6g} ms (std {1e6 * float(np.std(dt)):.3g} us); the "
            "plant is stepped at the recorded times")


def format_report(ident: Identification, recording: Path) -> str:
    """The terminal report: parts, the best fit's values and scores, warnings, the ranking."""
    d, best = ident.data, ident.best
    t = d.time
    out = [f"identification from {recording}",
           f"  samples     {len(t)} over {t[-1] - t[0]:.3f} s; fit part {t[d.first]:.3f} ... "
           f"{t[d.n_fit - 1]:.3f} s, validation part {t[d.n_fit]:.3f} ... {t[-1]:.3f} s",
           f"  sampling    {sampling(t)}",
           f"  channels    {', '.join(d.measured)} (ranked by the validation NRMSE of "
           f"{d.primary})",
           "",
           "| rank | model | " + " | ".join(f"NRMSE {c}" for c in d.measured)
           + " | warnings |",
           "|---|---|" + "---|" * len(d.measured) + "---|"]
    for rank, f in enumerate(ident.fits, 1):
        scores = " | ".join(_pct(f.validation_nrmse[c]) for c in d.measured)
        mark = " (observer's)" if f is best else ""
        out.append(f"| {rank} | {f.candidate.name}{mark} | {scores} | {len(f.warnings)} |")
    out += ["", f"parameter file: the {best.candidate.name} fit ({best.candidate.description}),"
            f" {best.evaluations} evaluations, condition number {best.condition:.3g}", "",
            "| parameter | start | fitted | std error | relative | if white | 2-sigma "
            "profile interval |", "|---|---|---|---|---|---|---|"]
    for n in best.names:
        if n in INITIAL_STATE:
            continue
        v, se = best.values[n], best.std_errors[n]
        lo, hi = best.intervals.get(n, (math.nan, math.nan))
        out.append(f"| {n} | {best.start[n]:.6g} | {v:.6g} | {se:.3g} | "
                   f"{_pct(se / abs(v)) if v and n != DUTY_DELAY else 'n/a'} | "
                   f"{best.white_std_errors[n]:.3g} | "
                   + (f"{lo:.6g} ... {hi:.6g} |" if math.isfinite(lo) else "n/a |"))
    start = [n for n in best.names if n in INITIAL_STATE]
    out += ["", "  std error   autocorrelation-consistent (Newey-West); 'if white': the "
            "classical one, right only if the residuals were white; the interval: profile "
            "likelihood, scaled likewise"]
    if start:
        out.append("  start       fitted, the plant's state at the first sample: "
                   + ", ".join(f"{n[3:]} {best.values[n]:.3g}" for n in start))
    out += [f"  timing      road {d.road} between samples; the duty acts "
            f"{1e3 * best.u_delay:+.4g} ms after its sample"
            + (" (fitted)" if d.u_delay is None else " (given)")]
    out += ["", "  validation  " + ", ".join(
        f"{c} NRMSE {_pct(best.validation_nrmse[c])} ESR {best.validation_esr[c]:.4f}"
        for c in d.measured)]
    out.append("  noise       " + ", ".join(f"{c} {best.sigma[c]:.3g} {UNITS[c]}"
                                           for c in d.measured) + " (residual RMS on the fit "
               "part)")
    if best.warnings:
        out.append("")
        out += [f"  warning: {w}" for w in best.warnings]
    others = [f for f in ident.fits if f is not best and f.warnings]
    if others:
        out.append(f"  ({sum(len(f.warnings) for f in others)} warnings of the other "
                   "candidates: see the parameter file's [identification] table)")
    out += [f"  note: {why}" for why in ident.left_out]
    if ident.fits[0] is not best:
        top = ident.fits[0]
        out += ["", f"  note: the {top.candidate.name} model predicts the validation part "
                f"better ({_pct(top.score(d.primary))} against "
                f"{_pct(best.score(d.primary))}); the observer carries the tanh damper, so "
                "expect the model error in its estimate"]
    return "\n".join(out)


def _pct(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:.2f} %"


def residual_figure(ident: Identification, title: str) -> Figure:
    """Per channel: measured and simulated (best observer fit) on top, the residual of every
    candidate below; the fit part's transient and the validation part are marked."""
    from matplotlib.figure import Figure

    d, best = ident.data, ident.best
    chans = list(d.measured)
    t = d.time
    fig = Figure(figsize=(10, 2.4 * 2 * len(chans)), layout="constrained")
    axes = fig.subplots(2 * len(chans), 1, sharex=True)
    for k, c in enumerate(chans):
        col = OUTPUTS.index(CHANNELS[c])
        top, low = axes[2 * k], axes[2 * k + 1]
        top.plot(t, d.measured[c], lw=0.7, color="k", label=f"{c} measured")
        top.plot(t, best.simulated[:, col], lw=0.7, color="tab:red", alpha=0.85,
                 label=f"{c} simulated ({best.candidate.name})")
        top.set_ylabel(f"{c} [{UNITS[c]}]")
        for f in ident.fits:
            low.plot(t, f.simulated[:, col] - d.measured[c], lw=0.6,
                     label=f"{f.candidate.name} (validation NRMSE "
                     f"{_pct(f.validation_nrmse[c])})")
        low.set_ylabel(f"residual [{UNITS[c]}]")
        for ax in (top, low):
            ax.axvspan(t[0], t[d.first], color="0.92")
            ax.axvline(t[d.n_fit], color="tab:blue", lw=0.8, ls="--")
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=7)
    axes[0].set_title(f"{title}: grey transient, validation part after the dashed line",
                      fontsize=10)
    axes[-1].set_xlabel("time [s]")
    axes[-1].set_xlim(t[0], t[-1])
    return fig


def validation_rows(ident: Identification, rec: Any) -> np.ndarray:
    """The validation part of the recording in ``cosim replay``'s columns (F_D when
    measured)."""
    d = ident.data
    names = ["time", "acc_s", "acc_us", "u"] + (["F_D"] if rec.force is not None else [])
    out = np.zeros(len(d.time) - d.n_fit, dtype=[(n, "f8") for n in names])
    for n in names:
        out[n] = rec.column(n)[d.n_fit:]
    return out
