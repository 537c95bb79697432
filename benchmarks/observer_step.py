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

import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, __file__.rsplit("/", 1)[0])


from _common import RawInstance, header, print_per_sample, sample_loop_args
from cosim.design.cache import design_for
from cosim.design.parameter_file import load_parameter_file
from cosim.design.settings import settings_from
from cosim.experiments.experiment import ensure_fmus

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
def main() -> int:
    args = sample_loop_args(__doc__.splitlines()[0])
    pf = load_parameter_file()
    fmus = ensure_fmus()
    print(header("cosim observer benchmark: one sample of the HinfObserver FMU"))
    print(f"# {args.samples} samples per loop, median of {args.repeats} loops, rig structure "
          "(field lag, 200 Hz filter, offsets)")
    print(f"{'sample time':<12} {'contender':<50} {'us/sample':>10} {'x held':>8} "
          f"{'% of period':>12}")
    with tempfile.TemporaryDirectory() as tmp:
        for ts in (0.001, 0.005):
            obs = []
            for k, (label, extra) in enumerate(CONTENDERS):
                s = settings_from({**RIG, **extra}, base=pf.design)
                d = design_for(pf.params, s, ts)
                params = {**d.params.model_values(), **d.fmu_parameters(), "input_hold": 1}
                obs.append((label, RawInstance(fmus["observer"], Path(tmp) / f"o{ts}{k}",
                                               params, QOV_INPUTS)))
            times: dict[str, list[float]] = {label: [] for label, _ in obs}
            try:
                for _ in range(args.repeats):
                    for label, o in obs:
                        times[label].append(o.per_step(args.samples, ts))
            finally:
                for _, o in obs:
                    o.close()
            med = {label: statistics.median(v) for label, v in times.items()}
            print_per_sample(med, CONTENDERS[0][0], ts, 50)
    return 0


if __name__ == "__main__":
    sys.exit(main())
