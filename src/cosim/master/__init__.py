"""The co-simulation master: any set of FMI 2.0 and FMI 3.0 co-simulation FMUs (mixed as
they come), coupled by variable name.

- :mod:`cosim.master.system` — :class:`System` (instances, connections, recorded
  variables, time grid), the errors and the FMI value rules;
- :mod:`cosim.master.instance` — one loaded FMU instance, its extraction and its log;
- :mod:`cosim.master.descriptions` — the FMUs' model descriptions, parsed once per user and
  kept in the per-user cache;
- :mod:`cosim.master.fmi_versions` — what differs between FMI 2.0 and FMI 3.0 for the master
  (fmpy's class, the functions' names and arguments, the variable types);
- :mod:`cosim.master.fmu_log` — the FMUs' messages routed to their instance's log;
- :mod:`cosim.master.standalone` — one FMU on its own, outside a co-simulation (the observer
  stepped sample by sample, the identification's plant);
- :mod:`cosim.master.plan` — the stepping order, the columns' layout and the macro step;
- :mod:`cosim.master.cosimulation` — :class:`CoSimulation` and :func:`simulate`: fixed step,
  Gauss-Seidel or Jacobi;
- :mod:`cosim.master.native` — the compiled stepping loop (``steploop.c``), called by ctypes;
- :mod:`cosim.master.slave` — fmpy's FMU2Slave and FMU3Slave with the FMI functions'
  prototypes set once;
- :mod:`cosim.master.results` — the recorded result and its CSV form;
- :mod:`cosim.master.ssp` — a system written as an SSP 1.0 package for other masters.

The master knows nothing about what the FMUs model; :mod:`cosim.experiments` wires the
package's FMUs into it.
"""

from cosim.master.cosimulation import CoSimulation, simulate
from cosim.master.results import SimulationResult, read_csv, write_csv
from cosim.master.system import (
    ALGORITHMS,
    Component,
    Connection,
    CosimError,
    System,
    SystemDefinitionError,
)

__all__ = [
    "ALGORITHMS",
    "CoSimulation",
    "Component",
    "Connection",
    "CosimError",
    "SimulationResult",
    "System",
    "SystemDefinitionError",
    "read_csv",
    "simulate",
    "write_csv",
]
