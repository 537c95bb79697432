"""Real-time pacing: the schedule on a fake clock (exact, no timing asserted), and the CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import cosim.experiments.experiment
import cosim.hil.realtime as rt
from cosim.cli import main
from cosim.errors import EXIT_USAGE
from cosim.experiments.scenario import SCENARIO_DIR
from cosim.hil.realtime import Pacer, RealtimeError, check_factor
from cosim.master.results import read_csv


class FakeClock:
    """A clock that advances 1 us per reading; ``idle`` sleeps with a chosen overshoot."""

    def __init__(self) -> None:
        self.now = 100.0
        self.overshoot = 0.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        self.now += 1e-6
        return self.now

    def idle(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds + self.overshoot


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> FakeClock:
    fake = FakeClock()
    monkeypatch.setattr(rt, "_clock", fake)
    return fake


def _pace(pacer: Pacer, clock: FakeClock, n: int, compute: float) -> None:
    for k in range(n):
        clock.now += compute  # the macro step's computation
        pacer(k, (k + 1) * 1e-3)


def test_sleeps_most_and_spins_the_rest(clock: FakeClock) -> None:
    pacer = Pacer(1e-3, 100, 1.0, spin=2e-4, idle=clock.idle, priority=False)
    _pace(pacer, clock, 100, compute=5e-5)
    stats = pacer.stats()
    assert stats.steps == 100 and stats.overruns == 0 and not stats.overloaded
    # every step after the anchor sleeps its slack minus the spin window
    assert len(clock.sleeps) == 99
    assert np.allclose(clock.sleeps, 1e-3 - 5e-5 - 2e-4, atol=1e-5)
    assert 0 <= stats.max < 1e-5  # the spin ends within a clock reading of the deadline


def test_half_speed_doubles_the_period(clock: FakeClock) -> None:
    pacer = Pacer(1e-3, 10, 0.5, spin=0.0, idle=clock.idle, priority=False)
    t0 = clock.now
    _pace(pacer, clock, 10, compute=0.0)
    assert pacer.period == pytest.approx(2e-3)
    assert clock.now - t0 == pytest.approx(9 * 2e-3, abs=1e-4)  # anchored at the first step


def test_late_wakeups_are_lateness_not_drift(clock: FakeClock) -> None:
    clock.overshoot = 3e-4  # every sleep wakes 0.3 ms late
    pacer = Pacer(1e-3, 50, 1.0, spin=0.0, idle=clock.idle, priority=False)
    t0 = clock.now
    _pace(pacer, clock, 50, compute=1e-4)
    stats = pacer.stats()
    assert stats.p50 == pytest.approx(3e-4, abs=1e-5)
    assert stats.overruns == 0
    # absolute deadlines: 49 periods after the anchor, plus one overshoot, never 49 of them
    assert clock.now - t0 == pytest.approx(49e-3 + 3e-4 + 1e-4, abs=1e-4)


def test_overload_is_reported_and_caught_up(clock: FakeClock) -> None:
    warnings: list[str] = []
    pacer = Pacer(1e-3, 60, 1.0, spin=0.0, idle=clock.idle, warn=warnings.append,
                  priority=False)
    for k in range(60):
        clock.now += 3e-3 if 10 <= k < 20 else 1e-4  # ten steps three times too slow
        pacer(k, (k + 1) * 1e-3)
    stats = pacer.stats()
    assert stats.overloaded and stats.overruns >= 10
    assert stats.max_behind == pytest.approx(20e-3, abs=2e-4)
    assert len(warnings) == 1 and "overload" in warnings[0] and "behind" in warnings[0]
    assert "OVERLOAD" in stats.summary()
    assert pacer.lateness[-1] < 1e-5  # caught up: back on schedule at the end
    series = pacer.series(0.0, 1e-3)
    assert series["overrun"].sum() == stats.overruns and len(series) == 60


def test_spin_is_capped_and_settings_are_checked() -> None:
    assert Pacer(1e-4, 1, 1.0, spin=1e-3, priority=False).spin == pytest.approx(1e-4 / 3)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(RealtimeError, match="factor must be a number > 0"):
            check_factor(bad)
    with pytest.raises(RealtimeError):
        Pacer(0.0, 10)


def test_priority_is_restored() -> None:
    import os

    before = os.sched_getscheduler(0)
    with Pacer(1e-3, 1, 1.0) as pacer:
        assert pacer.scheduler.startswith("SCHED_")
    assert os.sched_getscheduler(0) == before


def test_cli_realtime_run_writes_lateness(tmp_path: Path, fmus: dict[str, Path],
                                          monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(cosim.experiments.experiment, "ensure_fmus", lambda *a, **k: fmus)
    short = tmp_path / "short.toml"
    short.write_text((SCENARIO_DIR / "test2.toml").read_text()
                     .replace("duration = 20.0", "duration = 1.2"))
    assert main(["run", str(short), "--realtime", "4", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for word in ("lateness", "p50", "p99", "max", "overruns", "factor 4"):
        assert word in out
    late = read_csv(tmp_path / "short_lateness.csv")
    assert len(late) == 1200 and set(late.dtype.names) == {"time", "lateness", "slack",
                                                           "overrun"}
    assert late["time"][-1] == pytest.approx(1.2)
    assert (tmp_path / "short.csv").exists()


def test_cli_rejects_a_bad_factor(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "test2", "--realtime", "0"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.startswith("cosim: error: --realtime: factor") and err.count("\n") == 1
