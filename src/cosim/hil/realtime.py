"""Real-time pacing of a co-simulation and the lateness statistics of a paced run.

:class:`Pacer` is the master's ``on_step`` callback. After macro step ``k`` (simulated time
t_k -> t_k+1) the step's *deadline* is the wall-clock instant of t_k+1 scaled by the real-time
factor (1.0 real time, 0.5 half speed). The pacer holds the run until that deadline: it sleeps
most of the remaining time and spins on the monotonic clock (``time.perf_counter``,
CLOCK_MONOTONIC on Linux) for the last ``spin`` seconds, because a sleep may wake late.

- **Schedule.** Deadlines are absolute (anchored once, at the end of the first macro step), so
  a late step never shifts the later ones: there is no silent drift. A run that fell behind
  catches up by running the next steps back to back.
- **Lateness** of step k: the wall time at which the run was released to step k+1, minus the
  deadline of step k. It is the wake-up error when the step had time to spare and the overrun
  when it had not.
- **Overrun**: a step whose computation ended after its deadline.
- **Overload**: as soon as the run is more than ``overload_after`` seconds behind the wall
  clock, ``warn`` is called (at most once per wall-clock second) and the summary says so.

While a pacer is active (``with pacer:``) garbage collection is paused, to keep its pauses out
of the deadlines, and the thread asks for the SCHED_FIFO real-time scheduling class (priority
10; granted to root or with CAP_SYS_NICE, else the run stays SCHED_OTHER and says so): on a
loaded machine it is what keeps the sleeps from waking late behind other processes. Both are
restored on exit. The spin window is capped at a third of the period, so a fast step rate
cannot turn the pacer into a busy loop at real-time priority.
"""

from __future__ import annotations

import gc
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.errors import CosimUserError, UsageError

if TYPE_CHECKING:
    from cosim.design import ObserverDesign
    from cosim.experiments.experiment import ExperimentResult
    from cosim.experiments.scenario import Scenario

#: Default spin window before each deadline, s.
DEFAULT_SPIN = 0.0003
#: Behind the wall clock by more than this (s, or 5 steps if longer) is an overload.
DEFAULT_OVERLOAD = 0.005
#: SCHED_FIFO priority asked for while pacing (1 lowest ... 99 highest).
RT_PRIORITY = 10
_clock = time.perf_counter


class RealtimeError(CosimUserError):
    """Invalid real-time settings (factor, step, spin)."""


class FactorError(RealtimeError, UsageError):
    """A real-time factor out of range: a bad option value (exit code 2)."""


@dataclass(frozen=True)
class LatenessStats:
    """Lateness summary of a paced run (seconds)."""

    steps: int
    factor: float
    period: float  # wall-clock period of one macro step, s
    p50: float
    p99: float
    max: float
    overruns: int
    max_behind: float  # worst time behind the wall clock at the end of a step, s
    overloaded: bool
    scheduler: str = "SCHED_OTHER"

    def summary(self) -> str:
        """A few lines for the terminal; says OVERLOAD when the run could not keep up."""
        ms = 1e3
        lines = [
            f"real time   factor {self.factor:g}, {self.steps} steps of "
            f"{self.period * ms:.3g} ms wall, {self.scheduler}",
            f"lateness    p50 {self.p50 * ms:.3f} ms, p99 {self.p99 * ms:.3f} ms, "
            f"max {self.max * ms:.3f} ms",
            f"overruns    {self.overruns} of {self.steps} steps "
            f"({100 * self.overruns / max(self.steps, 1):.2f} %) finished after their deadline",
        ]
        if self.overloaded:
            lines.append(
                f"OVERLOAD    the machine could not keep up: up to {self.max_behind * ms:.1f} ms "
                "behind the wall clock (the run caught up by skipping the sleeps; results are "
                "exact, the timing is not real time)"
            )
        return "\n".join(lines)


class Pacer:
    """``on_step(k, t)`` callback that holds step k until its wall-clock deadline."""

    def __init__(
        self,
        step: float,
        n_steps: int,
        factor: float = 1.0,
        *,
        spin: float = DEFAULT_SPIN,
        overload_after: float = DEFAULT_OVERLOAD,
        warn: Callable[[str], None] | None = None,
        idle: Callable[[float], Any] | None = None,
        priority: bool = True,
    ) -> None:
        check_factor(factor)
        if not (math.isfinite(step) and step > 0) or n_steps < 0:
            raise RealtimeError(f"pacing needs a step > 0 and n_steps >= 0, got {step}, {n_steps}")
        if not (math.isfinite(spin) and spin >= 0):
            raise RealtimeError(f"spin must be >= 0 s, got {spin}")
        self.factor = float(factor)
        self.period = step / self.factor
        self.spin = min(spin, self.period / 3)
        self.priority = priority
        self.scheduler = "SCHED_OTHER"
        self._old_sched: tuple[int, Any] | None = None
        self.overload_after = max(overload_after, 5 * self.period)
        self.warn = warn
        self.idle = idle if idle is not None else time.sleep
        self.lateness = np.zeros(n_steps)  # s, per step
        self.slack = np.zeros(n_steps)  # s, deadline minus end of computation (< 0: overrun)
        self._t0 = math.nan
        self._n = 0
        self._last_warn = -math.inf
        self._gc = False

    def __enter__(self) -> Pacer:
        self._gc = gc.isenabled()
        gc.disable()
        if self.priority:
            self.scheduler, self._old_sched = raise_priority()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._gc:
            gc.enable()
        restore_priority(self._old_sched)
        self._old_sched = None

    def deadline(self, k: int) -> float:
        """Wall-clock deadline of step k (the clock reading at which step k+1 may start)."""
        return self._t0 + (k + 1) * self.period

    def __call__(self, k: int, t: float) -> None:
        now = _clock()
        if self._n == 0:
            self._t0 = now - self.period  # anchor: step 0 ends on its deadline
        deadline = self.deadline(k)
        slack = deadline - now
        if slack > 0:
            self._hold(deadline, slack)
            now = _clock()
        elif -slack > self.overload_after:
            self._overload(t, -slack, now)
        if k < len(self.lateness):
            self.slack[k] = slack
            self.lateness[k] = now - deadline
        self._n = max(self._n, k + 1)

    def _hold(self, deadline: float, slack: float) -> None:
        if slack > self.spin:
            self.idle(slack - self.spin)
        while _clock() < deadline:
            pass

    def _overload(self, t: float, behind: float, now: float) -> None:
        if self.warn is not None and now - self._last_warn >= 1.0:
            self._last_warn = now
            self.warn(f"real-time overload at t = {t:.3f} s: {behind * 1e3:.1f} ms behind the "
                      "wall clock")

    def stats(self) -> LatenessStats:
        """p50/p99/max lateness and overruns of the steps run so far."""
        n = self._n
        late = self.lateness[:n]
        behind = float(np.max(-self.slack[:n], initial=0.0))
        q50, q99 = (np.percentile(late, [50, 99]) if n else (math.nan, math.nan))
        return LatenessStats(
            steps=n, factor=self.factor, period=self.period, p50=float(q50), p99=float(q99),
            max=float(late.max()) if n else math.nan,
            overruns=int(np.count_nonzero(self.slack[:n] < 0)),
            max_behind=behind, overloaded=behind > self.overload_after,
            scheduler=self.scheduler)

    def series(self, start: float, step: float) -> np.ndarray:
        """Per-step series: simulated time of the deadline, lateness, slack, overrun flag."""
        n = self._n
        data = np.zeros(n, dtype=[("time", "f8"), ("lateness", "f8"), ("slack", "f8"),
                                  ("overrun", "f8")])
        data["time"] = start + step * np.arange(1, n + 1)
        data["lateness"] = self.lateness[:n]
        data["slack"] = self.slack[:n]
        data["overrun"] = self.slack[:n] < 0
        return data


def raise_priority() -> tuple[str, tuple[int, Any] | None]:
    """Ask for SCHED_FIFO for this thread; (description, what to restore or None)."""
    try:
        old = (os.sched_getscheduler(0), os.sched_getparam(0))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RT_PRIORITY))
    except (AttributeError, OSError) as exc:
        reason = getattr(exc, "strerror", None) or "not supported"
        return f"SCHED_OTHER (SCHED_FIFO refused: {reason})", None
    return f"SCHED_FIFO {RT_PRIORITY}", old


def restore_priority(old: tuple[int, Any] | None) -> None:
    """Undo :func:`raise_priority` (None: nothing to undo)."""
    if old is not None:
        os.sched_setscheduler(0, *old)


#: Pacing faster than this many times real time is no pacing: every step would be late.
MAX_FACTOR = 1000.0


def check_factor(factor: float) -> float:
    """A real-time factor must be in (0, MAX_FACTOR] (1.0 real time, 0.5 half speed)."""
    if not (isinstance(factor, int | float) and math.isfinite(factor) and
            0 < factor <= MAX_FACTOR):
        raise FactorError(f"--realtime: factor must be a number > 0 and at most "
                          f"{MAX_FACTOR:g} (1.0 is real time), got {factor!r}")
    return float(factor)


def run_paced(scenario: Scenario, design: ObserverDesign, fmus: dict[str, Path],
              algorithm: str, factor: float, warn: Callable[[str], None] | None = None,
              spin: float = DEFAULT_SPIN) -> tuple[ExperimentResult, Pacer]:
    """Run a scenario's 4-FMU system paced to the wall clock; (ExperimentResult, pacer).

    On a failure the partial result rides on the master's CosimError as usual.
    """
    from cosim.experiments.experiment import scenario_system, score
    from cosim.master import CoSimulation

    system = scenario_system(scenario, design, fmus, algorithm)
    pacer = Pacer(system.step, system.n_steps, factor, spin=spin, warn=warn)
    with CoSimulation(system, algorithm) as cosim, pacer:
        result = cosim.run(on_step=pacer)
    return score(scenario, design, result), pacer

