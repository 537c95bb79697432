"""Shared helpers of the benchmarks: machine header, medians, a raw FMU instance, the sample
loops' command line and the per-sample rows."""

from __future__ import annotations

import argparse
import ctypes
import os
import platform
import statistics
import time
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

#: fmi2DoStep and fmi2GetReal as ctypes prototypes of plain ints and doubles.
DOSTEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                          ctypes.c_int)
GETREAL = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                           ctypes.c_void_p)


def sample_loop_args(description: str) -> argparse.Namespace:
    """The command line of a benchmark that times loops of observer samples: --samples per
    timed loop and --repeats, the timed loops per case (their median is reported)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--samples", type=int, default=4000, help="samples per timed loop")
    ap.add_argument("--repeats", type=int, default=7, help="timed loops per case (median)")
    return ap.parse_args()


def raw(proto: Any, fn: Any) -> Any:
    """``fn`` (a ctypes function) re-typed to ``proto``: plain ints, no per-call conversions."""
    return proto(ctypes.cast(fn, ctypes.c_void_p).value)


def header(title: str) -> str:
    """Machine, date and Python of this run (the machine is shared: compare ratios)."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh if "model name" in line)
    except (OSError, StopIteration):
        pass
    return (f"# {title}\n# date {datetime.now(UTC):%Y-%m-%d %H:%M UTC}  host {platform.node()}"
            f"  cpu {cpu} x{os.cpu_count()}  python {platform.python_version()}")


def median_time(fn: Callable[[], object], repeats: int) -> tuple[float, list[float]]:
    """Median wall time of ``fn`` over ``repeats`` calls, and all the times."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def step_loop(do_step: Any, comp: int, steps: int, h: float) -> Callable[[], None]:
    """A closure calling ``do_step(comp, t, h, 1)`` ``steps`` times from t = 0, at t = k h as
    cosim's master and fmpy compute it (a time accumulated by t += h, as OMSimulator does,
    drifts off the ISO road's grid, where the road sums by Horner)."""

    def run() -> None:
        for k in range(steps):
            do_step(comp, k * h, h, 1)

    return run


class RawInstance:
    """One instantiated FMI 2.0 FMU, initialized with ``params`` (each set as its declared
    type) and ``inputs``, its state at t = 0 kept, and its fmi2DoStep and fmi2GetReal as bare
    ctypes functions of plain ints: what the benchmarks time."""

    def __init__(self, fmu: Path, unzip: Path, params: Mapping[str, float | int],
                 inputs: Mapping[str, float] | None = None) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), str(unzip)),
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=unzip.name)
        self.fmu.instantiate(loggingOn=False)
        var = {v.name: v for v in md.modelVariables}
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in params.items():
            v = var[name]
            if v.type == "Integer":
                self.fmu.setInteger([v.valueReference], [int(value)])
            else:
                self.fmu.setReal([v.valueReference], [float(value)])
        if inputs:
            self.fmu.setReal([var[n].valueReference for n in inputs], list(inputs.values()))
        self.fmu.exitInitializationMode()
        self.state = self.fmu.getFMUState()
        fns = self.fmu._functions
        self.comp = ctypes.cast(self.fmu.component, ctypes.c_void_p).value
        self.do_step = raw(DOSTEP, fns["fmi2DoStep"])
        self.get_real = raw(GETREAL, fns["fmi2GetReal"])

    def loop(self, steps: int, h: float) -> Callable[[], None]:
        """One timed loop: ``steps`` doSteps from t = 0 (call :meth:`rewind` before)."""
        return step_loop(self.do_step, self.comp, steps, h)

    def rewind(self) -> None:
        """Back to the state at t = 0 (outside the timed loop)."""
        self.fmu.setFMUState(self.state)

    def per_step(self, steps: int, h: float) -> float:
        """s per step of one timed loop of ``steps`` steps, from the state at t = 0."""
        self.rewind()
        return median_time(self.loop(steps, h), 1)[0] / steps

    def close(self) -> None:
        self.fmu.freeFMUState(self.state)
        self.fmu.terminate()
        self.fmu.freeInstance()
        self.fmu.freeLibrary()


def print_per_sample(med: Mapping[str, float], base: str, ts: float, width: int) -> None:
    """One row per contender: its median s per sample in us, its ratio to ``base``'s and the
    fraction of the sample period ``ts`` it takes."""
    for label, sec in med.items():
        print(f"{1e3 * ts:g} ms{'':<8} {label:<{width}} {sec * 1e6:>10.2f} "
              f"{sec / med[base]:>8.2f} {100 * sec / ts:>11.3f}%")
