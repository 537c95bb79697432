"""The single declaration of an FMU's variables (``fmu_src/<model>/variables.toml``).

Each model folder declares its variables once: name, value reference, type, causality,
variability, initial, unit, start, min/max and description. The modelDescription.xml and the
C side (``variables.h``, ``variables.c``) are generated from the loaded, validated declaration,
so they cannot drift apart.

A parameter may take its start value from the vehicle parameter set (Table 1, loaded from
the shipped ``inove_1to5.toml``) with ``param = "m_s"`` (or ``"dC[0]"``), and any Real parameter's
start can be overridden at build time (the observer gain from a design).

A family of variables that differ only by an index is declared once: ``repeat = [first,
last]`` expands the entry into one variable per k = first ... last, with ``{k}`` in its name
and description replaced by k and value references vr, vr + 1, ... (the scheduled observer
gains ``L{k}_11``); ``repeat = { b = [2, 4], k = [1, 9] }`` repeats over two indices, b the
outer. The expanded variables are adjacent, so the C side reaches the k-th as
``R_<name of first> + (k - first)`` (two indices: ``+ (b - b0) * nk + (k - k0)``). An index
may also run over a list of names: ``repeat = { s = ["z_def_fl", "dz_b"], m = ["acc_s_fl"] }``
(the full-vehicle observer's gains ``K_<state>_<measurement>``), each name's position its
offset.

A quantity that is an array (a gain matrix, a per-corner input) is declared as one in an
``[[array]]`` table: its FMI 3.0 name, a description and its elements, the scalars declared
above, named by a template and a ``repeat`` of the same form, row-major (the last index the
fastest): ``{ name = "L", elements = "L_{i}{j}", repeat = { i = [1, 5], j = [1, 2] } }`` is
the 5 x 2 array of L_11, L_12, ..., L_52. The FMI 3.0 variant declares it as one variable with
the first element's value reference and ``<Dimension>`` elements; the FMI 2.0 variant, and the
GUID, know only the scalars.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import re
import tomllib
import uuid
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from cosim.data import fmu_src_dir
from cosim.fmu.declared import (
    ArrayDeclaration,
    DeclarationError,
    ModelDeclaration,
    Variable,
)
from cosim.vehicle.params import Parameters

#: Folder holding the C sources of the FMUs.
FMU_SRC = fmu_src_dir()

#: Model folders, in build order.
MODELS = ("pwm", "road", "qov", "sensor", "observer", "fullcar", "controller", "carobserver")

TYPES = ("Real", "Integer", "Boolean")
CAUSALITIES = ("parameter", "input", "output", "local")
VARIABILITIES = ("fixed", "tunable", "discrete", "continuous")

#: Units usable in declarations, with their SI base-unit exponents (FMI 2.0 BaseUnit).
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "Hz": {"s": -1},
    "1/m": {"m": -1},
    "1/m2": {"m": -2},
    "s/m": {"m": -1, "s": 1},
    "kg": {"kg": 1},
    "kg/s": {"kg": 1, "s": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "m3": {"m": 3},
    "kg.m2": {"kg": 1, "m": 2},
    "rad/s": {"rad": 1, "s": -1},
    "m/s3": {"m": 1, "s": -3},
    "1/s3": {"s": -3},
    "s2": {"s": 2},
    "m.s/rad": {"m": 1, "s": 1, "rad": -1},
    "m/rad": {"m": 1, "rad": -1},
    "rad.s/m": {"rad": 1, "s": 1, "m": -1},
    "rad/(m.s)": {"rad": 1, "m": -1, "s": -1},
    "N.s/rad": {"kg": 1, "m": 1, "s": -1, "rad": -1},
    "m/(s.rad)": {"m": 1, "s": -1, "rad": -1},
    "m/(s2.rad)": {"m": 1, "s": -2, "rad": -1},
}

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_KEYS = {
    "name", "vr", "type", "causality", "variability", "initial", "unit", "start", "param",
    "description", "min", "max", "saturate", "depends", "repeat",
}
_ARRAY_KEYS = {"name", "description", "elements", "repeat"}
#: Most variables one ``repeat`` entry may expand into.
MAX_REPEAT = 64


#: The shared sources of the FMI 3.0 variant only: never in an FMI 2.0 FMU, nor in its GUID.
FMI3_ONLY = ("fmi3_layer.c",)


def source_files(folder: Path, fmi: int = 2) -> list[Path]:
    """Hand-written sources of one model: FMI headers, shared layer, model.c (sorted).

    ``fmi=3`` adds the FMI 3.0 headers and layer (which compiles the FMI 2.0 layer in)."""
    files = sorted((FMU_SRC / "third_party" / "fmi2").glob("*.h"))
    if fmi == 3:
        files += sorted((FMU_SRC / "third_party" / "fmi3").glob("*.h"))
    files += [f for f in sorted((FMU_SRC / "shared").glob("*.[ch]"))
              if fmi == 3 or f.name not in FMI3_ONLY]
    files += sorted(folder.glob("*.[ch]"))
    return files


def model_guid(decl: ModelDeclaration) -> str:
    """GUID derived from the resolved declaration and the hand-written sources."""
    h = hashlib.sha256(decl.canonical().encode())
    for f in source_files(decl.folder):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=4)) + "}"


def load_declaration(
    model: str | Path,
    params: Parameters | None = None,
    starts: Mapping[str, float] | None = None,
) -> ModelDeclaration:
    """Load and validate ``fmu_src/<model>/variables.toml``.

    ``params`` supplies the Table 1 start values referenced with ``param = ...`` (default:
    :func:`cosim.vehicle.params.load_parameters`). ``starts`` overrides start values of Real
    and Integer parameters by name. Raises :class:`DeclarationError` naming the file and variable.
    """
    folder = Path(model) if isinstance(model, Path) else FMU_SRC / model
    path = folder / "variables.toml"
    src = str(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DeclarationError(f"{src}: declaration not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise DeclarationError(f"{src}: not valid TOML ({exc})") from None
    if params is None:
        from cosim.vehicle.params import load_parameters

        params = load_parameters()
    m = raw.get("model")
    if not isinstance(m, dict):
        raise DeclarationError(f"{src}: [model] table missing")
    for key in ("identifier", "description", "documentation"):
        if not isinstance(m.get(key), str) or not m[key].strip():
            raise DeclarationError(f"{src}: [model] {key} must be a non-empty string")
    if not _NAME.match(m["identifier"]):
        raise DeclarationError(f"{src}: [model] identifier {m['identifier']!r} is not a C name")
    ref = raw.get("reference", {})
    variables = tuple(_variable(src, i, e, params)
                      for i, e in _expanded(src, raw.get("variable", [])))
    if not variables:
        raise DeclarationError(f"{src}: no [[variable]] entries")
    if starts:
        variables = _override(src, variables, starts)
    decl = ModelDeclaration(
        folder=folder,
        identifier=m["identifier"],
        description=m["description"].strip(),
        documentation=m["documentation"].strip(),
        n_work_real=_count(src, m, "n_work_real"),
        n_work_integer=_count(src, m, "n_work_integer"),
        n_cache_real=_count(src, m, "n_cache_real"),
        variables=variables,
        stop_time=float(ref.get("stop_time", 1.0)),
        step_size=float(ref.get("step_size", 1e-3)),
        stimuli={k: [(float(a), float(b)) for a, b in v]
                 for k, v in ref.get("stimuli", {}).items()},
    )
    _check(src, decl)
    return replace(decl, arrays=_arrays(src, raw.get("array", []), decl))


def _expanded(src: str, entries: Any) -> list[tuple[int, dict[str, Any]]]:
    """(position, entry) of every variable, each ``repeat`` entry expanded into its family."""
    if not isinstance(entries, list):
        raise DeclarationError(f"{src}: [[variable]] must be an array of tables")
    out: list[tuple[int, dict[str, Any]]] = []
    for i, e in enumerate(entries):
        if not isinstance(e, dict):
            raise DeclarationError(f"{src}: variable #{i + 1} is not a table")
        if "repeat" not in e:
            out.append((i, e))
            continue
        where = f"{src}: variable #{i + 1} ({e.get('name')!r})"
        ranges = _ranges(where, e["repeat"])
        name, desc, vr = e.get("name"), e.get("description"), e.get("vr")
        if not (isinstance(name, str) and all("{" + k + "}" in name for k in ranges)
                and isinstance(desc, str)):
            raise DeclarationError(f"{where}: a repeated name must hold "
                                   f"{' and '.join('{' + k + '}' for k in ranges)} (and the "
                                   "entry a description)")
        if isinstance(vr, bool) or not isinstance(vr, int):
            raise DeclarationError(f"{where}: vr must be an integer in [0, 2^32)")
        for j, values in enumerate(itertools.product(*ranges.values())):
            one = {key: v for key, v in e.items() if key != "repeat"}
            n, dsc = name, desc
            for key, v in zip(ranges, values, strict=True):
                n, dsc = n.replace("{" + key + "}", str(v)), dsc.replace("{" + key + "}", str(v))
            one.update(name=n, description=dsc, vr=vr + j)
            out.append((i, one))
    return out


def _arrays(src: str, entries: Any, decl: ModelDeclaration) -> tuple[ArrayDeclaration, ...]:
    """The ``[[array]]`` tables: each a name, a description and its elements, scalars of one
    type, causality and variability, none in two arrays, no name taken twice."""
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise DeclarationError(f"{src}: [[array]] must be an array of tables")
    by_name = {v.name: v for v in decl.variables}
    taken: dict[str, str] = {}
    out = []
    for i, e in enumerate(entries):
        name = e.get("name")
        where = f"{src}: array #{i + 1} ({name!r})"
        if not isinstance(name, str) or not _NAME.match(name):
            raise DeclarationError(f"{where}: name must be a C identifier")
        if set(e) != _ARRAY_KEYS:
            raise DeclarationError(f"{where}: an array has exactly the keys "
                                   f"{sorted(_ARRAY_KEYS)}")
        desc, template = e["description"], e["elements"]
        ranges = _ranges(where, e["repeat"])
        if not (isinstance(desc, str) and desc.strip() and isinstance(template, str)
                and all("{" + k + "}" in template for k in ranges)):
            raise DeclarationError(f"{where}: elements must be a name holding "
                                   f"{' and '.join('{' + k + '}' for k in ranges)}, and the "
                                   "description a non-empty string")
        elements = []
        for values in itertools.product(*ranges.values()):
            n = template
            for key, v in zip(ranges, values, strict=True):
                n = n.replace("{" + key + "}", str(v))
            elements.append(n)
        for n in elements:
            if n not in by_name:
                raise DeclarationError(f"{where}: element {n} is not a declared variable")
            if n in taken:
                raise DeclarationError(f"{where}: element {n} is already in array {taken[n]}")
            taken[n] = name
        first = by_name[elements[0]]
        for n in elements:
            v = by_name[n]
            if (v.type, v.causality, v.variability) != (first.type, first.causality,
                                                        first.variability):
                raise DeclarationError(f"{where}: element {n} is a {v.variability} "
                                       f"{v.type} {v.causality}, {first.name} a "
                                       f"{first.variability} {first.type} {first.causality}: "
                                       "the elements of an array are alike")
        out.append(ArrayDeclaration(name=name, description=desc.strip(),
                                    shape=tuple(len(r) for r in ranges.values()),
                                    elements=tuple(elements)))
    names = [a.name for a in out] + [v.name for v in decl.variables if v.name not in taken]
    for a in out:
        if names.count(a.name) > 1:
            raise DeclarationError(f"{src}: array {a.name}: the name is taken")
    return tuple(out)


def _ranges(where: str, rep: Any) -> dict[str, list[Any]]:
    """{placeholder: its values} of a ``repeat``: [first, last] for {k}, or a table of such
    ranges or of name lists by placeholder, the first the outermost."""
    table = {"k": rep} if isinstance(rep, list) else rep
    if not isinstance(table, dict) or not table:
        raise DeclarationError(f"{where}: repeat must be [first, last] or a table of them")
    out: dict[str, list[Any]] = {}
    for key, r in table.items():
        if not _NAME.match(key):
            raise DeclarationError(f"{where}: repeat placeholder {key!r} is not a name")
        if (isinstance(r, list) and 0 < len(r) <= MAX_REPEAT
                and all(isinstance(v, str) and _NAME.match(v) for v in r)
                and len(set(r)) == len(r)):
            out[key] = list(r)
            continue
        if not (isinstance(r, list) and len(r) == 2
                and all(isinstance(k, int) and not isinstance(k, bool) for k in r)
                and 0 <= r[0] <= r[1] < r[0] + MAX_REPEAT):
            raise DeclarationError(f"{where}: repeat {key} must be [first, last], integers "
                                   f"with 0 <= first <= last < first + {MAX_REPEAT}, or a "
                                   f"list of at most {MAX_REPEAT} distinct names")
        out[key] = list(range(r[0], r[1] + 1))
    return out


def _count(src: str, m: dict[str, Any], key: str) -> int:
    n = m.get(key, 0)
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise DeclarationError(f"{src}: [model] {key} must be an integer >= 0")
    return n


def _variable(src: str, i: int, e: dict[str, Any], params: Parameters) -> Variable:
    name = e.get("name")
    where = f"{src}: variable #{i + 1} ({name!r})"
    if not isinstance(name, str) or not _NAME.match(name):
        raise DeclarationError(f"{where}: name must be a C identifier")
    extra = set(e) - _KEYS
    if extra:
        raise DeclarationError(f"{where}: unknown keys {sorted(extra)}")
    if "initial" in e:
        raise DeclarationError(f"{where}: initial is derived from causality; do not declare it")
    typ, caus, var = e.get("type"), e.get("causality"), e.get("variability")
    if typ not in TYPES:
        raise DeclarationError(f"{where}: type must be one of {TYPES}")
    if caus not in CAUSALITIES:
        raise DeclarationError(f"{where}: causality must be one of {CAUSALITIES}")
    if var not in VARIABILITIES:
        raise DeclarationError(f"{where}: variability must be one of {VARIABILITIES}")
    vr = e.get("vr")
    if isinstance(vr, bool) or not isinstance(vr, int) or not 0 <= vr < 2**32:
        raise DeclarationError(f"{where}: vr must be an integer in [0, 2^32)")
    desc = e.get("description")
    if not isinstance(desc, str) or not desc.strip():
        raise DeclarationError(f"{where}: description missing")
    start = e.get("start")
    param = e.get("param")
    if param is not None:
        if start is not None:
            raise DeclarationError(f"{where}: give start or param, not both")
        start = _param_value(where, params, param)
    depends = e.get("depends")
    return Variable(
        name=name, vr=vr, type=typ, causality=caus, variability=var, description=desc.strip(),
        unit=e.get("unit"), start=start, min=e.get("min"), max=e.get("max"),
        saturate=bool(e.get("saturate", False)),
        depends=tuple(depends) if depends is not None else None, param=param,
    )


def _param_value(where: str, params: Parameters, ref: str) -> float:
    m = re.match(r"^([A-Za-z_]\w*)(?:\[(\d+)\])?$", ref)
    if m is None or not hasattr(params, m.group(1)):
        raise DeclarationError(f"{where}: param {ref!r} is not a field of Parameters")
    value = getattr(params, m.group(1))
    if m.group(2) is not None:
        value = value[int(m.group(2))]
    return float(value)


def _override(
    src: str, variables: tuple[Variable, ...], starts: Mapping[str, float]
) -> tuple[Variable, ...]:
    names = {v.name: v for v in variables}
    for key, value in starts.items():
        v = names.get(key)
        if v is None or v.causality != "parameter" or v.type not in ("Real", "Integer"):
            raise DeclarationError(f"{src}: start override {key!r} is not a Real or Integer "
                                   "parameter")
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
            float(value)
        ):
            raise DeclarationError(f"{src}: start override {key} = {value!r} is not finite")
        if v.type == "Integer" and (float(value) != int(value) or not -(2**31) <= value < 2**31):
            raise DeclarationError(f"{src}: start override {key} = {value!r} is not a 32-bit "
                                   "integer")

    def start(v: Variable) -> float | int:
        value = starts[v.name]
        return int(value) if v.type == "Integer" else float(value)

    return tuple(
        replace(v, start=start(v), param=None) if v.name in starts else v for v in variables
    )


def _check(src: str, decl: ModelDeclaration) -> None:
    seen_names: set[str] = set()
    seen_vr: set[tuple[str, int]] = set()
    inputs = {v.name for v in decl.of("input")}
    for v in decl.variables:
        where = f"{src}: variable {v.name}"
        if v.name in seen_names:
            raise DeclarationError(f"{where}: duplicate name")
        seen_names.add(v.name)
        if (v.type, v.vr) in seen_vr:
            raise DeclarationError(f"{where}: duplicate {v.type} value reference {v.vr}")
        seen_vr.add((v.type, v.vr))
        if v.type == "Real":
            if v.unit not in UNITS:
                raise DeclarationError(f"{where}: unit {v.unit!r} unknown; known: {list(UNITS)}")
        else:
            if v.unit is not None:
                raise DeclarationError(f"{where}: only Real variables have a unit")
            if v.variability == "continuous":
                raise DeclarationError(f"{where}: {v.type} variables cannot be continuous")
        if v.causality == "parameter" and v.variability not in ("fixed", "tunable"):
            raise DeclarationError(f"{where}: a parameter is fixed or tunable")
        if v.causality != "parameter" and v.variability in ("fixed", "tunable"):
            raise DeclarationError(f"{where}: only parameters are fixed or tunable")
        needs_start = v.causality in ("parameter", "input")
        if needs_start and v.start is None:
            raise DeclarationError(f"{where}: a {v.causality} needs a start value")
        if v.causality == "output" and v.start is not None:
            raise DeclarationError(f"{where}: outputs are calculated and have no start")
        _check_limits(where, v)
        if v.start is not None:
            _check_start(where, v)
        if v.saturate and (v.causality != "input" or v.min is None or v.max is None):
            raise DeclarationError(f"{where}: saturate needs an input with min and max")
        if v.depends is not None:
            if v.causality != "output":
                raise DeclarationError(f"{where}: depends is for outputs only")
            bad = [d for d in v.depends if d not in inputs]
            if bad:
                raise DeclarationError(f"{where}: depends on unknown inputs {bad}")
    for name in decl.stimuli:
        if name not in inputs:
            raise DeclarationError(f"{src}: [reference.stimuli] {name} is not an input")


def _check_limits(where: str, v: Variable) -> None:
    """min/max: finite numbers of the variable's type, min <= max. For an input they are its
    plausibility limits (the FMU refuses a value beyond them unless ``saturate``); for a
    parameter they are checked with the model's own rules at initialization."""
    for key, bound in (("min", v.min), ("max", v.max)):
        if bound is None:
            continue
        if v.type == "Boolean":
            raise DeclarationError(f"{where}: a Boolean has no {key}")
        if isinstance(bound, bool) or not isinstance(bound, int | float) or not math.isfinite(
                bound) or (v.type == "Integer" and not isinstance(bound, int)):
            raise DeclarationError(f"{where}: {key} must be a finite {v.type} value")
        if v.type == "Integer" and not -(2**31) <= bound < 2**31:
            raise DeclarationError(f"{where}: {key} must be a 32-bit integer")
    if v.min is not None and v.max is not None and v.min > v.max:
        raise DeclarationError(f"{where}: min {v.min} > max {v.max}")


def _check_start(where: str, v: Variable) -> None:
    s = v.start
    if v.type == "Real":
        if isinstance(s, bool) or not isinstance(s, int | float) or not math.isfinite(s):
            raise DeclarationError(f"{where}: start must be a finite number")
    elif v.type == "Integer":
        if isinstance(s, bool) or not isinstance(s, int) or not -(2**31) <= s < 2**31:
            raise DeclarationError(f"{where}: start must be a 32-bit integer")
    elif not isinstance(s, bool):
        raise DeclarationError(f"{where}: start must be true or false")
    lo = -math.inf if v.min is None else v.min
    hi = math.inf if v.max is None else v.max
    if not lo <= float(s) <= hi:
        raise DeclarationError(f"{where}: start {s} outside [min, max] = [{lo}, {hi}]")
