"""The four-corner car: the FullVehiclePlant FMU's vehicle (geometry, corners), roads for four
wheels, and four QoV observers (one per corner) run against it beside the matching quarter
cars, so that the cost of the quarter-car assumption is measured.

Modules: ``vehicle`` (the car's parameters, read from the FMU's declaration), ``reference``
(a Python reference of the 7-DOF model for the tests), ``scenario`` (four-corner scenario
files), ``experiment`` (the co-simulation of plant, roads, PWM and observers; the matching
quarter-car runs), ``table`` (the per-corner ESR/NRMSE table) and ``command``
(``cosim fullcar``; ``cosim run`` hands four-corner scenarios to it).
"""
