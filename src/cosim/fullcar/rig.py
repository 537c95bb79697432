"""The rig-like cars (``cosim fullcar --rig``): the robustness report of the four corners.

Each shipped ``car_rig_*`` scenario is a car that is not the observers' model: Spencer's
hysteretic dampers whose field lags, Table 1 10-30 % off at every corner, corner loads and
inertias off, tyre lift-off, a sensor chain on each of the eight accelerometers, and the
observers sampling every 5 ms. One co-simulation per case runs every estimator on the same
samples:

- ``per-corner``: four HinfObserver instances, each the default design of its corner;
- ``full-vehicle``: the FullVehicleObserver, the default design with the production sensors
  (four body and four wheel accelerometers);
- ``full-vehicle + deflection``: the same design method with four deflection sensors too
  (ideal sensors: the plant's deflections), which give the warp motion;
- ``kalman``: the baseline a user would pick instead, a steady-state Kalman filter on the
  car's coupled model (19 states, 8 accelerometers) with the robustness suite's tuned
  intensities of its quarter-car Kalman filter (:data:`KALMAN_ROAD`,
  :data:`KALMAN_MODEL_ERROR`), run by the same FMU.

ESR (eq 20) and NRMSE (eq 21) per corner over the samples at t >= metric_start; a corner on a
level road (one-sided events) is reported but has no quarter car.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO

from cosim.data.output import atomic_write, write_text
from cosim.design.cache import car_observer_design
from cosim.design.car_model import CarSensors, car_observer_model
from cosim.design.car_record import fmu_parameters
from cosim.experiments.experiment import ensure_fmus
from cosim.experiments.scenario import SCENARIO_DIR
from cosim.fullcar.experiment import level, run_car, scenario_car_design
from cosim.fullcar.modes import ModeRow, format_modes, write_modes
from cosim.fullcar.scenario import CarScenario, load_car_scenario
from cosim.vehicle.car import CORNERS

#: The shipped rig-like cars, in the report's order.
RIG_CARS = ("car_rig_rough", "car_rig_bumps", "car_rig_potholes")
#: The ESR every corner should reach with the full-vehicle observer on a rig-like car.
TARGET_ESR = 0.15
#: The Kalman baseline's intensities: the robustness suite's tuned ones of its quarter-car
#: Kalman filter (models/robustness/suite.toml, estimator "kalman": road m2/s, model error
#: N2/s), frozen; the tests check they are the suite's.
KALMAN_ROAD = 2e-5
KALMAN_MODEL_ERROR = 300.0
#: The estimators, in the report's order, and what each is.
ESTIMATORS = {
    "per-corner": "four QoV observers, each its corner's default design",
    "full-vehicle": "FullVehicleObserver, default design, 8 accelerometers",
    "full-vehicle + deflection": "FullVehicleObserver with 4 deflection sensors (ideal)",
    "kalman": "Kalman filter on the car's model, 8 accelerometers (the suite's tuning)",
}
DEFLECTION, KALMAN = "car_deflection", "car_kalman"


@dataclass(frozen=True)
class RigRun:
    """One rig-like car: each estimator's ESR and NRMSE per corner."""

    scenario: CarScenario
    esr: dict[str, dict[str, float]]  # estimator -> corner -> ESR
    nrmse: dict[str, dict[str, float]]
    level: tuple[str, ...]  # corners on a level road
    wall: float  # s, the co-simulation's wall time
    #: estimator -> its error and true force by mode (:func:`cosim.fullcar.modes.modal_split`)
    modes: dict[str, dict[str, tuple[float, float]]] = field(default_factory=dict)


def rig_paths() -> list[Path]:
    return [SCENARIO_DIR / f"{name}.toml" for name in RIG_CARS]


def kalman_parameters(scenario: CarScenario) -> dict[str, float | int]:
    """The Kalman baseline's FullVehicleObserver parameters for a scenario."""
    from cosim.design.car import kalman_gain  # scipy.linalg: only when a baseline runs

    s = replace(scenario.base.design, road_weight=KALMAN_ROAD,
                model_error_weight=KALMAN_MODEL_ERROR, damper_lag="force", filter_cutoff=0.0,
                bias_states=False)
    se = CarSensors()
    v = scenario.observer_vehicle
    return fmu_parameters(v, s, se, kalman_gain(car_observer_model(v, s.structure, se), s))


def run_rig_car(scenario: CarScenario, fmus: dict[str, Path] | None = None) -> RigRun:
    """Every estimator on one rig-like car, in one co-simulation."""
    paths = fmus if fmus is not None else ensure_fmus()
    deflection = car_observer_design(scenario.observer_vehicle, scenario.base.design,
                                     CarSensors(deflection=True))
    r = run_car(scenario, fmus=paths, progress=False, car_design=scenario_car_design(scenario),
                extra={DEFLECTION: deflection.fmu_parameters(),
                       KALMAN: kalman_parameters(scenario)})
    esr = {"per-corner": r.esr, "full-vehicle": r.car_esr,
           "full-vehicle + deflection": r.extra_esr[DEFLECTION], "kalman": r.extra_esr[KALMAN]}
    nrmse = {"per-corner": r.nrmse, "full-vehicle": r.car_nrmse,
             "full-vehicle + deflection": r.extra_nrmse[DEFLECTION],
             "kalman": r.extra_nrmse[KALMAN]}
    flat = tuple(c for c, corner in zip(CORNERS, scenario.corners, strict=True)
                 if level(corner))
    named = {DEFLECTION: "full-vehicle + deflection", KALMAN: "kalman"}
    modes = {named.get(k, k): v for k, v in r.modes.items()}
    return RigRun(scenario=scenario, esr=esr, nrmse=nrmse, level=flat,
                  wall=r.result.wall_time, modes={n: modes[n] for n in ESTIMATORS})


def run_rig(names: Iterable[str | Path] | None = None, fmus: dict[str, Path] | None = None,
            progress: Callable[[str], None] | None = None) -> list[RigRun]:
    """Every rig-like car given (default: the shipped ``car_rig_*``), each file checked
    before any run."""
    loaded = [load_car_scenario(n) for n in (names if names is not None else rig_paths())]
    paths = fmus if fmus is not None else ensure_fmus()
    out = []
    for sc in loaded:
        if progress is not None:
            progress(sc.name)
        out.append(run_rig_car(sc, paths))
    return out


def targets(runs: Sequence[RigRun]) -> dict[str, tuple[int, int]]:
    """(met, of) per target: the full-vehicle observer's ESR <= TARGET_ESR at every corner,
    at the corners that meet the road's events (not on a level road), and its ESR <= the
    Kalman baseline's."""
    every = [r.esr["full-vehicle"][c] for r in runs for c in CORNERS]
    moving = [r.esr["full-vehicle"][c] for r in runs for c in CORNERS if c not in r.level]
    beats = [r.esr["full-vehicle"][c] <= r.esr["kalman"][c] for r in runs for c in CORNERS]
    return {"esr": (sum(e <= TARGET_ESR for e in every), len(every)),
            "esr_moving": (sum(e <= TARGET_ESR for e in moving), len(moving)),
            "kalman": (sum(beats), len(beats))}


def _cell(x: float, best: bool) -> str:
    if math.isnan(x):
        return "—"
    text = f"{x:.4f}" if x < 10 else f"{x:.1f}"
    return f"**{text}**" if best else text


def format_rig(runs: Sequence[RigRun]) -> str:
    """The Markdown report: ESR per case, corner and estimator (bold: the row's lowest),
    NRMSE of the full-vehicle observer, and the targets' tally."""
    names = list(ESTIMATORS)
    lines = ["| case | corner | " + " | ".join(f"ESR {n}" for n in names)
             + " | NRMSE full-vehicle |", "|---|---|" + "---|" * (len(names) + 1)]
    for r in runs:
        for c in CORNERS:
            row = [r.esr[n][c] for n in names]
            low = min(row)
            where = f"{c} (level road)" if c in r.level else c
            lines.append(f"| {r.scenario.name} | {where} | "
                         + " | ".join(_cell(x, x == low) for x in row)
                         + f" | {100 * r.nrmse['full-vehicle'][c]:.2f} % |")
    t = targets(runs)
    lines += ["", "Estimators: " + "; ".join(f"{n}: {d}" for n, d in ESTIMATORS.items()) + ".",
              "", f"Targets: full-vehicle ESR <= {TARGET_ESR:g} at every corner: "
              f"{t['esr'][0]} of {t['esr'][1]} (at the corners the events reach: "
              f"{t['esr_moving'][0]} of {t['esr_moving'][1]}); full-vehicle ESR <= the Kalman "
              f"baseline's: {t['kalman'][0]} of {t['kalman'][1]}.", "",
              "ESR (eq 20) and NRMSE (eq 21) over the samples at t >= the scenario's "
              "metric_start.", "",
              "The error by mode (the warp loads no body motion):", "",
              format_modes(mode_rows(runs))]
    return "\n".join(lines)


def mode_rows(runs: Sequence[RigRun]) -> list[ModeRow]:
    """Each case's estimators' modal splits, in the report's order."""
    return [(r.scenario.name, n, r.modes[n]) for r in runs for n in ESTIMATORS]


CSV_COLUMNS = ("case", "corner", "level_road", "estimator", "esr", "nrmse")


def write_rig(runs: Sequence[RigRun], out_dir: str | Path) -> tuple[Path, Path, Path]:
    """Write fullcar_rig.md, fullcar_rig.csv and fullcar_rig_modes.csv (the error by mode)
    in ``out_dir``, each atomically."""
    out = Path(out_dir)

    def table(fh: IO[str]) -> None:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for r in runs:
            for c in CORNERS:
                for n in ESTIMATORS:
                    w.writerow([r.scenario.name, c, int(c in r.level), n, r.esr[n][c],
                                r.nrmse[n][c]])

    md = write_text(out / "fullcar_rig.md", format_rig(runs) + "\n", what="rig-like car report")
    path = atomic_write(out / "fullcar_rig.csv", table, what="rig-like car table")
    modes = write_modes(mode_rows(runs), out / "fullcar_rig_modes.csv",
                        what="rig-like car modal table")
    return md, path, modes
