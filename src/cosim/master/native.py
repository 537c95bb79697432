"""The master's compiled stepping loop (``steploop.c``): built once per machine, called by ctypes.

One call of :class:`NativeSteps` runs many macro steps of a plan in C, with no Python in
between: per instance and step the same fmi2SetReal, fmi2DoStep and fmi2GetReal calls, with
the same arguments and in the same order, as the Python loop of
:mod:`cosim.master.plan` (which stays as the fallback and the reference). The plan
reaches C as an array of :class:`InstanceRecord`: the FMI function pointers, value references
and where in the result buffer every input is read and every output written.

The library is compiled with the C compiler the FMU build uses (``$CC``, default gcc) into
``<cache>/native/steploop-<digest>.so`` (the per-user cache of :mod:`cosim.data.cache`; a temp
folder when that cannot be written), keyed on the source and the flags, and written
atomically, so parallel workers may race to build it. :func:`library` returns None when it
cannot be built (no compiler): the master then steps in Python, with the same results.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import subprocess
import tempfile
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

import numpy as np

#: Flags of the stepping library; -ffp-contract=off keeps start + k * h rounded as in Python.
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC", "-shared",
          "-ffp-contract=off", "-fvisibility=hidden")
SOURCE = "steploop.c"
#: The loop's functions (cosim.master.fmi_versions roles), by the code the loop reports.
ROLES = ("set_real", "do_step", "get_real")


class InstanceRecord(ctypes.Structure):
    """``cosim_instance`` of steploop.c: one instance's work in a macro step."""

    _fields_ = [
        ("component", ctypes.c_void_p),
        ("set_real", ctypes.c_void_p),
        ("do_step", ctypes.c_void_p),
        ("get_real", ctypes.c_void_p),
        ("n_in", ctypes.c_size_t),
        ("in_vr", ctypes.c_void_p),
        ("in_src", ctypes.c_void_p),
        ("in_direct", ctypes.c_int),
        ("in_buf", ctypes.c_void_p),
        ("n_out", ctypes.c_size_t),
        ("out_vr", ctypes.c_void_p),
        ("out_at", ctypes.c_size_t),
    ]


class Fmi3Map(ctypes.Structure):
    """``cosim_fmi3_map`` of steploop.c: a record's values as elements of FMI 3.0 arrays."""

    _fields_ = [("n3", ctypes.c_size_t), ("nv", ctypes.c_size_t), ("vr3", ctypes.c_void_p),
                ("pos", ctypes.c_void_p), ("buf", ctypes.c_void_p)]


class Fmi3Context(ctypes.Structure):
    """``cosim_fmi3`` of steploop.c: an fmi3Instance and its three fmi3 functions, the
    ``component`` of a record whose functions are the loop's FMI 3.0 trampolines, and the
    maps of its inputs and outputs that are elements of arrays."""

    _fields_ = [("instance", ctypes.c_void_p), ("set_float64", ctypes.c_void_p),
                ("do_step", ctypes.c_void_p), ("get_float64", ctypes.c_void_p),
                ("set_map", Fmi3Map), ("get_map", Fmi3Map)]


@dataclass(frozen=True)
class ArrayMap:
    """A record's inputs or outputs as elements of FMI 3.0 arrays: the arrays' value
    references, their number of values, the position of each of the record's values among
    them, and the staging values to start from (the elements not connected keep theirs)."""

    vr3: tuple[int, ...]
    n_values: int
    pos: tuple[int, ...]
    start: tuple[float, ...]


class Outcome(ctypes.Structure):
    """``cosim_outcome`` of steploop.c: how far a call got and what failed."""

    _fields_ = [("k", ctypes.c_long), ("instance", ctypes.c_int), ("function", ctypes.c_int),
                ("status", ctypes.c_int)]


@dataclass(frozen=True)
class InstancePlan:
    """What the master tells the loop about one instance (in stepping order)."""

    component: int  # fmi2Component address
    set_real: int  # function addresses
    do_step: int
    get_real: int
    in_vr: tuple[int, ...]
    in_src: tuple[int, ...]  # per input: offset of its value from the start of row k
    out_vr: tuple[int, ...]
    out_at: int  # offset of the first output from the start of row k (ncols + column)
    #: 2: component and functions are fmi2's, called directly; 3: an fmi3Instance and
    #: fmi3SetFloat64, fmi3DoStep and fmi3GetFloat64, called through steploop.c's trampolines
    version: int = 2
    #: FMI 3.0: the inputs, the outputs as elements of arrays (None: each a variable)
    set_map: ArrayMap | None = None
    get_map: ArrayMap | None = None


@dataclass(frozen=True)
class Failure:
    """A call that returned fmi2/fmi3Discard or worse: at step k, instance index, the
    function's role (:data:`ROLES`: "do_step")."""

    k: int
    instance: int
    role: str
    status: int


def _fill(rec: InstanceRecord, p: InstancePlan, keep: list[object], lib: ctypes.CDLL
          ) -> None:
    """Fill ``rec`` from plan ``p``; the arrays it points to go into ``keep``. An FMI 3.0
    instance's record points at a :class:`Fmi3Context` and the trampolines of ``lib``; an
    FMI 2.0 one's at its own functions, with nothing in between."""
    in_vr = (ctypes.c_uint * max(len(p.in_vr), 1))(*p.in_vr)
    in_src = (ctypes.c_long * max(len(p.in_src), 1))(*p.in_src)
    in_buf = (ctypes.c_double * max(len(p.in_vr), 1))()
    out_vr = (ctypes.c_uint * max(len(p.out_vr), 1))(*p.out_vr)
    keep += [in_vr, in_src, in_buf, out_vr]
    adjacent = all(b - a == 1 for a, b in zip(p.in_src, p.in_src[1:], strict=False))
    component, functions = p.component, (p.set_real, p.do_step, p.get_real)
    if p.version == 3:
        context = Fmi3Context(p.component, *functions)
        for field, m in (("set_map", p.set_map), ("get_map", p.get_map)):
            if m is not None:
                arrays = ((ctypes.c_uint * len(m.vr3))(*m.vr3),
                          (ctypes.c_long * len(m.pos))(*m.pos),
                          (ctypes.c_double * m.n_values)(*m.start))
                keep += arrays
                setattr(context, field, Fmi3Map(len(m.vr3), m.n_values,
                                                *(ctypes.addressof(a) for a in arrays)))
        keep.append(context)
        component = ctypes.addressof(context)
        functions = tuple(ctypes.cast(getattr(lib, f"cosim_fmi3_{role}"), ctypes.c_void_p).value
                          or 0 for role in ROLES)
    rec.component = component
    rec.set_real, rec.do_step, rec.get_real = functions
    rec.n_in, rec.in_direct = len(p.in_vr), int(adjacent)
    rec.in_vr, rec.in_src, rec.in_buf = (ctypes.addressof(a) for a in (in_vr, in_src, in_buf))
    rec.n_out, rec.out_vr, rec.out_at = len(p.out_vr), ctypes.addressof(out_vr), p.out_at


class NativeSteps:
    """``steps(k0, k1)`` runs macro steps k0 ... k1 - 1 in C; returns None or a Failure.

    ``buf`` is the C-contiguous float64 result buffer, one row per communication point; row
    k0 must hold the values at t_k0. The records and arrays live as long as this object.
    """

    def __init__(self, lib: ctypes.CDLL, plans: list[InstancePlan], buf: np.ndarray,
                 start: float, h: float) -> None:
        if buf.dtype != np.float64 or not buf.flags.c_contiguous or buf.ndim != 2:
            raise ValueError("the result buffer must be a C-contiguous 2-D float64 array")
        self._keep: list[object] = [buf]
        self._records = (InstanceRecord * max(len(plans), 1))()
        for rec, p in zip(self._records, plans, strict=False):
            _fill(rec, p, self._keep, lib)
        self._fn = lib.cosim_steps
        self._out = Outcome()
        self._args = (self._records, ctypes.c_size_t(len(plans)),
                      ctypes.c_void_p(buf.ctypes.data), ctypes.c_size_t(buf.shape[1]),
                      ctypes.c_double(start), ctypes.c_double(h))

    @property
    def reached(self) -> int:
        """The last complete row: where the last call stopped (0 before any call). Read it
        even when the call was interrupted: it is the loop's own count."""
        return int(self._out.k)

    def __call__(self, k0: int, k1: int) -> Failure | None:
        out = self._out
        if not self._fn(*self._args, k0, k1, ctypes.byref(out)):
            return None
        return Failure(out.k, out.instance, ROLES[out.function], out.status)


class TimelineSteps:
    """``steps(times, inputs, outputs)`` steps one instance from ``times[i]`` to
    ``times[i + 1]`` with row i of ``inputs`` set before and row i of ``outputs`` read after
    (C-contiguous float64 arrays, len(times) - 1 rows); returns None or a Failure (its ``k``
    the failing step: rows before it are complete)."""

    def __init__(self, lib: ctypes.CDLL, plan: InstancePlan) -> None:
        self._keep: list[object] = []
        self._record = InstanceRecord()
        _fill(self._record, plan, self._keep, lib)
        self._fn = lib.cosim_steps_at
        self._out = Outcome()
        self._n_in, self._n_out = len(plan.in_vr), len(plan.out_vr)

    def __call__(self, times: np.ndarray, inputs: np.ndarray, outputs: np.ndarray
                 ) -> Failure | None:
        n = len(times) - 1
        for a, cols in ((times, None), (inputs, self._n_in), (outputs, self._n_out)):
            if (a.dtype != np.float64 or not a.flags.c_contiguous
                    or (cols is not None and a.shape != (n, cols))):
                raise ValueError("times, inputs and outputs: C-contiguous float64, one row "
                                 "per step")
        out = self._out
        if not self._fn(ctypes.byref(self._record), times.ctypes.data, n, inputs.ctypes.data,
                        outputs.ctypes.data, ctypes.byref(out)):
            return None
        return Failure(out.k, 0, ROLES[out.function], out.status)


_LIBRARY: list[ctypes.CDLL | None] = []  # loaded once per process: [] not tried yet


def library() -> ctypes.CDLL | None:
    """The stepping library, built if needed; None when it cannot be built or loaded."""
    if not _LIBRARY:
        try:
            lib: ctypes.CDLL | None = ctypes.CDLL(str(_built()))
        except (OSError, subprocess.SubprocessError):
            lib = None
        if lib is not None:
            fn = lib.cosim_steps
            fn.restype = ctypes.c_int
            fn.argtypes = [ctypes.POINTER(InstanceRecord), ctypes.c_size_t, ctypes.c_void_p,
                           ctypes.c_size_t, ctypes.c_double, ctypes.c_double, ctypes.c_long,
                           ctypes.c_long, ctypes.POINTER(Outcome)]
            at = lib.cosim_steps_at
            at.restype = ctypes.c_int
            at.argtypes = [ctypes.POINTER(InstanceRecord), ctypes.c_void_p, ctypes.c_long,
                           ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(Outcome)]
        _LIBRARY.append(lib)
    return _LIBRARY[0]


def _built() -> Path:
    """Path of the compiled library for this source, flags and machine (compiled if absent)."""
    source = (files("cosim.master") / SOURCE).read_bytes()
    cc = os.environ.get("CC", "gcc")
    key = hashlib.sha256(b"\0".join([source, " ".join(CFLAGS).encode(), cc.encode(),
                                     platform.machine().encode()])).hexdigest()[:16]
    name = f"steploop-{key}.so"
    for folder in _folders():
        target = folder / name
        if target.is_file():
            return target
        try:
            folder.mkdir(parents=True, exist_ok=True)
            return _compile(cc, source, target)
        except OSError:
            continue
    raise OSError("no folder to build the stepping library in")


def _folders() -> list[Path]:
    from cosim.data.cache import cache_dir

    return [cache_dir() / "native", Path(tempfile.gettempdir()) / f"cosim-native-{_user()}"]


def _user() -> str:
    getuid = getattr(os, "getuid", None)
    return str(getuid()) if getuid else "user"


def _compile(cc: str, source: bytes, target: Path) -> Path:
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        src = Path(tmp) / SOURCE
        src.write_bytes(source)
        out = Path(tmp) / target.name
        subprocess.run([cc, *CFLAGS, "-o", str(out), str(src)], check=True,
                       capture_output=True, timeout=120)
        os.replace(out, target)
    return target
