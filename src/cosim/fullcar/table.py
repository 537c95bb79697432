"""The four-corner table: ESR and NRMSE of each corner's QoV observer on the car and on the
corner's matching quarter car, and of the full-vehicle observer on the car, per scenario, and
the body's motion; its Markdown and CSV forms and the force figure of a car run."""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np

from cosim.data.output import atomic_write, write_text
from cosim.design import ObserverDesign
from cosim.experiments.experiment import ensure_fmus
from cosim.fullcar.experiment import (
    CarResult,
    body_motion,
    car_force_hat,
    force,
    force_hat,
    run_car,
    run_quarter_cars,
)
from cosim.fullcar.modes import ModeRow, format_modes, write_modes
from cosim.fullcar.scenario import CarScenario, load_car_scenario, shipped_car_scenarios
from cosim.vehicle.car import CORNERS

if TYPE_CHECKING:
    from matplotlib.figure import Figure


@dataclass(frozen=True)
class CornerRow:
    """One corner of one scenario: the QoV observer on the car and on its quarter car."""

    scenario: str
    description: str
    corner: str
    esr_car: float
    nrmse_car: float
    esr_quarter: float  # nan: the corner's wheel rolls on a level road
    nrmse_quarter: float
    esr_full: float = math.nan  # the full-vehicle observer on the car (nan: not run)
    nrmse_full: float = math.nan

    @property
    def ratio(self) -> float:
        """ESR on the car over ESR on the quarter car (nan on a level road)."""
        return self.esr_car / self.esr_quarter if self.esr_quarter > 0 else math.nan

    @property
    def ratio_full(self) -> float:
        """The full-vehicle observer's ESR over the quarter car's (nan on a level road)."""
        return self.esr_full / self.esr_quarter if self.esr_quarter > 0 else math.nan


@dataclass(frozen=True)
class ScenarioRun:
    """A scenario's car run, its corner rows and the body's RMS motion over the window."""

    scenario: CarScenario
    car: CarResult
    rows: tuple[CornerRow, ...]
    body: dict[str, float]  # RMS z_b (m), theta and phi (rad)


def run_scenario(scenario: CarScenario, fmus: dict[str, Path] | None = None,
                 algorithm: str = "gauss-seidel",
                 designs: Mapping[str, ObserverDesign] | None = None) -> ScenarioRun:
    """The car with its four QoV observers (each corner's own design unless ``designs``),
    and each corner's matching quarter car with the same observer."""
    paths = fmus if fmus is not None else ensure_fmus()
    car = run_car(scenario, designs=designs, fmus=paths, algorithm=algorithm,
                  progress=False)
    quarters = run_quarter_cars(scenario, car.designs, paths, algorithm)
    rows = []
    for c in CORNERS:
        q = quarters[c]
        rows.append(CornerRow(
            scenario=scenario.name, description=scenario.description, corner=c,
            esr_car=car.esr[c], nrmse_car=car.nrmse[c],
            esr_quarter=q.esr if q is not None else math.nan,
            nrmse_quarter=q.nrmse if q is not None else math.nan,
            esr_full=car.car_esr.get(c, math.nan), nrmse_full=car.car_nrmse.get(c, math.nan)))
    return ScenarioRun(scenario=scenario, car=car, rows=tuple(rows),
                       body=body_motion(car.result, scenario.metric_start))


def run_table(scenarios: Iterable[str | Path] | None = None, *,
              algorithm: str = "gauss-seidel",
              progress: Callable[[str], None] | None = None,
              fmus: dict[str, Path] | None = None) -> list[ScenarioRun]:
    """Every given four-corner scenario (default: the shipped ``car_*``), in order, with
    ``fmus`` as they are (default: the cached default build)."""
    names = list(scenarios) if scenarios is not None else shipped_car_scenarios()
    loaded = [load_car_scenario(n) for n in names]  # every file checked before any run
    fmus = fmus if fmus is not None else ensure_fmus()
    out = []
    for sc in loaded:
        if progress is not None:
            progress(sc.name)
        out.append(run_scenario(sc, fmus, algorithm))
    return out


#: The full-vehicle observer's targets on the nominal cars: on these scenarios every corner's
#: ESR at most TARGET_ESR and at most TARGET_RATIO times its quarter car's, and on a one-sided
#: event the level side's NRMSE at most TARGET_LEVEL_NRMSE (chosen: the coupled design should
#: cost little beyond the quarter car, and read the corner an event does not reach).
TARGET_SCENARIOS = ("car_rough", "car_rough_random", "car_pitch")
TARGET_ESR = 0.10
TARGET_RATIO = 1.5
TARGET_LEVEL_NRMSE = 0.02


def rated_rows(runs: Sequence[ScenarioRun]) -> list[CornerRow]:
    """The corners of :data:`TARGET_SCENARIOS` among the runs, in order."""
    return [r for run in runs if run.scenario.name in TARGET_SCENARIOS for r in run.rows]


def level_rows(runs: Sequence[ScenarioRun]) -> list[CornerRow]:
    """The corners on a level road (no quarter car) among the runs, in order."""
    return [r for run in runs for r in run.rows if math.isnan(r.esr_quarter)]


def rated_met(r: CornerRow) -> bool:
    """A rated corner within TARGET_ESR and TARGET_RATIO of its quarter car."""
    return r.esr_full <= TARGET_ESR and r.ratio_full <= TARGET_RATIO


def level_met(r: CornerRow) -> bool:
    """A level-side corner within TARGET_LEVEL_NRMSE."""
    return r.nrmse_full <= TARGET_LEVEL_NRMSE


def targets(runs: Sequence[ScenarioRun]) -> dict[str, tuple[int, int]]:
    """(met, of) per target, over the runs of the scenarios they concern: ``ratio``, the
    :func:`rated_rows` that are :func:`rated_met`; ``level``, the :func:`level_rows` that are
    :func:`level_met`."""
    rated, level = rated_rows(runs), level_rows(runs)
    return {"ratio": (sum(map(rated_met, rated)), len(rated)),
            "level": (sum(map(level_met, level)), len(level))}


def format_targets(runs: Sequence[ScenarioRun]) -> str:
    """The targets' tally in one line."""
    t = targets(runs)

    def tally(key: str, what: str) -> str:
        met, of = t[key]
        return f"{met} of {of}{what}" if of else "none in these scenarios"

    return (f"Targets: full-vehicle ESR <= {TARGET_ESR:g} and <= {TARGET_RATIO:g}x the quarter "
            f"car on {', '.join(TARGET_SCENARIOS)}: {tally('ratio', ' corners')}; level-side "
            f"NRMSE <= {100 * TARGET_LEVEL_NRMSE:g} % on one-sided events: "
            f"{tally('level', '')}.")


def _num(x: float, fmt: str = ".4f") -> str:
    return "—" if math.isnan(x) else format(x, fmt)


def _pct(x: float) -> str:
    return "—" if math.isnan(x) else f"{100 * x:.2f} %"


def _ratio(x: float) -> str:
    return "—" if math.isnan(x) else (f"{x:.2f}×" if x < 10 else f"{x:.1f}×")


def format_table(runs: Sequence[ScenarioRun]) -> str:
    """The Markdown tables: per corner (the QoV observer on its quarter car and on the car,
    the full-vehicle observer on the car), and the body's motion per scenario."""
    lines = [
        "| scenario | corner | ESR quarter car | ESR per-corner on car | ratio "
        "| ESR full-vehicle on car | ratio | NRMSE quarter car | NRMSE per-corner "
        "| NRMSE full-vehicle |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run in runs:
        for r in run.rows:
            lines.append(f"| {r.scenario} | {r.corner} | {_num(r.esr_quarter)} | "
                         f"{_num(r.esr_car)} | {_ratio(r.ratio)} | {_num(r.esr_full)} | "
                         f"{_ratio(r.ratio_full)} | {_pct(r.nrmse_quarter)} | "
                         f"{_pct(r.nrmse_car)} | {_pct(r.nrmse_full)} |")
    lines += ["", format_targets(runs)]
    lines += ["", "| scenario | what | RMS heave [mm] | RMS pitch [mrad] | RMS roll [mrad] |",
              "|---|---|---|---|---|"]
    for run in runs:
        b = run.body
        lines.append(f"| {run.scenario.name} | {run.scenario.description} | "
                     f"{1e3 * b['z_b']:.3f} | {1e3 * b['theta']:.3f} | {1e3 * b['phi']:.3f} |")
    lines += ["", "The error by mode (t >= metric_start; the warp loads no body motion):", "",
              format_modes(mode_rows(runs))]
    return "\n".join(lines)


def mode_rows(runs: Sequence[ScenarioRun]) -> list[ModeRow]:
    """Each scenario's estimators' modal splits (those that estimate all four corners)."""
    return [(run.scenario.name, name, split) for run in runs
            for name, split in run.car.modes.items()]


CSV_COLUMNS = ("scenario", "corner", "esr_quarter_car", "esr_car", "esr_ratio",
               "nrmse_quarter_car", "nrmse_car", "esr_full_vehicle", "esr_full_ratio",
               "nrmse_full_vehicle", "rms_heave_m", "rms_pitch_rad", "rms_roll_rad")


def write_table(runs: Sequence[ScenarioRun], out_dir: str | Path) -> tuple[Path, Path, Path]:
    """Write fullcar.md, fullcar.csv (one row per scenario and corner) and
    fullcar_modes.csv (the error by mode) in ``out_dir``, each atomically (a temporary file
    renamed when complete)."""
    out = Path(out_dir)

    def table(fh: IO[str]) -> None:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for run in runs:
            for r in run.rows:
                w.writerow([r.scenario, r.corner, r.esr_quarter, r.esr_car, r.ratio,
                            r.nrmse_quarter, r.nrmse_car, r.esr_full, r.ratio_full,
                            r.nrmse_full, run.body["z_b"], run.body["theta"],
                            run.body["phi"]])

    md = write_text(out / "fullcar.md", format_table(runs) + "\n", what="four-corner table")
    csv_path = atomic_write(out / "fullcar.csv", table, what="four-corner table")
    modes = write_modes(mode_rows(runs), out / "fullcar_modes.csv",
                        what="four-corner modal table")
    return md, csv_path, modes


def force_figure(run: CarResult) -> Figure:
    """True and estimated damper force of each observed corner, 2 x 2 (fl fr / rl rr)."""
    from matplotlib.figure import Figure

    data, sc = run.result.data, run.scenario
    t = data["time"]
    fig = Figure(figsize=(11, 6), layout="constrained")
    axes = np.asarray(fig.subplots(2, 2, sharex=True)).ravel()
    by_corner = {c: inst for inst, c in run.observers.items()}
    for ax, c in zip(axes, CORNERS, strict=True):
        ax.plot(t, data[force(c)], lw=0.9, color="k", label="$F_D$ (car)")
        title = [c]
        if c in by_corner:
            ax.plot(t, data[force_hat(by_corner[c])], lw=0.8, color="tab:red", alpha=0.85,
                    label=r"$\hat F_D$ (QoV observer)")
            title.append(f"QoV ESR {run.esr[c]:.4f}")
        if c in run.car_esr:
            ax.plot(t, data[car_force_hat(c)], lw=0.8, color="tab:blue", alpha=0.85,
                    label=r"$\hat F_D$ (full-vehicle observer)")
            title.append(f"full-vehicle ESR {run.car_esr[c]:.4f}")
        ax.set_title(", ".join(title), fontsize=9)
        ax.axvspan(t[0], sc.metric_start, color="0.9")
        ax.grid(alpha=0.3)
        ax.set_ylabel("damper force [N]")
        ax.legend(loc="upper right", fontsize=7)
    for ax in axes[2:]:
        ax.set_xlabel("time [s]")
    fig.suptitle(f"{sc.name}: {sc.description}", fontsize=10)
    return fig
