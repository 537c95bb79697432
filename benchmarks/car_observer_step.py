"""Per-sample cost of the full-vehicle observer FMU beside four quarter-car observers, from a
bare ctypes loop.

Run: PYTHONPATH=src python benchmarks/car_observer_step.py [--samples N] [--repeats N]

Contenders at each sample time (1 ms and 5 ms), each the default design of its kind with the
production layout (eight accelerometers), its parameters set before initialization and stepped
``--samples`` times by one sample with fixed inputs (duty 0.6):

- four HinfObserver instances, each its corner's default design (duty schedule, 0.5 ms
  sub-steps, offsets), one sample each: what the per-corner alternative costs;
- the FullVehicleObserver, the default car design (offsets; 27 states, 9 measurements);
- the FullVehicleObserver with the rig structure (field lag, 200 Hz filters, offsets: 43
  states), the largest it carries.

The cases run round robin, one loop each per round, and the median of ``--repeats`` loops is
reported, in us per sample, with the ratio to the four quarter-car observers measured in the
same run and the fraction of the sample period (real time at 1 kHz needs < 100 %).
"""

from __future__ import annotations

import statistics
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, __file__.rsplit("/", 1)[0])

from _common import RawInstance, header, median_time, print_per_sample, sample_loop_args
from cosim.design.cache import car_observer_design, design_for
from cosim.design.parameter_file import load_parameter_file
from cosim.experiments.experiment import ensure_fmus
from cosim.vehicle.car import CORNERS
from cosim.vehicle.carfile import load_car
from observer_step import QOV_INPUTS

#: The full-vehicle observer's inputs, fixed over the loop (the quarter car's at each corner).
CAR_INPUTS = {**{f"acc_s_{c}": 0.3 for c in CORNERS}, **{f"acc_us_{c}": -2.0 for c in CORNERS},
              **{f"u_{c}": 0.6 for c in CORNERS}}


def main() -> int:
    args = sample_loop_args(__doc__.splitlines()[0])
    pf = load_parameter_file()
    car = load_car()
    fmus = ensure_fmus()
    print(header("cosim full-vehicle observer benchmark: one sample of the observers of a car"))
    print(f"# {args.samples} samples per loop, median of {args.repeats} loops")
    print(f"{'sample time':<12} {'contender':<58} {'us/sample':>10} {'x 4 QoV':>8} "
          f"{'% of period':>12}")
    with tempfile.TemporaryDirectory() as tmp:
        for ts in (0.001, 0.005):
            s = pf.design.for_step(ts)
            qov = [RawInstance(fmus["observer"], Path(tmp) / f"q{ts}{k}",
                               {**d.params.model_values(), **d.fmu_parameters(), "input_hold": 1},
                               QOV_INPUTS)
                   for k, d in enumerate(design_for(car.corner_params(c), s, ts)
                                         for c in range(4))]
            rig = replace(s, damper_lag="field", filter_cutoff=200.0)
            cars = [(label, RawInstance(fmus["carobserver"], Path(tmp) / f"c{ts}{k}",
                                        {**car_observer_design(car, st).fmu_parameters(),
                                         "input_hold": 1}, CAR_INPUTS))
                    for k, (label, st) in enumerate((
                        ("FullVehicleObserver, default (27 states)", s),
                        ("FullVehicleObserver, rig structure (43 states)", rig)))]
            label4 = "four HinfObserver, each its corner's default design"
            times: dict[str, list[float]] = {label4: [], **{label: [] for label, _ in cars}}
            try:
                for _ in range(args.repeats):
                    for o in qov:
                        o.rewind()
                    loops = [o.loop(args.samples, ts) for o in qov]

                    def four(loops=loops) -> None:
                        for run in loops:
                            run()

                    times[label4].append(median_time(four, 1)[0] / args.samples)
                    for label, o in cars:
                        times[label].append(o.per_step(args.samples, ts))
            finally:
                for o in qov + [o for _, o in cars]:
                    o.close()
            med = {label: statistics.median(v) for label, v in times.items()}
            print_per_sample(med, label4, ts, 58)
    return 0


if __name__ == "__main__":
    sys.exit(main())
