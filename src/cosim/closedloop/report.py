"""The closed-loop report: closedloop.md and closedloop.csv, the targets' tally, and per
scenario the body acceleration's PSD and the tyre-load variation's."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np

from cosim.closedloop.run import LAWS, LoopRow, LoopRun
from cosim.data.output import atomic_write, write_text

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: closedloop.csv's columns, in order.
COLUMNS = ("scenario", "controller", "force_source", "rms_acc_s", "rms_tyre_load", "rms_z_def",
           "esr", "stable", "worst_quarter", "mean_duty")
#: The estimate may cost a law this much comfort or road holding against the true force.
TOLERANCE = 0.10


def verdicts(rows: Sequence[LoopRow]) -> list[dict[str, object]]:
    """Per scenario and law: the estimated-force run against the true-force run (within
    TOLERANCE) and against the best fixed duty (lower), in comfort and road holding."""
    out = []
    for sc in dict.fromkeys(r.scenario for r in rows):
        mine = [r for r in rows if r.scenario == sc]
        fixed = [r for r in mine if r.force_source == "passive"]
        best_acc = min(r.rms_acc_s for r in fixed)
        best_tyre = min(r.rms_tyre_load for r in fixed)
        for law in LAWS:
            est = next((r for r in mine if r.controller == law
                        and r.force_source == "estimated"), None)
            true = next((r for r in mine if r.controller == law and r.force_source == "true"),
                        None)
            if est is None or true is None:
                continue
            out.append({
                "scenario": sc, "law": law,
                "acc_vs_true": est.rms_acc_s / true.rms_acc_s - 1.0,
                "tyre_vs_true": est.rms_tyre_load / true.rms_tyre_load - 1.0,
                "acc_vs_fixed": est.rms_acc_s / best_acc - 1.0,
                "tyre_vs_fixed": est.rms_tyre_load / best_tyre - 1.0,
                "stable": est.stable and true.stable,
            })
    return out


def format_report(rows: Sequence[LoopRow]) -> str:
    """Markdown: every run's figures, then the targets per scenario and law."""
    lines = ["# Closed loop: the observer's estimate fed back to semi-active control", "",
             "| scenario | controller | force | RMS body acc. [m/s2] | RMS tyre-load var. [N] "
             "| RMS z_def [mm] | ESR | stable | mean duty |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.scenario} | {r.controller} | {r.force_source} | {r.rms_acc_s:.4f} "
                     f"| {r.rms_tyre_load:.4f} | {1e3 * r.rms_z_def:.3f} | {_f(r.esr)} | "
                     f"{'yes' if r.stable else 'NO'} ({r.worst_quarter:.2f}) | "
                     f"{r.mean_duty:.2f} |")
    v = verdicts(rows)
    n_true = sum(abs(x["acc_vs_true"]) <= TOLERANCE and abs(x["tyre_vs_true"]) <= TOLERANCE
                 for x in v)  # type: ignore[operator]
    lines += ["", "## Targets", "",
              f"With the estimated force, comfort and road holding within "
              f"{TOLERANCE:.0%} of the same law on the true force: {n_true} of {len(v)}; "
              "against the best fixed duty (negative: better):", "",
              "| scenario | law | body acc. vs true force | tyre load vs true force | "
              "body acc. vs best fixed duty | tyre load vs best fixed duty | stable |",
              "|---|---|---|---|---|---|---|"]
    for x in v:
        lines.append(f"| {x['scenario']} | {x['law']} | {x['acc_vs_true']:+.1%} | "
                     f"{x['tyre_vs_true']:+.1%} | {x['acc_vs_fixed']:+.1%} | "
                     f"{x['tyre_vs_fixed']:+.1%} | {'yes' if x['stable'] else 'NO'} |")
    lines += ["", "Figures over t >= each scenario's metric_start at the physics step: "
              "comfort is the RMS of the body's acceleration, road holding the RMS of the "
              "tyre-load variation (the deviation from the static load). ESR (eq 20) is the "
              "observer's at its samples, fed back or not. Stable: the run completed, every "
              "value finite and the RMS estimation error below the RMS true force in every "
              "quarter of the window (in brackets, the largest ratio)."]
    return "\n".join(lines)


def _f(x: float) -> str:
    return f"{x:.4f}" if math.isfinite(x) else "-"


def write_report(runs: Sequence[LoopRun], out: Path, figures: bool = True) -> list[Path]:
    """Write closedloop.md, closedloop.csv and (optionally) the figures, atomically."""
    rows = [r.row for r in runs]

    def table(fh: IO[str]) -> None:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([getattr(r, c) for c in COLUMNS])

    written = [write_text(out / "closedloop.md", format_report(rows) + "\n",
                          what="closed-loop report"),
               atomic_write(out / "closedloop.csv", table, what="closed-loop table")]
    if figures:
        from cosim.experiments.plots import save_figure

        for sc in dict.fromkeys(r.row.scenario for r in runs):
            mine = [r for r in runs if r.row.scenario == sc]
            written.append(save_figure(psd_figure(mine, "plant.acc_s_clean"),
                                       out / f"{sc}_acc_psd.png"))
            written.append(save_figure(psd_figure(mine, "plant.F_tyre"),
                                       out / f"{sc}_tyre_load_psd.png"))
    return written


def psd_figure(runs: Sequence[LoopRun], column: str) -> Figure:
    """Welch PSDs of ``column`` for each law on the estimated force (solid) and on the true
    force (dashed), and for the fixed duty with the lowest RMS of it."""
    from matplotlib.figure import Figure
    from scipy.signal import welch

    what = {"plant.acc_s_clean": ("body acceleration", "m/s2", "rms_acc_s"),
            "plant.F_tyre": ("tyre-load variation", "N", "rms_tyre_load")}[column]
    fixed = [r for r in runs if r.row.force_source == "passive"]
    best = min(fixed, key=lambda r: getattr(r.row, what[2]))
    fig = Figure(figsize=(9, 5), layout="constrained")
    ax = fig.add_subplot()
    shown = [best] + [r for r in runs if r.row.force_source != "passive"]
    colors = {"skyhook": "C0", "groundhook": "C2", "tracking": "C3"}
    for r in shown:
        t = r.result["time"]
        m = t >= 1.0
        x = r.result[column][m]
        fs = 1.0 / float(np.median(np.diff(t)))
        f, p = welch(x, fs=fs, nperseg=min(4096, len(x)))
        style = dict(color="k", lw=1.2) if r is best else dict(
            color=colors.get(r.row.controller, "C4"), lw=1.0,
            ls="-" if r.row.force_source == "estimated" else "--")
        ax.loglog(f[1:], p[1:], label=f"{r.row.controller}, {r.row.force_source} force "
                  f"(RMS {getattr(r.row, what[2]):.3g} {what[1]})", **style)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"PSD of the {what[0]} [{what[1]}^2/Hz]")
    ax.set_title(f"{runs[0].row.scenario}: {what[0]}, each law on the estimated (solid) and "
                 "the true (dashed) force, and the best fixed duty")
    ax.legend(fontsize=7)
    ax.grid(which="both", alpha=0.3)
    return fig
