"""The observer: its model and settings, and its design by LMIs solved by cvxpy, verified
independently of the solver.

- :mod:`cosim.design.settings` — every design setting, declared once (a parameter file's or
  a scenario's ``[design]``), and :mod:`cosim.design.parameter_file` — a parameter file's
  ``[design]`` table read as those settings (beside the vehicle's parameters of
  :mod:`cosim.vehicle.params`);
- :mod:`cosim.design.structure` and :mod:`cosim.design.observer_model` — what the observer's
  model holds beyond eq (7) (field lag, anti-alias filters, offsets) and that model's
  matrices; :mod:`cosim.design.car_model` — the full-vehicle observer's model, its sensors
  and its observability;
- :mod:`cosim.design.record` — the immutable, verified :class:`ObserverDesign` and its JSON
  (the round trip both design records share);
- :mod:`cosim.design.lmi` — continuous time: LMI (19) with a pole disk; the lumped w's limit
  gamma -> 0 at the analytic centre of its decoupled cone (:mod:`cosim.design.decoupled`);
- :mod:`cosim.design.discrete` — discrete time at the sample time: H-infinity, H2 or mixed;
  its error system (:mod:`cosim.design.discrete_system`), LMIs
  (:mod:`cosim.design.discrete_lmi`) and checks (:mod:`cosim.design.discrete_verify`);
- :mod:`cosim.design.verify` — :func:`design` (either kind from the settings) and
  :func:`verify`;
- :mod:`cosim.design.prediction` — the observer's prediction over a sample, which the
  discrete designs are made and checked on (numpy only);
- :mod:`cosim.design.bank` — designs of several sample times in one HinfObserver FMU;
- :mod:`cosim.design.car` and :mod:`cosim.design.car_record` — the full-vehicle observer's
  design, its verification and its record;
- :mod:`cosim.design.cache` — the one cache of verified designs, kept per process and per
  user (every command, the robustness suite and the sweep's workers take theirs there);
- :mod:`cosim.design.report` — the terminal report.

It takes a parameter set (:mod:`cosim.vehicle`); the FMU build and the experiments take the
gain from the record.
"""

from cosim.design.record import ObserverDesign
from cosim.design.verify import design, verify
from cosim.lazy import lazy_exports

#: Loaded on first use: the LMI module imports scipy.linalg (0.13 s), which a design read
#: back from the per-user cache does not need.
_EXPORTS = {
    **dict.fromkeys(("DEFAULT_ALPHA", "DEFAULT_RADIUS", "VERIFY_RTOL", "design_continuous",
                     "design_observer", "error_system", "hinf_norm", "solve_gamma"),
                    "cosim.design.lmi"),
    "format_design": "cosim.design.report",
}

__all__ = [
    "DEFAULT_ALPHA",
    "DEFAULT_RADIUS",
    "VERIFY_RTOL",
    "ObserverDesign",
    "design",
    "design_continuous",
    "design_observer",
    "error_system",
    "format_design",
    "hinf_norm",
    "solve_gamma",
    "verify",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
