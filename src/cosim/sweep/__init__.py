"""Parameter sweeps and Monte Carlo robustness studies (``cosim sweep``).

- :mod:`cosim.sweep.spec` — the sweep spec, expanded into rows fixed in the main process;
- :mod:`cosim.sweep.executors` — the row runner and the serial, local-pool and Dask executors;
- :mod:`cosim.sweep.table` — the tidy result table (CSV, parquet) and its summary;
- :mod:`cosim.sweep.plots` — ESR against each varied parameter, and heat maps;
- :mod:`cosim.sweep.run` — :func:`run_sweep`: the rows run, written as they finish.

Each row runs an experiment of :mod:`cosim.experiments`.
"""

from cosim.lazy import lazy_exports

#: Seconds to reach a Dask scheduler (a LocalCluster answers in milliseconds).
CONNECT_TIMEOUT = 5.0

_EXPORTS = {
    **dict.fromkeys(("SweepResult", "run_sweep"), "cosim.sweep.run"),
    **dict.fromkeys(("SweepSpec", "SweepSpecError", "expand", "load_spec"), "cosim.sweep.spec"),
}

__all__ = ["CONNECT_TIMEOUT", "SweepResult", "SweepSpec", "SweepSpecError", "expand", "load_spec",
           "run_sweep"]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
