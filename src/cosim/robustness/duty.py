"""The estimation error by duty: RMS error and RMS true force in duty bins, per estimator.

A semi-active controller moves the duty over [0, 1]; an observer that holds only at low duty
shows it here first. The samples of every case (not the ablations) at one sample time are
pooled, after each case's metric_start, and binned by the commanded duty at the sample.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cosim.robustness.run import CaseResult


@dataclass(frozen=True)
class DutyBin:
    """One estimator's pooled error in one duty bin at one sample time."""

    sample_time: float  # s
    estimator: str
    low: float  # the bin's duties [low, high) (the last bin includes 1)
    high: float
    rms_error: float  # N, RMS of F_D_hat - F_D over the bin's samples
    rms_force: float  # N, RMS of the true F_D over the same samples
    samples: int


def duty_bins(results: Sequence[CaseResult], estimators: Sequence[str],
              edges: Sequence[float]) -> list[DutyBin]:
    """The per-duty table of the cases of ``results`` (not their ablations)."""
    cases = [r for r in results if not r.case.base]
    out = []
    for ts in sorted({r.scenario.sample_time for r in cases}):
        group = [r for r in cases if r.scenario.sample_time == ts]
        for name in estimators:
            have = [r for r in group if name in r.estimates]
            if not have:
                continue
            err, force, duty = _pooled(have, name)
            for lo, hi in itertools.pairwise(edges):
                last = hi >= edges[-1]
                m = (duty >= lo) & ((duty <= hi) if last else (duty < hi))
                out.append(DutyBin(ts, name, lo, hi, _rms(err[m]), _rms(force[m]),
                                   int(m.sum())))
    return out


def _pooled(results: Sequence[CaseResult], name: str
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    err, force, duty = [], [], []
    for r in results:
        m = r.time >= r.scenario.metric_start
        err.append(r.estimates[name][m] - r.force[m])
        force.append(r.force[m])
        duty.append(r.duty[m])
    return np.concatenate(err), np.concatenate(force), np.concatenate(duty)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else math.nan


def high_low_ratio(bins: Sequence[DutyBin], estimator: str, sample_time: float) -> float:
    """RMS error in the top duty bin over that in the bottom one (nan without samples)."""
    mine = [b for b in bins if b.estimator == estimator and b.sample_time == sample_time]
    if not mine or not mine[0].samples or not mine[-1].samples:
        return math.nan
    return mine[-1].rms_error / mine[0].rms_error


def format_duty_table(bins: Sequence[DutyBin], labels: dict[str, str]) -> list[str]:
    """Markdown lines: per sample time, one row per estimator, the RMS error in each duty
    bin; a first row gives the RMS true force."""
    lines: list[str] = []
    for ts in sorted({b.sample_time for b in bins}):
        at = [b for b in bins if b.sample_time == ts]
        names = list(dict.fromkeys(b.estimator for b in at))
        edges = [(b.low, b.high) for b in at if b.estimator == names[0]]
        lines += [f"### Sampled every {1e3 * ts:g} ms: RMS error by duty [N]", "",
                  "| estimator | " + " | ".join(f"{lo:g}-{hi:g}" for lo, hi in edges)
                  + " | top / bottom |",
                  "|---|" + "---|" * (len(edges) + 1)]
        first = [b for b in at if b.estimator == names[0]]
        lines.append("| RMS true force | " + " | ".join(
            f"{b.rms_force:.2f}" if b.samples else "-" for b in first) + " | |")
        for n in names:
            row = [b for b in at if b.estimator == n]
            ratio = high_low_ratio(bins, n, ts)
            lines.append(f"| {n} | " + " | ".join(
                f"{b.rms_error:.2f}" if b.samples else "-" for b in row)
                + f" | {ratio:.2f} |")
        lines.append("")
    if bins:
        lines += ["Each cell pools the samples of every case at that sample time (after its "
                  "metric_start) whose commanded duty lies in the bin; " +
                  ", ".join(f"**{n}** = {labels.get(n, n)}" for n in
                            dict.fromkeys(b.estimator for b in bins)) + ".", ""]
    return lines
