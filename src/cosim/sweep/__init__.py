"""Parameter sweeps and Monte Carlo robustness studies (``cosim sweep``).

- :mod:`cosim.sweep.spec` — the sweep spec, expanded into rows fixed in the main process;
- :mod:`cosim.sweep.executors` — the row runner and the serial, local-pool and Dask executors;
- :mod:`cosim.sweep.table` — the tidy result table (CSV, parquet) and its summary;
- :mod:`cosim.sweep.plots` — ESR against each varied parameter, and heat maps;
- :mod:`cosim.sweep.run` — :func:`run_sweep` and the command.

Each row runs an experiment of :mod:`cosim.experiments`.
"""

from cosim.sweep.run import SweepResult, run_sweep
from cosim.sweep.spec import SweepSpec, SweepSpecError, expand, load_spec

__all__ = ["SweepResult", "SweepSpec", "SweepSpecError", "expand", "load_spec", "run_sweep"]
