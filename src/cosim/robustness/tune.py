"""Tune an estimator's noise settings once, on the suite's tuning cases, by a grid search.

Every estimator that has noise settings gets the same grid and the same cases: the Kalman
baselines their process noise (road velocity, F_ER model error), the package's designs their
disturbance weights (the same two quantities). The lowest worst-case ESR over the cases and
the sample times wins, and points whose worst ESRs agree within TIE (closer than a case's
ESR resolves a setting) are ranked by their next-worst, and so on (a leximax order): one
hard case that no setting moves must not leave the choice to its fifth digit. The suite then
freezes the winners (the suite spec for the baselines,
the parameter file's [design] for the default). The default design's weights also make the
observer of Table 2 (the paper's plant and model), so its winner is the best grid point whose
weights keep Table 2 at or below the paper (:func:`keeps_table2`, checked in the order of the
tuning score).
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from cosim.estimators import NoiseSettings
from cosim.robustness.run import DesignCache, evaluate, prepare
from cosim.robustness.spec import EstimatorSpec, Suite

#: The grid: road velocity intensity (m^2/s) and F_ER model-error intensity (N^2/s). The
#: ISO class C road at 1:5 and 10 m/s has a road-velocity intensity of about 2e-5 m^2/s.
ROAD_GRID = (2e-5, 6e-5, 2e-4, 6e-4, 2e-3)
MODEL_ERROR_GRID = (10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0, 1e4)
#: The tuning cases are run at both sample times; the worst ESR is the score, so a setting
#: has to work on each case at 1 ms and at 5 ms.
SAMPLE_TIMES = (0.001, 0.005)
#: Worst-case ESRs closer than this, relatively, are a tie: the next-worst case decides
#: (chosen: 1 %; on the shipped tuning cases 12 of the 35 grid points of the default lie
#: within 1 % of 0.0630, the chirp's ESR at 5 ms, which none of them moves).
TIE = 0.01


@dataclass(frozen=True)
class TuningPoint:
    estimator: str
    road: float
    model_error: float
    esrs: tuple[float, ...]  # ESR on each tuning case at each sample time

    @property
    def esr(self) -> float:
        """The worst ESR over the tuning runs: the score."""
        return max(self.esrs)


def with_noise(spec: EstimatorSpec, road: float, model_error: float) -> EstimatorSpec:
    """``spec`` with the grid point's noise settings (a design: its two weights)."""
    if spec.designed:
        return replace(spec, settings={**spec.settings, "road_weight": road,
                                       "model_error_weight": model_error})
    return replace(spec, noise=NoiseSettings(road=road, model_error=model_error))


def tune(suite: Suite, fmus: dict[str, Path], names: Sequence[str],
         roads: Sequence[float] = ROAD_GRID, model_errors: Sequence[float] = MODEL_ERROR_GRID,
         sample_times: Sequence[float] = SAMPLE_TIMES,
         progress: Callable[[str], None] | None = None) -> list[TuningPoint]:
    """The worst ESR over the tuning cases and ``sample_times`` of each estimator of ``names``
    at every grid point (each case's physics run once per sample time)."""
    designs = DesignCache()
    preps = [prepare(replace(base, overrides={**base.overrides, "scenario.sample_time": ts}),
                     fmus) for base in suite.tuning_cases for ts in sample_times]
    points = []
    for road, me in itertools.product(roads, model_errors):
        if progress:
            progress(f"road {road:g} m^2/s, model error {me:g} N^2/s")
        specs = [with_noise(suite.estimator(n), road, me) for n in names]
        esrs: dict[str, list[float]] = {n: [] for n in names}
        for prep in preps:
            res = evaluate(prep, specs, fmus, designs)
            for n in names:
                esrs[n].append(res.esr.get(n, math.inf))
        points += [TuningPoint(n, road, me, tuple(esrs[n])) for n in names]
    return points


def leximax(a: TuningPoint, b: TuningPoint, tie: float = TIE) -> int:
    """-1, 0 or 1 as ``a`` is better than, tied with or worse than ``b``: their ESRs compared
    worst first, values within ``tie`` of each other (relatively) equal."""
    for x, y in zip(sorted(a.esrs, reverse=True), sorted(b.esrs, reverse=True),
                    strict=True):
        if not (math.isfinite(x) and math.isfinite(y)):
            if math.isfinite(x) != math.isfinite(y):
                return -1 if math.isfinite(x) else 1
            continue
        if abs(x - y) > tie * max(x, y):
            return -1 if x < y else 1
    return 0


def best(points: Sequence[TuningPoint], name: str,
         admissible: Callable[[TuningPoint], bool] | None = None) -> TuningPoint:
    """The best grid point for estimator ``name`` in the :func:`leximax` order, among those
    ``admissible`` accepts (asked in that order, best first)."""
    ranked = sorted((p for p in points if p.estimator == name),
                    key=functools.cmp_to_key(leximax))
    for p in ranked:
        if admissible is None or admissible(p):
            return p
    raise ValueError(f"no grid point of {name} is admissible")


def keeps_table2(road: float, model_error: float, fmus: dict[str, Path]) -> bool:
    """True when the default design with these weights keeps ESR and NRMSE of all six tests
    at or below the paper's Table 2 (the weights' other use)."""
    from cosim.experiments.table2 import default_within_paper

    return default_within_paper(fmus, {"road_weight": road, "model_error_weight": model_error})


def format_tuning(suite: Suite, points: Sequence[TuningPoint],
                  winners: dict[str, TuningPoint] | None = None) -> str:
    """Markdown: each estimator's ESR over the grid and its best point (``winners``, else
    the lowest ESR)."""
    names = list(dict.fromkeys(p.estimator for p in points))
    roads = sorted({p.road for p in points})
    mes = sorted({p.model_error for p in points})
    on = " and ".join(c.scenario for c in suite.tuning_cases)
    lines = [f"# Tuning on {on} (the worst ESR at 1 and 5 ms)", "",
             f"Best: the lowest worst-case ESR; worst cases within {TIE:.0%} of each other "
             "are ranked by the next-worst case, and so on.", ""]
    for n in names:
        b = (winners or {}).get(n) or best(points, n)
        lines += [f"## {n}: {suite.estimator(n).label}", "",
                  f"Best: road {b.road:g} m^2/s, model error {b.model_error:g} N^2/s, "
                  f"worst ESR {b.esr:.5f}, next-worst {_next_worst(b):.5f}"
                  + (" (the best whose weights keep Table 2 at or below the paper)"
                     if n == suite.default else "") + ".", "",
                  "| road \\\\ model error | " + " | ".join(f"{m:g}" for m in mes) + " |",
                  "|---|" + "---|" * len(mes)]
        for r in roads:
            vals = {p.model_error: p.esr for p in points if p.estimator == n and p.road == r}
            lines.append(f"| {r:g} | " + " | ".join(
                f"{vals[m]:.5f}" if math.isfinite(vals[m]) else "-" for m in mes) + " |")
        lines.append("")
    return "\n".join(lines)


def _next_worst(p: TuningPoint) -> float:
    return sorted(p.esrs, reverse=True)[1] if len(p.esrs) > 1 else math.nan
