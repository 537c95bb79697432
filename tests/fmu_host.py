"""A small fmpy host for the FMU tests: one instantiated FMU and its value references."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


@contextmanager
def slave(fmu: Path, tmp: Path, name: str = "inst") -> Iterator[tuple[FMU2Slave, dict[str, int]]]:
    """An instantiated FMU2Slave and its {name: value reference} map, freed on exit."""
    md = read_model_description(str(fmu))
    unz = extract(str(fmu), unzipdir=str(tmp / name))
    s = FMU2Slave(guid=md.guid, unzipDirectory=unz,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate()
    try:
        yield s, {v.name: v.valueReference for v in md.modelVariables}
    finally:
        s.freeInstance()


def enter(s: FMU2Slave, vr: dict[str, int], reals: dict[str, float] | None = None,
          ints: dict[str, int] | None = None) -> None:
    """Set up at t = 0 and enter Initialization Mode, with ``reals`` and ``ints`` set in it."""
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    if reals:
        s.setReal([vr[k] for k in reals], list(reals.values()))
    if ints:
        s.setInteger([vr[k] for k in ints], list(ints.values()))


def start(s: FMU2Slave, vr: dict[str, int], reals: dict[str, float] | None = None,
          ints: dict[str, int] | None = None) -> None:
    """Set up at t = 0 and initialise, with ``reals`` and ``ints`` set in Initialization Mode."""
    enter(s, vr, reals, ints)
    s.exitInitializationMode()


def rel_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b| relative to the largest |b|."""
    scale = max(float(np.max(np.abs(b))), 1e-300)
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) / scale
