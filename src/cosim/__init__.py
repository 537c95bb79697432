"""cosim: an H-infinity observer for the force of a semi-active ER damper, as FMI 2.0 FMUs.

Data flows one way: parameters -> design -> FMU build -> master -> results -> metrics/plots.
"""

__version__ = "0.1.0"
#: The distribution name on the package index (the import name is ``cosim``).
DISTRIBUTION = "cosim-er-observer"
