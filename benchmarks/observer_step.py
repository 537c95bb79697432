"""Per-sample cost of the observer FMU: the duty schedule and the sub-stepped prediction
beside one gain with the damper's force held, from a bare ctypes loop.

Run: PYTHONPATH=src python benchmarks/observer_step.py [--samples N] [--repeats N]

Each contender is the HinfObserver FMU with a design of the rig-like structure (field lag,
200 Hz filter, offsets) at a sample time, its parameters set before initialization, stepped
``--samples`` times by one sample with fixed inputs (duty 0.6, between two schedule points;
the ISO road's samples would change nothing of the arithmetic). The cases run round robin, one
loop each per round, and the median of ``--repeats`` loops is reported, in us per sample, with
the ratio to the one-gain held observer measured in the same run and to the real time a
sample leaves (its period).
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, __file__.rsplit("/", 1)[0])

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from _common import header, median_time
from cosim.design.parameter_file import load_parameter_file
from cosim.design.settings import settings_from
from cosim.experiments.experiment import design_for, ensure_fmus

RIG = {"damper_lag": "field", "filter_cutoff": 200.0}
#: (label, design settings over the parameter file's [design] and RIG)
CONTENDERS = [
    ("one gain, force held (previous default)",
     {"schedule_points": 1, "predict_substep": 0.0, "robust_duty": 0.35, "method": "hinf",
      "road_weight": 6e-4, "model_error_weight": 10.0}),
    ("one gain, 0.5 ms sub-steps", {"schedule_points": 1, "robust_duty": 0.35}),
    ("default: schedule of 5 duties, 0.5 ms sub-steps", {}),
]
#: The quarter car's inputs, fixed over the loop.
QOV_INPUTS = {"acc_s": 0.3, "acc_us": -2.0, "u": 0.6}
_DOSTEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                           ctypes.c_int)


class Observer:
    """One initialized observer instance with a design's parameters and a raw fmi2DoStep."""

    def __init__(self, fmu: Path, unzip: Path, params: dict[str, float | int],
                 inputs: dict[str, float] | None = None) -> None:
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
        given = inputs if inputs is not None else QOV_INPUTS
        self.fmu.setReal([var[n].valueReference for n in given], list(given.values()))
        self.fmu.exitInitializationMode()
        self.state = self.fmu.getFMUState()
        self.comp = ctypes.cast(self.fmu.component, ctypes.c_void_p).value
        self.do_step = _DOSTEP(ctypes.cast(self.fmu._functions["fmi2DoStep"],
                                           ctypes.c_void_p).value)

    def loop(self, n: int, h: float):
        do_step, comp = self.do_step, self.comp

        def run() -> None:
            t = 0.0
            for _ in range(n):
                do_step(comp, t, h, 1)
                t += h

        return run

    def per_sample(self, n: int, h: float) -> float:
        """s per sample of one timed loop of ``n`` samples, from the initialized state."""
        self.fmu.setFMUState(self.state)
        return median_time(self.loop(n, h), 1)[0] / n

    def close(self) -> None:
        self.fmu.freeFMUState(self.state)
        self.fmu.terminate()
        self.fmu.freeInstance()
        self.fmu.freeLibrary()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=4000, help="samples per timed loop")
    ap.add_argument("--repeats", type=int, default=7, help="timed loops per case (median)")
    args = ap.parse_args()
    pf = load_parameter_file()
    fmus = ensure_fmus()
    print(header("cosim observer benchmark: one sample of the HinfObserver FMU"))
    print(f"# {args.samples} samples per loop, median of {args.repeats} loops, rig structure "
          "(field lag, 200 Hz filter, offsets)")
    print(f"{'sample time':<12} {'contender':<50} {'us/sample':>10} {'x held':>7} "
          f"{'% of period':>12}")
    with tempfile.TemporaryDirectory() as tmp:
        for ts in (0.001, 0.005):
            obs = []
            for k, (label, extra) in enumerate(CONTENDERS):
                s = settings_from({**RIG, **extra}, base=pf.design)
                d = design_for(pf.params, s, ts)
                params = {**d.params.model_values(), **d.fmu_parameters(), "input_hold": 1}
                obs.append((label, Observer(fmus["observer"], Path(tmp) / f"o{ts}{k}",
                                            params)))
            times: dict[str, list[float]] = {label: [] for label, _ in obs}
            try:
                for _ in range(args.repeats):
                    for label, o in obs:
                        times[label].append(o.per_sample(args.samples, ts))
            finally:
                for _, o in obs:
                    o.close()
            med = {label: statistics.median(v) for label, v in times.items()}
            held = med[CONTENDERS[0][0]]
            for label, sec in med.items():
                print(f"{1e3 * ts:g} ms{'':<8} {label:<50} {sec * 1e6:>10.2f} "
                      f"{sec / held:>7.2f} {100 * sec / ts:>11.3f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
