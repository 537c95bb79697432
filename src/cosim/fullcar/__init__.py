"""The four-corner car: the FullVehiclePlant FMU on four roads, observed by four quarter-car
observers (one per corner) and by the FullVehicleObserver, beside the matching quarter cars,
so that the cost of the quarter-car assumption is measured.

Modules: ``scenario`` (four-corner scenario files), ``experiment`` (the co-simulation of plant,
roads, PWM and observers; the matching quarter-car runs), ``rig`` (the rig-like cars of
``cosim fullcar --rig``), ``table`` (the per-corner ESR/NRMSE table), ``modes`` (the error
split into heave, pitch, roll and warp) and ``export`` (a four-corner scenario as an SSP
package or one container FMU).
"""
