"""The quarter-of-vehicle with its ER damper: the parameter set and the model's equations.

- :mod:`cosim.vehicle.params` — the Table 1 parameter file (``inove_1to5.toml``) and the
  default design settings, validated on load;
- :mod:`cosim.vehicle.model` — the matrices of eq (7) and the damper equations (2)-(6).

Everything downstream (design, FMUs, experiments) takes its parameters from here.
"""
