"""The shared FMI layer's cheap Set/Get/DoStep: the same values, the same refusals.

Two shortcuts keep a master's per-step calls cheap (fmu_src/shared/fmi2_layer.c):

- fmi2DoStep no longer computes the outputs at t before stepping (after fmi2SetReal marked
  them stale): no model_step reads an output, and those at t + h are computed after the step.
  An instance whose outputs at t were computed (an fmi2GetReal between the set and the step,
  as the layer did before) must step to exactly the same values, bit for bit.
- fmi2GetReal and fmi2SetReal keep the variables of their last request: a request with the
  same value references reuses them. Any other request (another order, another reference, an
  unknown one, one that names an output for fmi2SetReal) is looked up again, and refused as
  before.
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.design.cache import design_for
from cosim.experiments.experiment import observer_parameters
from cosim.experiments.scenario import load_scenario
from fmu_host import slave

STEPS = 400  # of 1 ms


def _io(fmu: Path) -> tuple[list[tuple[int, float, float]], list[int]]:
    """[(vr, low, high)] of the Real inputs (a band in the middle of their plausibility
    limits, at most +-0.1: the plant stays sane), [vr] of the Real outputs."""
    md = read_model_description(str(fmu))
    ins = []
    for v in md.modelVariables:
        if v.causality == "input" and v.type == "Real":
            lo, hi = (-1.0 if v.min is None else float(v.min)), (1.0 if v.max is None
                                                                 else float(v.max))
            mid, half = 0.5 * (lo + hi), 0.05 * min(hi - lo, 2.0)
            ins.append((v.valueReference, mid - half, mid + half))
    outs = [v.valueReference for v in md.modelVariables
            if v.causality == "output" and v.type == "Real"]
    return ins, outs


def _start(s: FMU2Slave, vr: dict[str, int], params: dict[str, float | int]) -> None:
    s.setupExperiment(startTime=0.0)
    for key, value in params.items():
        (s.setInteger if isinstance(value, int) else s.setReal)([vr[key]], [value])
    s.enterInitializationMode()
    s.exitInitializationMode()


def _observer_variants() -> dict[str, dict[str, float | int]]:
    sc = load_scenario("test2")
    default = observer_parameters(design_for(sc.params, sc.design))
    return {"observer": default,
            "observer, interpolated inputs": {**default, "input_hold": 1}}


CASES = {"pwm": ("pwm", {}), "road": ("road", {}), "qov": ("qov", {}),
         "sensor": ("sensor", {}), "fullcar": ("fullcar", {}),
         **{k: ("observer", p) for k, p in _observer_variants().items()}}


@pytest.mark.parametrize("case", list(CASES))
def test_outputs_computed_before_a_step_change_nothing(fmus: dict[str, Path], tmp_path: Path,
                                                       case: str) -> None:
    """Random plausible inputs every step; instance a reads its outputs between the set and
    the step (the old layer's computation at t), b does not: every output equal, bit for bit."""
    model, params = CASES[case]
    ins, outs = _io(fmus[model])
    rng = np.random.default_rng(11)
    with slave(fmus[model], tmp_path, "a") as (a, vr), slave(fmus[model], tmp_path, "b") as (b, _):
        _start(a, vr, params)
        _start(b, vr, params)
        in_vr = [v for v, _, _ in ins]
        for k in range(STEPS):
            x = [rng.uniform(lo, hi) for _, lo, hi in ins]
            if in_vr:
                a.setReal(in_vr, x)
                b.setReal(in_vr, x)
                a.getReal(outs)  # outputs at t with the new inputs, before the step
            a.doStep(k * 1e-3, 1e-3)
            b.doStep(k * 1e-3, 1e-3)
            ya, yb = np.array(a.getReal(outs)), np.array(b.getReal(outs))
            assert ya.tobytes() == yb.tobytes(), f"{case}: outputs differ after step {k}"
            assert np.all(np.isfinite(ya))


def _raw(s: FMU2Slave, name: str) -> ctypes._CFuncPtr:  # type: ignore[name-defined]
    return s._functions[name]  # fmpy's bare ctypes functions (fmpy 0.3.32)


def test_a_request_is_reused_by_content_not_by_address(fmus: dict[str, Path],
                                                       tmp_path: Path) -> None:
    """One ctypes array of value references, rewritten in place between calls (the address
    the layer sees stays the same): every call answers the references it holds now."""
    with slave(fmus["qov"], tmp_path) as (s, vr):
        _start(s, vr, {})
        s.setReal([vr["u"], vr["dz_r"]], [0.6, 0.3])
        s.doStep(0.0, 1e-3)
        names = ["z_s", "dz_us", "F_D", "acc_s"]
        ref = dict(zip(names, s.getReal([vr[n] for n in names]), strict=True))
        get = _raw(s, "fmi2GetReal")
        refs = (ctypes.c_uint * 2)()
        vals = (ctypes.c_double * 2)()
        for pair in (("z_s", "dz_us"), ("dz_us", "z_s"), ("z_s", "dz_us"), ("F_D", "acc_s"),
                     ("F_D", "F_D")):
            refs[0], refs[1] = vr[pair[0]], vr[pair[1]]
            assert get(s.component, refs, 2, vals) == 0
            assert (vals[0], vals[1]) == (ref[pair[0]], ref[pair[1]]), pair
        refs[1] = 987654  # unknown, after the request [F_D, F_D] was kept
        assert get(s.component, refs, 2, vals) == 3  # fmi2Error


def _kept_request(s: FMU2Slave, vr: dict[str, int]) -> tuple[Any, Any, Any]:
    """Initialise the plant and set [u, dz_r] = [0.5, 0.1] once through the raw fmi2SetReal
    (accepted): its function, references and values, the request the layer now keeps."""
    _start(s, vr, {})
    set_real = _raw(s, "fmi2SetReal")
    refs = (ctypes.c_uint * 2)(vr["u"], vr["dz_r"])
    vals = (ctypes.c_double * 2)(0.5, 0.1)
    assert set_real(s.component, refs, 2, vals) == 0
    return set_real, refs, vals


def test_a_kept_set_request_still_checks_every_value(fmus: dict[str, Path],
                                                     tmp_path: Path) -> None:
    """Once a request is kept, its values are still validated on every call, and a request
    that differs in one reference (an output, an unknown one) is refused."""
    with slave(fmus["qov"], tmp_path) as (s, vr):
        set_real, refs, vals = _kept_request(s, vr)
        assert set_real(s.component, refs, 2, vals) == 0  # kept, accepted
        vals[1] = float("nan")
        assert set_real(s.component, refs, 2, vals) == 3  # NaN refused, kept or not
    with slave(fmus["qov"], tmp_path, "b") as (s, vr):
        set_real, refs, vals = _kept_request(s, vr)
        vals[1] = 200.0  # road velocity outside its plausibility limits [-100, 100]
        assert set_real(s.component, refs, 2, vals) == 3
    with slave(fmus["qov"], tmp_path, "c") as (s, vr):
        set_real, refs, vals = _kept_request(s, vr)
        refs[1] = vr["F_D"]  # an output, in place of the kept input
        assert set_real(s.component, refs, 2, vals) == 3
