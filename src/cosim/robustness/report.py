"""The robustness report: Markdown and CSV tables, the targets' tally, and figures."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np

from cosim.data.output import atomic_write, write_text
from cosim.robustness.duty import duty_bins, format_duty_table, high_low_ratio
from cosim.robustness.run import CaseResult
from cosim.robustness.spec import Suite

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _cell(value: float | None, fmt: str) -> str:
    return "-" if value is None or not math.isfinite(value) else fmt.format(value)


#: The sample times the ESR target holds at (10 ms is reported, not targeted).
TARGET_SAMPLE_TIMES = (0.001, 0.002, 0.005)


def targets(suite: Suite, results: list[CaseResult]) -> dict[str, object]:
    """The default design against the targets over the cases (not the ablations) sampled
    at TARGET_SAMPLE_TIMES, and the ratio of its RMS error at the top duty bin to the bottom
    one at each sample time."""
    cases = [r for r in results if not r.case.base
             and any(abs(r.scenario.sample_time - t) < 1e-12 for t in TARGET_SAMPLE_TIMES)]
    d = suite.default
    base = [b.name for b in suite.baselines]
    esrs = [r.esr.get(d, math.inf) for r in cases]

    def better(r: CaseResult) -> bool:
        bests = [r.esr[b] for b in base if b in r.esr]
        return d in r.esr and bool(bests) and r.esr[d] <= min(bests)

    bins = duty_bins(results, [d], suite.duty_bins)
    return {
        "cases": len(cases),
        "target": sum(e <= suite.target_esr for e in esrs),
        "stretch": sum(e <= suite.stretch_esr for e in esrs),
        "beats_baselines": sum(better(r) for r in cases),
        "worst": max(esrs) if esrs else math.nan,
        "worst_case": cases[int(np.argmax(esrs))].case.name if esrs else "",
        "duty_ratio": {ts: high_low_ratio(bins, d, ts) for ts in
                       sorted({b.sample_time for b in bins})},
    }


def format_report(suite: Suite, results: list[CaseResult]) -> str:
    """Markdown: ESR and NRMSE tables (cases, then ablations) and the targets' tally."""
    names = [e.name for e in suite.estimators]
    labels = {e.name: e.label for e in suite.estimators}
    lines = [f"# Robustness suite: {suite.description}", ""]
    legend = ", ".join(f"**{n}** = {labels[n]}" for n in names)
    lines += [f"Estimators: {legend}.", ""]
    t = targets(suite, results)
    ratios = ", ".join(f"{v:.2f} at {1e3 * k:g} ms"
                       for k, v in t["duty_ratio"].items())  # type: ignore[attr-defined]
    lines += [
        f"Default design (`{suite.default}`), over the cases sampled at "
        f"{', '.join(f'{1e3 * x:g}' for x in TARGET_SAMPLE_TIMES)} ms: ESR <= "
        f"{suite.target_esr:g} in {t['target']} of "
        f"{t['cases']} cases, <= {suite.stretch_esr:g} (stretch) in {t['stretch']}, at or "
        f"below the better Kalman baseline ({', '.join(b.name for b in suite.baselines)}) in "
        f"{t['beats_baselines']} of {t['cases']}; worst ESR {t['worst']:.4f} "
        f"({t['worst_case']}). Its RMS error at duties {suite.duty_bins[-2]:g}-1 over that at "
        f"0-{suite.duty_bins[1]:g}: {ratios}.", ""]
    for title, rows in (("Cases", [r for r in results if not r.case.base]),
                        ("One effect removed", [r for r in results if r.case.base])):
        if not rows:
            continue
        for metric, fmt in (("ESR", "{:.4f}"), ("NRMSE", "{:.2%}")):
            lines += [f"## {title}: {metric}", "",
                      "| case | " + " | ".join(names) + " |",
                      "|---|" + "---|" * len(names)]
            for r in rows:
                vals = r.esr if metric == "ESR" else r.nrmse
                best = min((vals[n] for n in names if n in vals), default=math.nan)
                cells = []
                for n in names:
                    c = _cell(vals.get(n), fmt)
                    cells.append(f"**{c}**" if vals.get(n) == best else c)
                lines.append(f"| {r.case.name} | " + " | ".join(cells) + " |")
            lines.append("")
    lines += ["## Error by duty", ""]
    lines += format_duty_table(duty_bins(results, names, suite.duty_bins), labels)
    notes = [f"- {r.case.name}: wheel off the road {r.liftoff:.1%} of the time"
             for r in results if r.liftoff > 0.0]
    notes += [f"- {r.case.name}: {r.clipped:.1%} of the samples at an ADC limit"
              for r in results if r.clipped > 0.0]
    notes += [f"- {r.case.name}, {n}: {why}" for r in results for n, why in r.errors.items()]
    if notes:
        lines += ["Notes:", "", *notes, ""]
    lines.append("Bold: the lowest value of the row. ESR (eq 20) and NRMSE (eq 21) over the "
                 "samples at t >= the scenario's metric_start.")
    return "\n".join(lines)


def write_report(suite: Suite, results: list[CaseResult], out: Path,
                 figures: bool = True) -> list[Path]:
    """Write robustness.md, robustness.csv and (optionally) the figures into ``out``, each
    atomically (a temporary file renamed when complete)."""
    def table(fh: IO[str]) -> None:
        w = csv.writer(fh)
        w.writerow(["case", "scenario", "base", "removed", "estimator", "esr", "nrmse",
                    "liftoff", "clipped", "error"])
        for r in results:
            for e in suite.estimators:
                w.writerow([r.case.name, r.case.scenario, r.case.base, r.case.removed,
                            e.name, r.esr.get(e.name, ""), r.nrmse.get(e.name, ""),
                            r.liftoff, r.clipped, r.errors.get(e.name, "")])

    def by_duty(fh: IO[str]) -> None:
        w = csv.writer(fh)
        w.writerow(["sample_time", "estimator", "duty_low", "duty_high", "rms_error",
                    "rms_force", "samples"])
        for b in duty_bins(results, [e.name for e in suite.estimators], suite.duty_bins):
            w.writerow([b.sample_time, b.estimator, b.low, b.high, b.rms_error, b.rms_force,
                        b.samples])

    md = write_text(out / "robustness.md", format_report(suite, results) + "\n",
                    what="robustness report")
    path = atomic_write(out / "robustness.csv", table, what="robustness table")
    duty = atomic_write(out / "robustness_duty.csv", by_duty, what="per-duty table")
    written = [md, path, duty]
    if figures:
        written += write_figures(suite, results, out)
    return written


def write_figures(suite: Suite, results: list[CaseResult], out: Path) -> list[Path]:
    """ESR per case and estimator, and the force traces of the figure cases."""
    from cosim.experiments.plots import save_figure

    written = [save_figure(esr_figure(suite, results), out / "robustness_esr.png")]
    for r in results:
        if r.case.name in suite.figure_cases:
            slug = "".join(c if c.isalnum() else "_" for c in r.case.name).strip("_")
            written.append(save_figure(trace_figure(suite, r), out / f"{slug}_force.png"))
    return written


def esr_figure(suite: Suite, results: list[CaseResult]) -> Figure:
    """ESR of every estimator per case (log scale), the target as a line."""
    from matplotlib.figure import Figure

    names = [e.name for e in suite.estimators]
    labels = [r.case.name for r in results]
    fig = Figure(figsize=(11, 0.32 * len(labels) + 1.8), layout="constrained")
    ax = fig.add_subplot()
    height = 0.8 / len(names)
    for k, n in enumerate(names):
        ys = np.arange(len(results)) + (k - (len(names) - 1) / 2) * height
        vals = [r.esr.get(n, np.nan) for r in results]
        ax.barh(ys, vals, height=height, label=suite.estimator(n).label)
    ax.axvline(suite.target_esr, color="k", ls="--", lw=1, label=f"target {suite.target_esr:g}")
    ax.set_xscale("log")
    ax.set_yticks(np.arange(len(results)), labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("ESR (eq 20): Var(F_D_hat - F_D) / Var(F_D), log scale")
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(axis="x", which="both", alpha=0.3)
    return fig


def trace_figure(suite: Suite, r: CaseResult) -> Figure:
    """The true force and the estimates over a 1 s window, and the estimation errors."""
    from matplotlib.figure import Figure

    t = r.time
    busy = np.argmax(np.abs(r.force) * (t >= r.scenario.metric_start))
    t0 = max(r.scenario.metric_start, t[busy] - 0.5)
    m = (t >= t0) & (t <= t0 + 1.0)
    fig = Figure(figsize=(10, 6), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(t[m], r.force[m], "k", lw=1.6, label="true F_D")
    for e in suite.estimators:
        if e.name in r.estimates:
            ax1.plot(t[m], r.estimates[e.name][m], lw=0.9,
                     label=f"{e.label} (ESR {r.esr[e.name]:.3f})")
            ax2.plot(t[m], r.estimates[e.name][m] - r.force[m], lw=0.9)
    ax1.set_ylabel("damper force [N]")
    ax1.set_title(f"{r.case.name}: true force and estimates (a 1 s window)")
    ax1.legend(fontsize=7, ncol=2)
    ax2.set_ylabel("estimate - true [N]")
    ax2.set_xlabel("time [s]")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    return fig
