"""Recordings for identification made by the package's own plant (the shipped example, tests).

:func:`rig_recording` runs a scenario's road, PWM and QoVPlant FMUs, as the rig's actuator,
amplifier and car would, with a damper of given parameters, and returns what the rig's
sensors see: the accelerations (with the plant's sensor noise unless noise-free), the duty,
the road displacement under the wheel (the actuator's position), and optionally a load cell's
force and an LVDT's deflection with seeded white noise. :func:`make_identification_recording`
writes the shipped ``identify_example.csv`` from the independent plant instead
(:mod:`cosim.identify.independent`).
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from cosim.data import recording_dir
from cosim.data.output import atomic_write
from cosim.identify.fit import FIELDS

#: The shipped example recording of ``cosim identify`` (in a checkout,
#: ``models/identify_example.csv``).
EXAMPLE = recording_dir() / "identify_example.csv"
#: The example's damper: the tanh of eqs (2)-(6) with values that differ from Table 1
#: (chosen; Table 1: f_c 42 N, a_vel 21 s/m, a_disp 13 1/m, tau 50 ms, k_0 186 N/m,
#: c_0 23 N.s/m).
EXAMPLE_DAMPER = {"f_c": 35.0, "a_vel": 26.0, "a_disp": 9.0, "tau": 0.035, "k_0": 230.0,
                  "c_0": 19.0}
#: Noise std of the example's load cell (N) and LVDT (m), chosen: 0.2 N is 0.7 % of the
#: SOBEN damper's +-30 N range; 10 um is a good LVDT's.
LOAD_CELL_NOISE = 0.2
LVDT_NOISE = 1e-5


def rig_recording(scenario: str = "test5", *, duration: float = 8.0,
                  plant: Mapping[str, float | int] | None = None, noise: bool = True,
                  load_cell: float = LOAD_CELL_NOISE, lvdt: float | None = LVDT_NOISE,
                  seed: int = 1, fmus: dict[str, Path] | None = None) -> np.ndarray:
    """A recording of the scenario's road, PWM and plant (``plant`` overrides QoVPlant
    parameters, e.g. the damper's) over ``duration`` s at its step: the fields of
    :data:`~cosim.identify.fit.FIELDS` (z_def omitted when ``lvdt`` is None).

    ``noise`` False: the plant's accelerations without noise and no load-cell or LVDT noise
    (a noise-free recording). Otherwise the plant's sensor noise (the plant's ``noise_seed``
    is ``seed``, unless ``plant`` gives one) and white noise of std ``load_cell`` N and
    ``lvdt`` m, drawn with ``seed``.
    """
    from cosim.experiments.experiment import PHYSICS, ensure_fmus
    from cosim.experiments.scenario import load_scenario
    from cosim.master import Component, CoSimulation, System

    sc = replace(load_scenario(scenario), duration=duration)
    params = {**sc.plant, "noise_seed": seed, **(plant or {})}
    if not noise:
        params.update(noise_std_s=0.0, noise_std_us=0.0)
    paths = fmus if fmus is not None else ensure_fmus()
    record = ("pwm.u", "plant.acc_s", "plant.acc_us", "plant.F_D", "plant.z_def",
              "plant.z_us", "plant.t_def")
    system = System.build(
        [Component("road", paths["road"], sc.road), Component("pwm", paths["pwm"], sc.pwm),
         Component("plant", paths["qov"], params)],
        PHYSICS, record, start=0.0, stop=sc.duration, step=sc.step)
    with CoSimulation(system) as cosim:
        res = cosim.run(progress=False)
    names = [f for f in FIELDS if f != "z_def" or lvdt is not None]
    out = np.zeros(len(res.data), dtype=[(n, "f8") for n in names])
    out["time"] = res["time"]
    out["acc_s"], out["acc_us"], out["u"] = res["plant.acc_s"], res["plant.acc_us"], res["pwm.u"]
    out["z_r"] = res["plant.z_us"] - res["plant.t_def"]  # the road under the tyre
    # one row of draws per sample: a shorter recording is the start of a longer one
    draws = np.random.default_rng(seed).standard_normal((len(out), 2))
    scale = 1.0 if noise else 0.0
    out["F_D"] = res["plant.F_D"] + scale * load_cell * draws[:, 0]
    if lvdt is not None:
        out["z_def"] = res["plant.z_def"] + scale * lvdt * draws[:, 1]
    return out


def make_identification_recording(path: str | Path, *, duration: float = 7.0,
                                  seed: int = 2026) -> Path:
    """Write an identification recording like the shipped one (:data:`EXAMPLE`). To
    regenerate the shipped file, run it in a checkout with
    ``path="models/identify_example.csv"``.

    The independent quarter car of :mod:`cosim.identify.independent` (not the QoVPlant FMU)
    with :data:`EXAMPLE_DAMPER` in place of Table 1's damper: its own ISO class C road at 1:5
    and 10 m/s, a random duty over [0, 1] held 0.5 s, ``duration`` s at 1 kHz from 1 s after
    rest, its default sensor noise (seeded). 6 significant digits: their rounding is far
    below every channel's noise.
    """
    from cosim.identify.independent import NOISE, independent_recording
    from cosim.vehicle.params import load_parameters

    data = independent_recording("tanh", parameters=replace(load_parameters(), **EXAMPLE_DAMPER),
                                 duration=duration, seed=seed)
    damper = ", ".join(f"{k} = {v:g}" for k, v in EXAMPLE_DAMPER.items())
    noise = ", ".join(f"{k} {v:g}" for k, v in NOISE.items() if v)

    def rows(fh: Any) -> None:
        fh.write(f"# made by cosim.identify.example.make_identification_recording(duration="
                 f"{duration:g}, seed={seed}): the independent quarter car of "
                 "cosim.identify.independent (not the QoVPlant FMU), at 1 kHz, with a damper "
                 f"that is NOT Table 1's: the tanh damper with {damper} (SI units)\n")
        fh.write(f"# white noise (std, SI units): {noise}; z_r: the road under the wheel (the "
                 "actuator's position); u: the duty, acting from its sample on\n")
        w = csv.writer(fh)
        w.writerow(data.dtype.names)
        w.writerows([[f"{v:.6g}" for v in row] for row in data.tolist()])

    return atomic_write(path, rows, what="recording")
