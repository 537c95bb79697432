"""The paper's experiments: scenarios wired to the FMUs, run by the master, and scored.

- :mod:`cosim.experiments.scenario` — scenario files (the six tests of section 4.1);
- :mod:`cosim.experiments.experiment` — scenario + design -> the FMUs -> the master ->
  ESR and NRMSE (``cosim run``);
- :mod:`cosim.experiments.sampled` — the observer FMU alone on a scenario's samples (a rig
  that samples more slowly than the simulation steps);
- :mod:`cosim.experiments.metrics` — ESR (eq 20) and NRMSE (eq 21);
- :mod:`cosim.experiments.plots` — the force and acceleration figures;
- :mod:`cosim.experiments.table2` — Table 2 reproduced (``cosim table2``);
- :mod:`cosim.experiments.export` — a scenario as an SSP package (``cosim export-ssp``);
- :mod:`cosim.experiments.container` — a scenario as one FMU Container
  (``cosim export-container``).
"""
