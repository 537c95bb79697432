"""Rig emulator (``cosim rig-emulator``): a scenario's plant played over UDP to ``cosim hil``.

The scenario's road, PWM and plant FMUs run offline; their samples are sent in real time in
the packet format of :mod:`cosim.hil.protocol`, optionally with injected faults, and the
returned estimate is scored (ESR, NRMSE) with the round-trip latency.
"""

from __future__ import annotations

import math
import os
import select
import socket
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cosim.data.output import write_text
from cosim.hil.protocol import (
    MAX_DATAGRAM,
    SAMPLE,
    HilError,
    Sample,
    bind_udp,
    decode_reply,
    encode_sample,
)

if TYPE_CHECKING:
    from cosim.experiments.scenario import Scenario
    from cosim.hil.realtime import LatenessStats


def rig_samples(scenario: Scenario, fmus: dict[str, Path]) -> np.ndarray:
    """The scenario's road, PWM and plant FMUs run offline: time, acc_s, acc_us, u, F_D.

    These are the values the observer receives in the 4-FMU run (Gauss-Seidel: the sample at
    the end of each step). The plant does not depend on the observer, so computing them
    ahead of the real-time playback gives the same stream as stepping the plant live.
    """
    from cosim.experiments.experiment import CONNECTIONS
    from cosim.master import Component, CoSimulation, System

    system = System.build(
        [Component("road", fmus["road"], scenario.road),
         Component("pwm", fmus["pwm"], scenario.pwm),
         Component("plant", fmus["qov"], scenario.plant)],
        [c for c in CONNECTIONS if "observer." not in c],
        ("plant.acc_s", "plant.acc_us", "pwm.u", "plant.F_D"),
        start=0.0, stop=scenario.duration, step=scenario.step)
    with CoSimulation(system) as cosim:
        res = cosim.run(progress=False)
    out = np.zeros(len(res.data), dtype=[(n, "f8") for n in ("time", "acc_s", "acc_us",
                                                             "u", "F_D")])
    out["time"] = res["time"]
    for name, col in (("acc_s", "plant.acc_s"), ("acc_us", "plant.acc_us"), ("u", "pwm.u"),
                      ("F_D", "plant.F_D")):
        out[name] = res[col]
    return out


#: Faults the emulator injects with ``--faults``, one every FAULT_EVERY samples, in turn.
FAULTS = ("truncated", "malformed", "duplicate", "nan", "lost", "out_of_order")
FAULT_EVERY = 50


def send_plan(samples: np.ndarray, stream: int, faults: bool) -> tuple[list[list[bytes]],
                                                                          Counter[str]]:
    """Datagrams to send at each sample's slot, with the injected faults counted."""
    packets = [encode_sample(Sample(k, *(float(x) for x in row), start=k == 0, stream=stream))
               for k, row in enumerate(samples.tolist())]
    plan: list[list[bytes]] = [[p] for p in packets]
    injected: Counter[str] = Counter()
    if not faults:
        return plan, injected
    for i, k in enumerate(range(FAULT_EVERY, len(packets) - 1, FAULT_EVERY)):
        kind = FAULTS[i % len(FAULTS)]
        injected[kind] += 1
        good = packets[k]
        if kind == "truncated":
            plan[k] = [good[:SAMPLE.size // 2], good]
        elif kind == "malformed":
            plan[k] = [bytes([99]) + good[1:], good]
        elif kind == "duplicate":
            plan[k] = [good, good]
        elif kind == "nan":
            plan[k] = [_with_nan(good), good]
        elif kind == "lost":
            plan[k] = []
        else:  # out of order: k+1 goes in slot k, k in slot k+1
            plan[k], plan[k + 1] = [packets[k + 1]], [good]
    return plan, injected


def _with_nan(packet: bytes) -> bytes:
    fields = list(SAMPLE.unpack(packet))
    fields[6] = math.nan  # acc_s
    return SAMPLE.pack(*fields)


@dataclass
class EmulatorRun:
    """What the rig emulator sent and got back."""

    samples: np.ndarray
    sent: int = 0
    send_time: dict[int, float] = field(default_factory=dict)
    replies: dict[int, tuple[float, float]] = field(default_factory=dict)  # seq -> (F_hat, rtt)
    injected: Counter[str] = field(default_factory=Counter)
    foreign: int = 0  # datagrams that were not replies to this run
    pacing: LatenessStats | None = None


class _ReplyPoller:
    """The pacer's idle function: wait on the reply socket, timestamp replies on arrival."""

    def __init__(self, sock: socket.socket, run: EmulatorRun, stream: int) -> None:
        self.sock, self.run, self.stream = sock, run, stream
        sock.setblocking(False)

    def __call__(self, timeout: float) -> None:
        end = time.perf_counter() + timeout
        while True:
            left = end - time.perf_counter()
            if left <= 0:
                return
            ready, _, _ = select.select([self.sock], [], [], left)
            if ready:
                self.drain()

    def drain(self) -> None:
        while True:
            try:
                data = self.sock.recv(MAX_DATAGRAM)
            except (BlockingIOError, ConnectionRefusedError):
                return
            now = time.perf_counter()
            reply = decode_reply(data)
            sent = self.run.send_time.get(reply[1]) if reply else None
            if reply is None or reply[0] != self.stream or sent is None:
                self.run.foreign += 1
                continue
            self.run.replies[reply[1]] = (reply[3], now - sent)


def emulate(samples: np.ndarray, step: float, to: tuple[str, int], listen: tuple[str, int],
            *, factor: float = 1.0, faults: bool = False, wait: float = 1.0) -> EmulatorRun:
    """Send the samples in real time (one per step / factor) and collect the replies."""
    from cosim.hil.realtime import Pacer

    stream = int.from_bytes(os.urandom(4), "little")
    run = EmulatorRun(samples)
    plan, run.injected = send_plan(samples, stream, faults)
    sock = bind_udp(listen, "--listen")
    try:
        poll = _ReplyPoller(sock, run, stream)
        pacer = Pacer(step, len(plan), factor, spin=0.0, idle=poll)
        with pacer:
            for k, datagrams in enumerate(plan):
                pacer(k, k * step)
                for d in datagrams:
                    seq = SAMPLE.unpack_from(d)[4] if len(d) == SAMPLE.size else -1
                    run.send_time.setdefault(seq, time.perf_counter())
                    _send_sample(sock, d, to)
                    run.sent += 1
                poll.drain()
        run.pacing = pacer.stats()
        _await_replies(poll, run, len(plan), wait)
    finally:
        sock.close()
    return run


def _send_sample(sock: socket.socket, data: bytes, to: tuple[str, int]) -> None:
    try:
        sock.sendto(data, to)
    except OSError as exc:
        raise HilError(f"--to {to[0]}:{to[1]}: cannot send ({exc.strerror})") from None


def _await_replies(poll: _ReplyPoller, run: EmulatorRun, n: int, wait: float) -> None:
    end = time.perf_counter() + wait
    expected = n - run.injected["lost"] - run.injected["out_of_order"]
    while len(run.replies) < expected and time.perf_counter() < end:
        poll(min(0.01, end - time.perf_counter()))


@dataclass(frozen=True)
class EmulatorScore:
    """ESR/NRMSE of the returned estimate and the round-trip latency (s)."""

    esr: float
    nrmse: float
    replies: int
    missing: int
    rtt_p50: float
    rtt_p99: float
    rtt_max: float


def score_run(run: EmulatorRun, metric_start: float) -> EmulatorScore:
    """Score the replies against the plant's force over t >= metric_start."""
    from cosim.experiments.metrics import esr, nrmse

    seqs = np.array(sorted(run.replies), dtype=int)
    if seqs.size == 0:
        raise HilError("no reply came back from the bridge (is `cosim hil` running, with "
                       "--reply set to this emulator's --listen address?)")
    f_hat = np.array([run.replies[s][0] for s in seqs])
    rtt = np.array([run.replies[s][1] for s in seqs])
    keep = run.samples["time"][seqs] >= metric_start - 1e-12
    act = run.samples["F_D"][seqs]
    p50, p99 = np.percentile(rtt, [50, 99])
    return EmulatorScore(esr(f_hat[keep], act[keep]), nrmse(f_hat[keep], act[keep]),
                         len(seqs), len(run.samples) - len(seqs), float(p50), float(p99),
                         float(rtt.max()))


def format_emulator(name: str, run: EmulatorRun, sc: EmulatorScore, metric_start: float,
                    to: tuple[str, int]) -> str:
    """The emulator's report."""
    ms = 1e3
    n = len(run.samples)
    faults = ", ".join(f"{run.injected[k]} {k}" for k in FAULTS) if run.injected else "none"
    return "\n".join([
        f"rig emulator: {name}, {n} samples to {to[0]}:{to[1]} ({run.sent} datagrams)",
        f"  injected    {faults}",
        f"  replies     {sc.replies} of {n} samples ({sc.missing} without a reply)",
        f"  ESR         {sc.esr:.6f}    (eq 20, returned estimate, t >= {metric_start:g} s)",
        f"  NRMSE       {100 * sc.nrmse:.4f} %  (eq 21)",
        f"  round trip  p50 {sc.rtt_p50 * ms:.3f} ms, p99 {sc.rtt_p99 * ms:.3f} ms, "
        f"max {sc.rtt_max * ms:.3f} ms",
        *(f"  {line}" for line in run.pacing.summary().splitlines()),
    ])


def write_json(path: str, run: EmulatorRun, sc: EmulatorScore) -> None:
    """The run's results in full precision, as the --json record."""
    import json

    record = {**sc.__dict__, "samples": len(run.samples), "sent": run.sent,
              "injected": dict(run.injected), "foreign": run.foreign,
              "pacing": vars(run.pacing)}
    write_text(path, json.dumps(record, indent=2), what="--json record")
