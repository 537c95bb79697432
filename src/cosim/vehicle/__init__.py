"""The quarter-of-vehicle with its ER damper: the parameter set and the model's equations.

- :mod:`cosim.vehicle.params` — the Table 1 parameter file (``inove_1to5.toml``), validated
  on load, its ``[design]`` table kept as written for :mod:`cosim.design` to read;
- :mod:`cosim.vehicle.design_settings` — the design settings of a parameter file's or a
  scenario's ``[design]``;
- :mod:`cosim.vehicle.model` — the matrices of eq (7) and the damper equations (2)-(6);
- :mod:`cosim.vehicle.structure` and :mod:`cosim.vehicle.observer_model` — what the
  observer's model holds beyond eq (7) (field lag, anti-alias filters, offsets) and that model;
- :mod:`cosim.vehicle.dampers` — the hysteretic dampers of plants that are not the
  observer's model (Bouc-Wen, Spencer);
- :mod:`cosim.vehicle.car`, :mod:`cosim.vehicle.carfile` and
  :mod:`cosim.vehicle.car_observer_model` — the four-corner car, its ``[car]`` section and
  the full-vehicle observer's model.

Everything downstream (design, FMUs, experiments) takes its parameters from here.
"""
