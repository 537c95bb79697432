"""Verified observer designs, kept per process and per user so a command solves each LMI once.

The one cache of designs: ``cosim run``, ``cosim table2``, the FMU build, the robustness
suite and the sweep's workers all take their designs here. :func:`cached_design` returns the
design of a (parameter set, design settings) pair (:func:`car_observer_design` a car's);
:func:`design_for` is that design at a step (the one place where a parameter file's
``sample_time = 0`` is resolved outside a scenario), :func:`default_design` the one
``cosim design`` prints and :func:`default_bank` the default FMUs' four:

- from this process's memo when it was asked before (``cosim table2`` asks for each of its
  three designs once per test; a sweep's worker for each row); the memo keeps the
  :data:`MAX_MEMO` designs asked for last, so a long sweep's worker does not grow without
  bound;
- else from ``<cache>/designs/<key>.json`` (the per-user cache folder of the FMUs,
  :func:`cosim.data.cache.cache_dir`), so that a repeat of ``cosim run`` needs no LMI solver
  (importing cvxpy alone takes about 0.8 s). The file holds the record and the SHA-256 of
  its canonical JSON; a record is stored only after its verification, by the design code
  the key names, so one read back whose digest matches is that verified record and is not
  verified again (which would import scipy.linalg and slycot, 0.2 s of a ``cosim run``);
  a file that does not match, or that is not in this form, is solved again and replaced;
- else it calls ``make()`` (the solve and its verification) and stores the record, written
  atomically.

The key hashes the parameter values and settings (exact reprs), the package version and the
source of :mod:`cosim.design` (the observer's model and settings, its design and its record;
this module's own code, which makes no design, aside), so any change of the design code or
its inputs solves again. The record's JSON round trip is exact: a cached design is the design,
to the bit. A design that is refused (:class:`~cosim.errors.DesignError`) is never kept; a
caller that asks again for the same designs (a suite run, a sweep's worker) passes its
:class:`Refusals`, which remember each refusal for it, so it is solved and refused once. A
cache folder that cannot be written only costs the solve.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import sys
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from cosim import __version__
from cosim.data.cache import cache_dir
from cosim.data.output import OutputError, atomic_write, read_text
from cosim.data.shape import checked_json
from cosim.design.record import ObserverDesign
from cosim.design.settings import DEFAULT_SAMPLE_TIME
from cosim.errors import CosimUserError, DesignError

if TYPE_CHECKING:
    from cosim.design.car_model import CarSensors
    from cosim.design.car_record import CarObserverDesign
    from cosim.design.settings import DesignSettings
    from cosim.vehicle.car import Vehicle
    from cosim.vehicle.params import Parameters

#: The designs kept in this process, by their inputs and the modules they hash, the one asked
#: for last at the end (its worker's threads share it).
_MEMO: OrderedDict[tuple[str, tuple[str, ...]], Any] = OrderedDict()
_MEMO_LOCK = threading.Lock()
#: The most designs the memo keeps: those asked for last (a sweep's worker asks for one per
#: row). A design it forgot is read back from the cache folder, not solved.
MAX_MEMO = 512
#: The most refusals a :class:`Refusals` remembers by default.
MAX_REFUSALS = 512
#: What every key hashes the source of: the observer's package.
DESIGN_PACKAGES = ("cosim.design",)
#: Layout of a kept design file (its record, the record's digest).
CACHE_FORMAT = "cosim-kept-design-1"
#: The largest kept design read back (a car design's record is about 20 kB); a larger file
#: is not one the cache wrote, and is solved again.
MAX_KEPT_BYTES = 8 * 2**20
T = TypeVar("T")


class Refusals:
    """The designs refused (:class:`~cosim.errors.DesignError`) to one user of the cache (a
    suite run, a sweep's worker), remembered so that each is solved and refused once: the
    ``limit`` asked for last. A refusal asked for again is raised again, its message word for
    word."""

    def __init__(self, limit: int = MAX_REFUSALS) -> None:
        self.limit = limit
        self._refused: OrderedDict[Hashable, DesignError] = OrderedDict()

    def __len__(self) -> int:
        return len(self._refused)

    def check(self, key: Hashable) -> None:
        """Raise the refusal of ``key`` again, if it was refused."""
        refused = self._refused.get(key)
        if refused is not None:
            self._refused.move_to_end(key)
            raise refused.with_traceback(None)

    def remember(self, key: Hashable, refused: DesignError) -> None:
        self._refused[key] = refused
        self._refused.move_to_end(key)
        while len(self._refused) > self.limit:
            self._refused.popitem(last=False)


def cached_design(params: Parameters, settings: Any, make: Callable[[], ObserverDesign],
                  refusals: Refusals | None = None) -> ObserverDesign:
    """The verified design for ``params`` and ``settings`` (a frozen dataclass of design
    settings: its repr is part of the key); ``make()`` solves it when new. With
    ``refusals``, a design refused before is refused again without a solve."""
    def mismatch(d: ObserverDesign) -> str | None:
        if d.params != params or d.settings != settings:
            return "its parameters or design settings are not the ones asked for"
        return _poles_problem(d)

    return cached_record(design_inputs(params, settings), make, _observer_design, mismatch,
                         refusals=refusals)


def _observer_design(record: dict[str, Any], source: str) -> ObserverDesign:
    return ObserverDesign.from_dict(record, source, reverify=False)


def _poles_problem(d: ObserverDesign) -> str | None:
    """The cheap part of the verification (numpy only): the recorded poles are those of the
    record's gain (of its first schedule point) on the record's model, and stable:
    eig(A - L C) for a continuous gain, eig((I - Ts L C) e^(A Ts)) for a discrete one; a
    duty schedule's every point's gain is stable at both ends of that point's slope range."""
    import numpy as np

    from cosim.design.observer_model import observer_model
    from cosim.design.prediction import taylor_expm

    poles = np.asarray(d.poles)
    model = observer_model(d.params, d.settings.structure)
    L = np.asarray(d.L)
    if d.discrete:
        ts = d.sample_time
        phi = taylor_expm(model.A * ts)
        eig = np.linalg.eigvals((np.eye(model.n) - ts * L @ model.C) @ phi)
        stable = bool(np.all(np.abs(eig) < 1.0))
    else:
        eig = np.linalg.eigvals(model.A - L @ model.C)
        stable = bool(np.all(eig.real < 0.0))
    if eig.shape != poles.shape or not _same_set(eig, poles):
        return "its poles are not those of its gain"
    if not stable:
        return "its gain is not stable"
    return _schedule_problem(d, model) if d.scheduled else None


def _schedule_problem(d: ObserverDesign, model: Any) -> str | None:
    """Why a duty schedule's gains are not a stable schedule, or None: the points are the
    settings' duties, the first gain is L, and each point's gain is stable on the prediction
    map at slope 0 and at its duty's slope (u f_c)."""
    import numpy as np

    from cosim.design.prediction import prediction_map, schedule_duties, taylor_expm

    duties = schedule_duties(d.settings.schedule_points)
    gains = np.asarray(d.schedule_L, dtype=float)
    if (gains.shape != (len(duties), model.n, 2) or not np.array_equal(d.schedule_duty, duties)
            or not np.array_equal(gains[0], np.asarray(d.L))):
        return "its duty schedule is not the one its settings ask for"
    ts, sub = d.sample_time, d.settings.predict_substep
    for u, gain in zip(duties.tolist(), gains, strict=True):
        for rho in sorted({0.0, u * d.params.f_c}):  # duty 0: one slope
            phi = prediction_map(model, ts, sub, rho, taylor_expm)
            z = np.abs(np.linalg.eigvals((np.eye(model.n) - ts * gain @ model.C) @ phi))
            if not np.all(z < 1.0):
                return f"its gain at duty {u:g} is not stable (|z| = {z.max():.6g})"
    return None


def _same_set(a: Any, b: Any, rtol: float = 1e-6) -> bool:
    """Each of ``b`` within rtol (of max(1, |z|)) of one of ``a`` (eigenvalues in any
    order)."""
    import numpy as np

    gap = np.abs(np.asarray(b)[:, None] - np.asarray(a)[None, :]).min(axis=1)
    return bool(np.all(gap <= rtol * np.maximum(1.0, np.abs(b))))


def cached_record(inputs: str, make: Callable[[], T],
                  parse: Callable[[dict[str, Any], str], T],
                  mismatch: Callable[[T], str | None] | None = None,
                  modules: tuple[str, ...] = (), refusals: Refusals | None = None) -> T:
    """The verified design record of ``inputs`` (the exact reprs of what it is made of) and
    of the design code (:data:`DESIGN_PACKAGES` and the ``modules``): from this process's
    memo, else from the cache folder under :func:`source_key` (``parse(record, path)``
    rebuilds it without verifying again; ``mismatch(record)`` says why a kept record is not
    the one asked for, and it is then removed and solved again, with a note), else ``make()``
    solves and verifies it and it is kept. ``make()``'s result has ``to_dict()``. A refusal
    of ``make()`` is remembered in ``refusals``, if given, and raised again from there."""
    memo_key = (inputs, modules)
    found = _recall(memo_key)
    if found is not None:
        return found
    if refusals is not None:
        refusals.check(memo_key)
    key = source_key(inputs, DESIGN_PACKAGES, modules)
    try:
        found = _kept_or_made(cache_dir() / "designs" / f"{key}.json", make, parse, mismatch)
    except DesignError as exc:
        if refusals is not None:
            refusals.remember(memo_key, exc)
        raise
    _memorise(memo_key, found)
    return found


def _recall(memo_key: tuple[str, tuple[str, ...]]) -> Any:
    with _MEMO_LOCK:
        found = _MEMO.get(memo_key)
        if found is not None:
            _MEMO.move_to_end(memo_key)
        return found


def _memorise(memo_key: tuple[str, tuple[str, ...]], found: Any) -> None:
    with _MEMO_LOCK:
        _MEMO[memo_key] = found
        _MEMO.move_to_end(memo_key)
        while len(_MEMO) > MAX_MEMO:
            _MEMO.popitem(last=False)


def _kept_or_made(path: Path, make: Callable[[], T],
                  parse: Callable[[dict[str, Any], str], T],
                  mismatch: Callable[[T], str | None] | None) -> T:
    """The record kept at ``path`` when it is the one asked for, else ``make()``'s, kept."""
    found = _read(path, parse)
    reason = mismatch(found) if found is not None and mismatch is not None else None
    if reason is not None:
        print(f"cosim: note: the kept design {path} was refused ({reason}); solving it "
              "again", file=sys.stderr)
        with contextlib.suppress(OSError):
            path.unlink()
        found = None
    if found is None:
        found = make()
        _write(found.to_dict(), path)  # type: ignore[attr-defined]
    return found


def design_inputs(params: Parameters, settings: Any) -> str:
    """What a quarter car's design is made of: its parameters and settings (exact reprs)."""
    return f"{params!r}\0{settings!r}"


def design_key(params: Parameters, settings: Any) -> str:
    """Hash of what a design depends on: inputs, package version, design source code."""
    return source_key(design_inputs(params, settings), DESIGN_PACKAGES)


def source_key(inputs: str, packages: tuple[str, ...], modules: tuple[str, ...] = ()) -> str:
    """Hash of a design's inputs (their exact reprs), the package version, the source of
    every module of ``packages`` (but this one, which makes no design) and of the ``modules``
    (dotted names)."""
    h = hashlib.sha256(f"{__version__}\0{inputs}".encode())
    for chunk in _sources(packages, modules):
        h.update(chunk)
    return h.hexdigest()[:32]


@functools.cache
def _sources(packages: tuple[str, ...], modules: tuple[str, ...]) -> tuple[bytes, ...]:
    """What :func:`source_key` hashes of the code, read once per process (the default FMU
    set's five designs read the same 20 files each)."""
    chunks = []
    for package in packages:
        pkg = files(package)
        for name in sorted(p.name for p in pkg.iterdir() if p.name.endswith(".py")):
            if f"{package}.{name[:-3]}" != __name__:
                chunks.append(name.encode() + b"\0" + (pkg / name).read_bytes())
    for module in modules:
        package, _, name = module.rpartition(".")
        chunks.append(module.encode() + b"\0" + (files(package) / f"{name}.py").read_bytes())
    return tuple(chunks)


def _digest(record: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


def _read(path: Path, parse: Callable[[dict[str, Any], str], T]) -> T | None:
    if not path.is_file():
        return None
    try:
        kept = json.loads(checked_json(read_text(path, MAX_KEPT_BYTES)))
        record = kept["record"]
        if kept.get("format") != CACHE_FORMAT or kept.get("sha256") != _digest(record):
            return None
        return parse(record, str(path))
    except (CosimUserError, OSError, ValueError, TypeError, KeyError):
        return None  # unreadable, altered or refused: solve again (and overwrite)


def _write(record: dict[str, Any], path: Path) -> None:
    kept = {"format": CACHE_FORMAT, "sha256": _digest(record), "record": record}
    text = json.dumps(kept, indent=1) + "\n"
    with contextlib.suppress(OutputError):  # a read-only cache costs a solve per process
        atomic_write(path, lambda fh: fh.write(text), what="a kept design")


def design_for(params: Parameters, settings: DesignSettings,
               step: float = DEFAULT_SAMPLE_TIME,
               refusals: Refusals | None = None) -> ObserverDesign:
    """The verified observer design of a parameter set and design settings, solved once per
    user and kept; a discrete design with sample_time 0 is made for ``step``. A design
    refused before to the same ``refusals`` is refused again without a solve."""
    from cosim.design import design

    s = settings.for_step(step)
    return cached_design(params, s, lambda: design(params, s), refusals)


def default_design(params_file: str | Path | None = None) -> ObserverDesign:
    """The design `cosim design` prints: the parameter file's [design] defaults."""
    from cosim.design.parameter_file import load_parameter_file

    pf = load_parameter_file(params_file)
    return design_for(pf.params, pf.design)


def default_bank(params_file: str | Path | None = None,
                 params: Parameters | None = None) -> list[ObserverDesign]:
    """The default design at each sample time of the default FMUs' bank (DEFAULT_BANK_STEPS),
    the first (1 ms) as the FMU's design_step: the parameter file's [design] settings, for
    its Table 1 values or ``params``."""
    from cosim.design.bank import DEFAULT_BANK_STEPS
    from cosim.design.parameter_file import load_parameter_file

    pf = load_parameter_file(params_file)
    p = pf.params if params is None else params
    return [design_for(p, pf.design, ts) for ts in DEFAULT_BANK_STEPS]


def car_observer_design(vehicle: Vehicle, settings: DesignSettings,
                        sensors: CarSensors | None = None,
                        step: float = DEFAULT_SAMPLE_TIME) -> CarObserverDesign:
    """The verified full-vehicle observer design of a car, settings (discrete; a sample_time
    of 0 is made for ``step``) and sensors, solved once per user and kept."""
    from cosim.design.car_model import CarSensors
    from cosim.design.car_record import CarObserverDesign

    se = sensors or CarSensors()
    settings = settings.for_step(step).for_car()

    def make() -> CarObserverDesign:
        from cosim.design.car import design_car_observer  # cvxpy on first use only

        return design_car_observer(vehicle, settings, se)

    def mismatch(d: CarObserverDesign) -> str | None:
        if d.vehicle != vehicle or d.settings != settings or d.sensors != se:
            return "its car, design settings or sensors are not the ones asked for"
        return None if 0.0 < d.radius < 1.0 else "its error dynamics do not decay"

    return cached_record(f"{vehicle!r}\0{settings!r}\0{se!r}", make,
                         lambda rec, src: CarObserverDesign.from_dict(rec, src, reverify=False),
                         mismatch, modules=("cosim.vehicle.car",))


def default_car_design(params_file: str | Path | None = None) -> CarObserverDesign:
    """The full-vehicle observer of a parameter file's car (default: the shipped one) at
    DEFAULT_SAMPLE_TIME with the production sensors and the file's design settings (the
    FMU's start values)."""
    from cosim.design.parameter_file import load_parameter_file
    from cosim.vehicle.carfile import load_car

    pf = load_parameter_file(params_file)
    return car_observer_design(load_car(pf.path), pf.design)
