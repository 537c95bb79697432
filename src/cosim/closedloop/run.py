"""One closed-loop scenario: each control law on the plant's true force and on the observer's
estimate, beside fixed duties, in one co-simulation each (the observer and the controller on
their own clock at the scenario's sample time when it samples more slowly than the physics).

The figures of a run, over t >= the scenario's metric_start at the physics step:

- comfort: the RMS of the body's acceleration (the plant's clean acc_s);
- road holding: the RMS of the tyre-load variation (the plant's F_tyre, a deviation from the
  static load);
- the suspension's working space: the RMS deflection z_def;
- the observer's ESR (eq 20) at its samples, also in the fixed-duty runs, where it is not fed
  back.

The controller reads the plant's velocities and deflection in every run (a rig's deflection
sensor and an integrated body accelerometer), so that the force it is fed is the one thing
the two runs of a law differ by.

Stability: a semi-active damper only dissipates (its duty is bounded in [0, 1]), so the plant
cannot be destabilised by any duty sequence; what the loop can break is the estimate it feeds
back. Each run is checked for it: complete, every recorded value finite, and in every quarter
of the metric window the RMS estimation error below the RMS true force.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from cosim.design import ObserverDesign
from cosim.errors import CosimUserError
from cosim.experiments.experiment import FORCE, FORCE_HAT, closed_loop_system
from cosim.experiments.metrics import esr
from cosim.experiments.scenario import CONTROLLER_LAWS, Scenario
from cosim.master import CoSimulation
from cosim.master.results import SimulationResult

#: The laws run on each scenario, and the fixed duties beside them.
LAWS = ("skyhook", "groundhook", "tracking")
FIXED_DUTIES = (0.0, 0.35, 1.0)
#: force_source of the rows: the controller fed the plant's force, the estimate, or a fixed
#: duty (no feedback).
SOURCES = ("true", "estimated", "passive")


class ClosedLoopError(CosimUserError):
    """A closed-loop scenario cannot be run as asked."""


@dataclass(frozen=True)
class LoopRow:
    """One run of a scenario: a law (or a fixed duty) and the force it was fed."""

    scenario: str
    controller: str  # "skyhook", "groundhook", "tracking", or "fixed 0.35"
    force_source: str  # "true", "estimated" or "passive"
    rms_acc_s: float  # m/s^2, comfort
    rms_tyre_load: float  # N, road holding
    rms_z_def: float  # m, working space
    esr: float  # eq 20, the observer's (fed back or not)
    stable: bool
    worst_quarter: float  # the largest RMS error / RMS force over the window's quarters
    mean_duty: float


@dataclass(frozen=True)
class LoopRun:
    """A row and its recorded run (for the figures)."""

    row: LoopRow
    result: SimulationResult


def plan(scenario: Scenario) -> list[tuple[str, str, Scenario]]:
    """(controller, force_source, scenario to run) of every row of a closed-loop scenario."""
    if scenario.controller is None:
        raise ClosedLoopError(f"{scenario.path}: no [controller] section: a closed loop needs "
                              "one (e.g. [controller] law = \"skyhook\")")
    out = []
    for law in LAWS:
        for src in SOURCES[:2]:
            ctrl = {**scenario.controller, "law": CONTROLLER_LAWS[law]}
            out.append((law, src, replace(scenario, controller=ctrl, feedback=src)))
    for duty in FIXED_DUTIES:
        ctrl = {**scenario.controller, "law": CONTROLLER_LAWS["fixed"], "duty": duty}
        out.append((f"fixed {duty:g}", "passive", replace(scenario, controller=ctrl,
                                                          feedback="true")))
    return out


def run_scenario(scenario: Scenario, design: ObserverDesign, fmus: dict[str, Path],
                 progress: Callable[[str], None] | None = None) -> list[LoopRun]:
    """Every row of a closed-loop scenario."""
    runs = []
    for name, src, sc in plan(scenario):
        if progress:
            progress(f"{scenario.name}: {name}, {src} force")
        feedback = "estimated" if src == "estimated" else "true"
        with CoSimulation(closed_loop_system(sc, design, fmus, feedback)) as cosim:
            result = cosim.run(progress=False)
        runs.append(LoopRun(row=_row(sc, name, src, result), result=result))
    return runs


def _row(sc: Scenario, name: str, src: str, result: SimulationResult) -> LoopRow:
    data = result.data
    m = data["time"] >= sc.metric_start
    k = max(1, round(sc.sample_time / sc.step))
    samples = data[::k]
    ms = samples["time"] >= sc.metric_start
    est, act = samples[FORCE_HAT][ms], samples[FORCE][ms]
    finite = all(np.all(np.isfinite(data[n])) for n in data.dtype.names)
    worst = _worst_quarter(est - act, act)
    return LoopRow(
        scenario=sc.name, controller=name, force_source=src,
        rms_acc_s=_rms(data["plant.acc_s_clean"][m]),
        rms_tyre_load=_rms(data["plant.F_tyre"][m]),
        rms_z_def=_rms(data["plant.z_def"][m]),
        esr=esr(est, act) if finite else math.nan,
        stable=bool(result.complete and finite and worst < 1.0),
        worst_quarter=worst, mean_duty=float(np.mean(data["controller.u"][m])))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _worst_quarter(err: np.ndarray, force: np.ndarray) -> float:
    """The largest RMS error over RMS force of the four quarters of the window."""
    worst = 0.0
    for e, f in zip(np.array_split(err, 4), np.array_split(force, 4), strict=True):
        rf = _rms(f)
        worst = max(worst, _rms(e) / rf if rf > 0 else (0.0 if _rms(e) == 0 else math.inf))
    return worst if np.isfinite(worst) else math.inf
