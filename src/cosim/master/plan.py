"""The stepping plan of a system (:class:`Plan`): the instances' order (Gauss-Seidel's
topological order, cycles named), the columns' layout, and the macro step as straight-line
Python or as the compiled loop's table; the result buffer."""

from __future__ import annotations

import ctypes
import itertools
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from cosim.master import native
from cosim.master.fmi_versions import LOOP_FUNCTIONS
from cosim.master.instance import Instance
from cosim.master.results import SimulationResult
from cosim.master.system import Connection, CosimError, System, SystemDefinitionError


class Plan:
    """Order, value references, buffers and copies of one system under one algorithm."""

    def __init__(self, system: System, slaves: list[Instance], algorithm: str) -> None:
        by_name = {s.name: s for s in slaves}
        if len(by_name) != len(slaves):
            raise SystemDefinitionError("instance names must be unique")
        for c in system.connections:
            for inst in (c.src, c.dst):
                if inst not in by_name:
                    raise SystemDefinitionError(f"connection {c}: no instance named {inst!r}")
            by_name[c.src].variable(c.src_var, ("output",), f"connection {c}")
            by_name[c.dst].variable(c.dst_var, ("input",), f"connection {c}")
        drivers: dict[tuple[str, str], Connection] = {}
        for c in system.connections:
            if (c.dst, c.dst_var) in drivers:
                raise SystemDefinitionError(
                    f"input {c.dst}.{c.dst_var} is driven twice "
                    f"({drivers[c.dst, c.dst_var]} and {c})"
                )
            drivers[c.dst, c.dst_var] = c
        self.order = _order(slaves, system.connections, algorithm)
        gets: dict[str, list[str]] = {s.name: [] for s in slaves}
        for c in system.connections:
            if c.src_var not in gets[c.src]:
                gets[c.src].append(c.src_var)
        for rec in system.record:
            inst, _, var = rec.partition(".")
            if inst not in by_name or not var:
                raise SystemDefinitionError(
                    f"recorded variable {rec!r}: no instance named {inst!r}"
                )
            by_name[inst].variable(
                var,
                ("output", "local", "parameter", "calculatedParameter", "input"),
                f"record {rec}",
            )
            if var not in gets[inst]:
                gets[inst].append(var)
        self.columns = ["time"]
        self.offset: dict[str, int] = {}
        layout = _layout(self.order, gets, system.connections)
        outs = {s.name: variables for s, variables in layout}  # fmi2GetReal order = columns
        for s, variables in layout:
            for var in variables:
                self.offset[f"{s.name}.{var}"] = len(self.columns)
                self.columns.append(f"{s.name}.{var}")
        self.n_cols = len(self.columns)
        self.record = list(system.record)
        self._keep = [self.columns.index(r) for r in self.record]
        position = {s.name: i for i, s in enumerate(self.order)}
        by_name = {s.name: s for s in self.order}
        self.steps: list[_Step] = []
        for s in self.order:
            ins = [c for c in system.connections if c.dst == s.name]
            # where each input's value is read: (from the t_k+1 row?, column)
            src = [(algorithm == "gauss-seidel" and position[c.src] < position[s.name],
                    self.offset[f"{c.src}.{c.src_var}"]) for c in ins]
            self.steps.append(self._step(s, ins, src, outs[s.name], by_name))
        self.step_source = ""

    def _step(self, s: Instance, ins: list[Connection], src: list[tuple[bool, int]],
              outs: list[str], by_name: Mapping[str, Instance]) -> _Step:
        """The step record of one instance. When the source values of its inputs are adjacent
        in one scratch row, fmi2SetReal reads them in place (value references in that order);
        otherwise they are copied to a staging array first."""
        direct = len(set(src)) == len(src) and len({newer for newer, _ in src}) <= 1 and (
            not src or max(src)[1] - min(src)[1] == len(src) - 1
        )
        if direct:
            ins = [c for _, c in sorted(zip(src, ins, strict=True), key=lambda x: x[0])]
            src = sorted(src)
        in_vr = (ctypes.c_uint * max(len(ins), 1))(*(s.vr(c.dst_var) for c in ins))
        out_vr = (ctypes.c_uint * max(len(outs), 1))(*(s.vr(v) for v in outs))
        return _Step(
            slave=s,
            in_vr=in_vr,
            in_buf=(ctypes.c_double * max(len(ins), 1))(),
            sources=tuple(src),
            direct=direct,
            out_vr=out_vr,
            n_out=len(outs),
            out_col=self.offset[f"{s.name}.{outs[0]}"] if outs else 0,
            init_inputs=tuple((s.vr(c.dst_var), by_name[c.src], by_name[c.src].vr(c.src_var))
                              for c in ins),
        )

    def compile_steps(
        self, buf: np.ndarray, start: float, h: float, done: list[int]
    ) -> Callable[[int, int], None]:
        """Macro steps k0 ... k1 - 1 of this plan as straight-line Python: ``run(k0, k1)``.

        Per instance at most one fmi2SetReal, one fmi2DoStep and one fmi2GetReal, with no
        inner loops, tuple unpacking or attribute lookups per step. The FMUs read and write
        two fixed scratch rows (values at t_k and at t_k+1, swapping roles every step), so
        every argument of every call is a ctypes object made once: ctypes then converts
        nothing per call (0.4 instead of 0.7 us a call). After step k the t_k+1 row is
        copied into buffer row k + 1. ``done[0]`` is the last complete row: k1 after a call,
        k when an exception (an FMU error, an interrupt) leaves step k. The source is kept in
        ``step_source``.
        """
        ncols = self.n_cols
        scratch = np.zeros((2, ncols))
        scratch[0] = buf[0]  # the values at t_0: row k & 1 holds t_k during step k
        sbase, row_bytes = scratch.ctypes.data, ncols * 8
        env: dict[str, Any] = {
            "flat": memoryview(buf).cast("B").cast("d"), "h": h, "start": start,
            "done": done, "scratch": scratch, "tc": ctypes.c_double(start),
            "hc": ctypes.c_double(h),
            "mv0": memoryview(scratch[0]).cast("B").cast("d"),
            "mv1": memoryview(scratch[1]).cast("B").cast("d"),
        }
        bodies: list[list[str]] = [[], []]
        for i, st in enumerate(self.steps):
            sl = st.slave
            b = sl.binding
            n_in = len(st.sources)
            env.update({
                f"sl{i}": sl, f"set{i}": sl.set_real, f"do{i}": sl.do_step,
                f"get{i}": sl.get_real, f"ib{i}": st.in_buf, f"c{i}": sl.component,
                f"ivr{i}": st.in_vr, f"nin{i}": ctypes.c_size_t(n_in), f"ovr{i}": st.out_vr,
                f"nout{i}": ctypes.c_size_t(st.n_out), **b.LOOP_ENV,
            })
            # FMI 3.0's set and get take the count again after the values (nValues: scalars)
            in_tail, out_tail = (f", nin{i}", f", nout{i}") if b.COUNT_TWICE else ("", "")
            # elements of FMI 3.0 arrays among the inputs or outputs: the whole arrays are
            # set from (got into) a staging array, the elements at their positions in it
            req_in = sl.request(list(st.in_vr)[:n_in]) if n_in else None
            req_out = sl.request(list(st.out_vr)[:st.n_out]) if st.n_out else None
            if req_in is not None:
                refs, nv, in_pos = req_in
                sb = (ctypes.c_double * nv)(*sl.get_reals_as_is(refs, nv))
                env.update({f"ivr{i}": (ctypes.c_uint * len(refs))(*refs),
                            f"nin{i}": ctypes.c_size_t(len(refs)), f"sb{i}": sb,
                            f"niv{i}": ctypes.c_size_t(nv)})
                in_tail = f", niv{i}"
            if req_out is not None:
                refs, nv, out_pos = req_out
                env.update({f"ovr{i}": (ctypes.c_uint * len(refs))(*refs),
                            f"nout{i}": ctypes.c_size_t(len(refs)),
                            f"gb{i}": (ctypes.c_double * nv)(), f"nov{i}": ctypes.c_size_t(nv)})
                out_tail = f", nov{i}"
            set_fn, do_fn, get_fn = (b.name(role) for role in LOOP_FUNCTIONS)
            for p, body in enumerate(bodies):  # p: parity of k, the row holding t_k
                def row(newer: bool, p: int = p) -> int:
                    return 1 - p if newer else p

                if req_in is not None:
                    body += [f"sb{i}[{q}] = mv{row(newer)}[{col}]"
                             for q, (newer, col) in zip(in_pos, st.sources, strict=True)]
                    env[f"iad{i}_{p}"] = ctypes.c_void_p(ctypes.addressof(env[f"sb{i}"]))
                elif st.direct and n_in:
                    newer, col = st.sources[0]
                    env[f"iad{i}_{p}"] = ctypes.c_void_p(sbase + row(newer) * row_bytes + col * 8)
                elif n_in:
                    body += [f"ib{i}[{j}] = mv{row(newer)}[{col}]"
                             for j, (newer, col) in enumerate(st.sources)]
                    env[f"iad{i}_{p}"] = ctypes.c_void_p(ctypes.addressof(st.in_buf))
                if n_in:
                    body += [f"s = set{i}(c{i}, ivr{i}, nin{i}, iad{i}_{p}{in_tail})",
                             f"if s: sl{i}.check('{set_fn}', s, t)"]
                body += [f"s = do{i}(c{i}, tc, hc, {b.DO_STEP_TAIL})",
                         f"if s: sl{i}.check('{do_fn}', s, t)"]
                if st.n_out:
                    env[f"oad{i}_{p}"] = ctypes.c_void_p(
                        sbase + (1 - p) * row_bytes + st.out_col * 8)
                    if req_out is not None:
                        env[f"oad{i}_{p}"] = ctypes.c_void_p(ctypes.addressof(env[f"gb{i}"]))
                    body += [f"s = get{i}(c{i}, ovr{i}, nout{i}, oad{i}_{p}{out_tail})",
                             f"if s: sl{i}.check('{get_fn}', s, t + h)"]
                    if req_out is not None:
                        body += [f"mv{1 - p}[{st.out_col + j}] = gb{i}[{q}]"
                                 for j, q in enumerate(out_pos)]
        for p, body in enumerate(bodies):
            body += [f"mv{1 - p}[0] = start + (k + 1) * h",
                     f"flat[(k + 1) * {ncols}:(k + 2) * {ncols}] = mv{1 - p}"]
        self.step_source = (
            "def run(k0, k1):\n    k = k0\n    try:\n        for k in range(k0, k1):\n"
            "            t = start + k * h\n            tc.value = t\n            if k & 1:\n"
            + "".join(f"                {line}\n" for line in bodies[1])
            + "            else:\n"
            + "".join(f"                {line}\n" for line in bodies[0])
            + "    except BaseException:\n        done[0] = k\n        raise\n"
            + "    done[0] = k1\n"
        )
        factory = f"def _factory({', '.join(env)}):\n" + "".join(
            f"    {line}\n" for line in self.step_source.splitlines()) + "    return run\n"
        namespace: dict[str, Any] = {}
        # only integers and our own identifiers reach the generated source
        exec(compile(factory, "<cosim step plan>", "exec"), namespace)
        return namespace["_factory"](**env)

    def native_steps(
        self, buf: np.ndarray, start: float, h: float, done: list[int]
    ) -> Callable[[int, int], None]:
        """Macro steps k0 ... k1 - 1 in the compiled loop: ``run(k0, k1)``, the contract of
        :meth:`compile_steps` (``done[0]`` and :class:`CosimError` on a failing call)."""
        lib = native.library()
        if lib is None:
            raise CosimError("the compiled stepping loop cannot be built (no C compiler?)")
        ncols = self.n_cols
        plans = [native.InstancePlan(
            component=st.slave.component.value or 0, **st.slave.functions,
            in_vr=tuple(st.in_vr)[:len(st.sources)],
            in_src=tuple(newer * ncols + col for newer, col in st.sources),
            out_vr=tuple(st.out_vr)[:st.n_out], out_at=ncols + st.out_col,
            version=st.slave.version,
            set_map=_array_map(st.slave, tuple(st.in_vr)[:len(st.sources)], True),
            get_map=_array_map(st.slave, tuple(st.out_vr)[:st.n_out], False),
        ) for st in self.steps]
        steps = native.NativeSteps(lib, plans, buf, start, h)
        by_index = [st.slave for st in self.steps]

        def run(k0: int, k1: int) -> None:
            try:
                failure = steps(k0, k1)
            finally:  # also when Ctrl-C lands just before or after the call
                done[0] = steps.reached
            if failure is not None:
                t = start + failure.k * h
                slave = by_index[failure.instance]
                slave.check(slave.binding.name(failure.role), failure.status,
                            t + h if failure.role == "get_real" else t)

        return run

    def initialise(self, system: System) -> None:
        """Setup, parameters, initialization mode with inputs propagated in order, exit."""
        t = system.start
        for s in self.order:
            s.setup(t, system.stop)
        for st in self.steps:
            s = st.slave
            for dst_vr, src, src_vr in st.init_inputs:
                s.set_reals([dst_vr], src.get_reals([src_vr], t), t)
            s.exit_init(t)

    def get_all(self, buf: np.ndarray, t: float) -> None:
        """Row 0 of ``buf``: the outputs after initialisation, at time t."""
        buf[0, 0] = t
        for st in self.steps:
            if st.n_out:
                st.slave.get_into(st.out_vr, st.n_out, buf.ctypes.data + st.out_col * 8, t)

    def result(
        self, buf: np.ndarray, k_done: int, algorithm: str, wall: float, complete: bool
    ) -> SimulationResult:
        rows = buf[: max(k_done, -1) + 1]
        # the buffer itself, viewed as structured rows of the kept columns (no copy: one
        # table in memory, the buffer's row of every column the master reads)
        names = ("time", *self.record)
        dtype = np.dtype({"names": list(names), "formats": ["f8"] * len(names),
                          "offsets": [8 * c for c in (0, *self._keep)],
                          "itemsize": 8 * rows.shape[1]})
        data = np.ndarray(shape=(rows.shape[0],), dtype=dtype, buffer=rows)
        return SimulationResult(
            data=data, algorithm=algorithm, wall_time=wall, complete=complete, steps=max(k_done, 0)
        )


def _array_map(s: Instance, vrs: tuple[int, ...], staged: bool) -> native.ArrayMap | None:
    """The compiled loop's map of the values ``vrs`` of an FMI 3.0 instance that are
    elements of arrays (None when none is); ``staged``: start from the arrays' values now
    (inputs: the elements not connected keep them)."""
    req = s.request(vrs) if vrs else None
    if req is None:
        return None
    refs, n, pos = req
    start = tuple(s.get_reals_as_is(refs, n)) if staged else (0.0,) * n
    return native.ArrayMap(vr3=refs, n_values=n, pos=pos, start=start)


class _Step(NamedTuple):
    """What one instance does in a macro step."""

    slave: Instance
    in_vr: Any  # c_uint array: input value references, in the order the values are read
    in_buf: Any  # c_double array: staging of the input values when they are not adjacent
    sources: tuple[tuple[bool, int], ...]  # per input: (read from the t_k+1 row?, column)
    direct: bool  # the sources are adjacent in one row: fmi2SetReal reads them in place
    out_vr: Any  # c_uint array: output value references, in column order
    n_out: int
    out_col: int  # column of the first output
    init_inputs: tuple[tuple[int, Instance, int], ...]  # (input vr, source slave, source vr)

    @property
    def copies(self) -> tuple[tuple[int, tuple[bool, int]], ...]:
        """(staging index, source) of the inputs copied before fmi2SetReal (none if direct)."""
        return () if self.direct else tuple(enumerate(self.sources))


def _layout(
    order: list[Instance], gets: Mapping[str, list[str]], connections: Sequence[Connection]
) -> list[tuple[Instance, list[str]]]:
    """Buffer columns: instance blocks and, in each, the variables, chosen so that the
    source values of as many instances' inputs as possible are adjacent (fmi2SetReal then
    reads them in place). Tries every block order for up to 6 instances, else keeps ``order``.
    """
    groups = [
        frozenset((c.src, c.src_var) for c in connections if c.dst == s.name) for s in order
    ]
    groups = [g for g in groups if len(g) > 1]
    perms = itertools.permutations(order) if len(order) <= 6 else iter([tuple(order)])
    best: list[tuple[Instance, list[str]]] = [(s, list(gets[s.name])) for s in order]
    best_score = -1
    for perm in perms:
        layout = [
            (s, _block(s.name, gets[s.name], groups, perm[i - 1].name if i else None,
                       perm[i + 1].name if i + 1 < len(perm) else None))
            for i, s in enumerate(perm)
        ]
        position = {(s.name, v): j for j, (s, v) in enumerate(
            (s, v) for s, variables in layout for v in variables)}
        score = sum(
            max(position[x] for x in g) - min(position[x] for x in g) == len(g) - 1
            for g in groups
        )
        if score > best_score:
            best, best_score = layout, score
        if score == len(groups):
            break
    return best


def _block(
    name: str, variables: list[str], groups: list[frozenset[tuple[str, str]]],
    prev: str | None, nxt: str | None
) -> list[str]:
    """Variables of one instance block: those shared with the previous block first, then
    groups within the block, then unconnected ones, then those shared with the next block."""

    def key(var: str) -> tuple[int, int]:
        ranks = [(0 if any(i == prev for i, _ in g) else 3 if any(i == nxt for i, _ in g)
                  else 1, k) for k, g in enumerate(groups) if (name, var) in g]
        return min(ranks) if ranks else (2, 0)

    return sorted(variables, key=key)


def _order(slaves: list[Instance], connections: Sequence[Connection], algorithm: str
           ) -> list[Instance]:
    """Topological order (Kahn, stable in declaration order); a cycle is named. Under
    Gauss-Seidel a cycle is first broken at the instances without direct feedthrough."""
    names = [s.name for s in slaves]
    out = _kahn(names, connections)
    if len(out) < len(names) and algorithm != "jacobi":
        cut = {s.name for s in slaves if not _feeds_through(s.md)}
        out = _kahn(names, [c for c in connections if c.dst not in cut])
    if len(out) < len(names):
        if algorithm == "jacobi":
            out += [n for n in names if n not in out]
        else:
            succ = _successors(names, connections)
            cycle = _find_cycle(succ, [n for n in names if n not in out])
            raise SystemDefinitionError(
                "algebraic loop: Gauss-Seidel needs an acyclic connection graph, but "
                f"{' -> '.join(cycle)} is a cycle (use the jacobi algorithm)"
            )
    return [next(s for s in slaves if s.name == n) for n in out]


def _feeds_through(md: Any) -> bool:
    """False when no output of the model description depends on an input (ModelStructure
    dependencies all empty): its outputs at t_k do not move with its inputs at t_k."""
    outputs = md.outputs or []
    return not outputs or any(u.dependencies is None or len(u.dependencies) > 0
                              for u in outputs)


def _successors(names: list[str], connections: Sequence[Connection]) -> dict[str, set[str]]:
    succ: dict[str, set[str]] = {n: set() for n in names}
    for c in connections:
        if c.src != c.dst:
            succ[c.src].add(c.dst)
    return succ


def _kahn(names: list[str], connections: Sequence[Connection]) -> list[str]:
    succ = _successors(names, connections)
    indeg = {n: 0 for n in names}
    for n in names:
        for m in succ[n]:
            indeg[m] += 1
    ready = [n for n in names if indeg[n] == 0]
    out: list[str] = []
    while ready:
        n = ready.pop(0)
        out.append(n)
        for m in sorted(succ[n], key=names.index):
            indeg[m] -= 1
            if indeg[m] == 0:
                ready.append(m)
    return out


def _find_cycle(succ: dict[str, set[str]], left: list[str]) -> list[str]:
    path = [left[0]]
    while True:
        nxt = sorted(m for m in succ[path[-1]] if m in left)[0]
        if nxt in path:
            return [*path[path.index(nxt) :], nxt]
        path.append(nxt)


def result_buffer(system: System, n_cols: int) -> np.ndarray:
    """The buffer of every recorded row; refused, before any allocation, when it would take
    more than half of this machine's memory."""
    rows = system.n_steps + 1
    need = rows * n_cols * 8
    try:
        have = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):  # not POSIX: numpy decides
        have = 0
    what = (f"a run from {system.start:g} to {system.stop:g} s in steps of {system.step:g} s "
            f"records {rows} rows x {n_cols} columns ({need / 2**30:.3g} GiB)")
    if have and need > have // 2:
        raise SystemDefinitionError(f"{what}: more than half of this machine's memory "
                                    f"({have / 2**30:.3g} GiB); shorten it or lengthen the step")
    try:
        return np.zeros((rows, n_cols))
    except MemoryError:
        raise SystemDefinitionError(f"{what}: out of memory") from None
