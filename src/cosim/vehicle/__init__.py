"""The quarter-of-vehicle with its ER damper: the parameter set and the model's equations.

- :mod:`cosim.vehicle.params` — the Table 1 parameter file (``inove_1to5.toml``), validated
  on load, its ``[design]`` table kept as written for :mod:`cosim.design` to read;
- :mod:`cosim.vehicle.model` — the matrices of eq (7) and the damper equations (2)-(6);
- :mod:`cosim.vehicle.dampers` — the hysteretic dampers of plants that are not the
  observer's model (Bouc-Wen, Spencer);
- :mod:`cosim.vehicle.car` and :mod:`cosim.vehicle.carfile` — the four-corner car and its
  ``[car]`` section.

Everything downstream (design, FMUs, experiments) takes its parameters from here; the
observer's model and its settings are the design's (:mod:`cosim.design`).
"""
