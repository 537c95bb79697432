"""The floor of the master benchmark: ``floor.c``, a plain C loop over the same FMU instances.

Each call loads the system's FMUs with fmpy (the same .so files the masters load), sets the
same parameter values, initialises them, and times one call of ``floor_run`` over all the
macro steps; then frees them. See floor.c for the modes.
"""

from __future__ import annotations

import atexit
import ctypes
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.master import System

HERE = Path(__file__).resolve().parent
FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC", "-shared",
         "-fvisibility=hidden")


class FloorFmu(ctypes.Structure):
    _fields_ = [("component", ctypes.c_void_p), ("set_real", ctypes.c_void_p),
                ("do_step", ctypes.c_void_p), ("get_real", ctypes.c_void_p),
                ("n_in", ctypes.c_size_t), ("in_vr", ctypes.c_void_p),
                ("in_index", ctypes.c_void_p), ("in_buf", ctypes.c_void_p),
                ("n_out", ctypes.c_size_t), ("out_vr", ctypes.c_void_p),
                ("out_index", ctypes.c_size_t)]


_LIB: list[ctypes.CDLL] = []
_UNZIPPED: dict[str, tuple[object, str]] = {}
#: The compiled loop and the extracted FMUs of this process, removed when it exits.
_SCRATCH = Path(tempfile.mkdtemp(prefix="cosim-floor-"))
atexit.register(shutil.rmtree, _SCRATCH, ignore_errors=True)


def _lib() -> ctypes.CDLL:
    if not _LIB:
        out = _SCRATCH / "floor.so"
        subprocess.run(["gcc", *FLAGS, "-o", str(out), str(HERE / "floor.c")], check=True)
        lib = ctypes.CDLL(str(out))
        lib.floor_run.restype = ctypes.c_long
        lib.floor_run.argtypes = [ctypes.POINTER(FloorFmu), ctypes.c_size_t, ctypes.c_void_p,
                                  ctypes.c_double, ctypes.c_double, ctypes.c_long, ctypes.c_int,
                                  ctypes.c_longlong]
        _LIB.append(lib)
    return _LIB[0]


def _unzipped(path: Path) -> tuple[object, str]:
    key = str(path)
    if key not in _UNZIPPED:
        unzipdir = _SCRATCH / f"fmu{len(_UNZIPPED)}"
        _UNZIPPED[key] = (read_model_description(key, validate=False),
                          extract(key, unzipdir=str(unzipdir)))
    return _UNZIPPED[key]


def _instance(comp: object, start: float, stop: float) -> tuple[FMU2Slave, dict[str, object]]:
    md, unzipdir = _unzipped(Path(comp.path))  # type: ignore[attr-defined]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,  # type: ignore[attr-defined]
                    modelIdentifier=md.coSimulation.modelIdentifier,  # type: ignore[attr-defined]
                    instanceName=comp.name)  # type: ignore[attr-defined]
    fmu.instantiate()
    variables = {v.name: v for v in md.modelVariables}  # type: ignore[attr-defined]
    fmu.setupExperiment(startTime=start, stopTime=stop)
    for name, value in comp.parameters.items():  # type: ignore[attr-defined]
        v = variables[name]
        if v.type == "Real":
            fmu.setReal([v.valueReference], [float(value)])
        elif v.type == "Boolean":
            fmu.setBoolean([v.valueReference], [bool(value)])
        else:
            fmu.setInteger([v.valueReference], [int(value)])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, variables


def floor_stepping(system: System, mode: int, ns_step: int = 0) -> float:
    """Wall time (s) of the plain C loop over all macro steps of ``system``."""
    lib = _lib()
    fmus = [_instance(c, system.start, system.stop) for c in system.components]
    try:
        records, keep, values = _records(system, fmus)
        t0 = time.perf_counter()
        failed = lib.floor_run(records, len(fmus), ctypes.addressof(values), system.start,
                               system.step, system.n_steps, mode, ns_step)
        wall = time.perf_counter() - t0
        del keep
    finally:
        for fmu, _ in fmus:
            fmu.terminate()
            fmu.freeInstance()
    if failed:
        raise RuntimeError(f"floor loop: a call failed at step {failed}")
    return wall


def _records(system: System, fmus: list[tuple[FMU2Slave, dict[str, object]]]
             ) -> tuple[ctypes.Array, list[object], ctypes.Array]:
    """One FloorFmu per instance: each reads its outputs (connected + recorded) into one
    array of values and its inputs from it, as the master does."""
    names = [c.name for c in system.components]
    outs: dict[str, list[str]] = {n: [] for n in names}
    for c in system.connections:
        outs[c.src].append(c.src_var)
    for rec in system.record:
        inst, var = rec.split(".", 1)
        outs[inst].append(var)
    index, n_vals = {}, 0
    for n in names:
        outs[n] = list(dict.fromkeys(outs[n]))
        for var in outs[n]:
            index[n, var], n_vals = n_vals, n_vals + 1
    values = (ctypes.c_double * max(n_vals, 1))()
    records = (FloorFmu * len(fmus))()
    keep: list[object] = []
    for rec, name, (fmu, variables) in zip(records, names, fmus, strict=True):
        ins = [c for c in system.connections if c.dst == name]
        arrays = [(ctypes.c_uint * max(len(ins), 1))(*(variables[c.dst_var].valueReference
                                                        for c in ins)),
                  (ctypes.c_size_t * max(len(ins), 1))(*(index[c.src, c.src_var] for c in ins)),
                  (ctypes.c_double * max(len(ins), 1))(),
                  (ctypes.c_uint * max(len(outs[name]), 1))(
                      *(variables[v].valueReference for v in outs[name]))]
        keep += arrays
        fns = fmu._functions  # fmpy's bare ctypes functions (fmpy 0.3.32)
        rec.component = fmu.component
        rec.set_real, rec.do_step, rec.get_real = (
            ctypes.cast(fns[f], ctypes.c_void_p).value
            for f in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal"))
        rec.n_in, rec.n_out = len(ins), len(outs[name])
        rec.in_vr, rec.in_index, rec.in_buf, rec.out_vr = (ctypes.addressof(a) for a in arrays)
        rec.out_index = index[name, outs[name][0]] if outs[name] else 0
    return records, keep, values
