"""UDP rig bridge (``cosim hil``): the observer FMU stepped on a live rig's sample stream.

The packet format (version 1) is documented in :mod:`cosim.hil.protocol`; the rig emulator
that plays a scenario to the bridge is :mod:`cosim.hil.rig_emulator`.

The bridge steps the observer FMU from the previous sample's time to each new sample's time
(any spacing). Traffic that would corrupt the estimate is dropped, counted and logged, before
it reaches the observer:

- wrong length (truncated), wrong version or kind (malformed), NaN or Inf in a field;
- a sender other than the rig: the stream is bound to the rig's source address, given with
  ``--rig HOST:PORT``, else the host and port of the first good sample; ``--rig HOST`` alone
  is the explicit choice of any port of that host;
- a value outside the observer FMU's declared input limits (implausible);
- a sequence number not above the last one (duplicated or out of order), a time not after
  the last one;
- a jump: more than ``max_seq_jump`` lost samples, or more than ``max_time_jump`` seconds
  since the last accepted sample. A single stray datagram (a seq near 2^64, a time of 1e9 s)
  is dropped; when the rig really jumped, :data:`RESYNC` consecutive samples that continue
  each other resynchronise: the observer restarts at the last of them (reply flag bit 1).

- a time beyond :data:`MAX_TIME` (1e9 s), at which a step of the observer would not
  advance it (implausible).

A sequence gap within the limit is counted as lost samples and stepped over by one longer
step (reply flag bit 0). A sample flagged "first of a stream" with a new stream id, from the
rig, is a stream switch: admitted as a jump is, after :data:`RESYNC` samples of the new stream
that continue each other, it re-initialises the observer at the last of them (a restarted
rig); a stale packet of an earlier stream is dropped as out of order. An error of the
observer FMU on one sample drops that sample only: the observer restarts at the next good
one (reply flag bit 1), and the session goes on.
"""

from __future__ import annotations

import csv
import logging
import math
import signal
import socket
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from cosim.errors import CosimUserError
from cosim.hil.protocol import (
    FLAG_FORCE,
    FLAG_GAP,
    FLAG_RESTART,
    FLAG_START,
    KIND_SAMPLE,
    MAX_DATAGRAM,
    SAMPLE,
    VERSION,
    HilError,
    Sample,
    bind_udp,
    encode_reply,
)

if TYPE_CHECKING:
    from cosim.hil.replay import ObserverStepper

_LOG_FIRST = 10  # log the first few rejections of each kind, then every 1000th
log = logging.getLogger("cosim.hil")

#: Rejection reasons, in summary order, with their summary labels.
REASONS = {
    "truncated": "truncated", "malformed": "malformed", "nan": "NaN/Inf",
    "duplicate": "duplicated", "out_of_order": "out of order", "bad_time": "time not after",
    "foreign": "from another source", "implausible": "implausible", "jump": "jumps",
    "switch": "stream switch",
    "observer": "observer errors",
}
#: Default admission limits: lost samples in one gap, and seconds between accepted samples.
MAX_SEQ_JUMP = 1000
MAX_TIME_JUMP = 1.0
#: Consecutive samples continuing each other, beyond a jump or of a new stream, that
#: resynchronise the stream (or switch to the new one).
RESYNC = 3
#: s, the latest plausible rig time: 31 years of running, where a 1 ms step still moves the
#: time by 1e9 of its ulps; at 1e308 (a hostile start) no step could advance it.
MAX_TIME = 1e9


@dataclass
class BridgeCounts:
    """What the bridge saw; ``rejected`` by reason (see REASONS)."""

    datagrams: int = 0
    accepted: int = 0
    replies: int = 0
    lost: int = 0
    gaps: int = 0
    streams: int = 0
    restarts: int = 0  # observer restarts not asked for by the rig (resync, observer error)
    send_errors: int = 0
    rejected: Counter[str] = field(default_factory=Counter)
    interrupted: bool = False  # stopped by Ctrl-C or SIGTERM (not by a limit)

    def summary(self) -> str:
        """The exit summary: every count, on three lines (four with restarts or errors)."""
        bad = ", ".join(f"{self.rejected[k]} {label}" for k, label in REASONS.items())
        return (f"hil bridge: {self.datagrams} datagrams, {self.accepted} samples accepted, "
                f"{self.replies} replies, {self.streams} stream(s)\n"
                f"  dropped   {sum(self.rejected.values())}: {bad}\n"
                f"  lost      {self.lost} samples in {self.gaps} gaps (stepped over)"
                + (f"\n  restarts  {self.restarts} (observer restarted after a jump or an "
                   "error)" if self.restarts else "")
                + (f"\n  send errors {self.send_errors}" if self.send_errors else ""))


class Bridge:
    """Sample datagrams in, reply datagrams out; the observer advances only on good samples.

    ``rig`` (host, port or None) is the only source accepted (a port of None: any port of
    the host); None binds the host and port of the first good sample. ``record`` gets every
    accepted sample, flushed row by row.
    """

    def __init__(self, stepper: ObserverStepper, record: IO[str] | None = None, *,
                 rig: tuple[str, int | None] | None = None, max_seq_jump: int = MAX_SEQ_JUMP,
                 max_time_jump: float = MAX_TIME_JUMP) -> None:
        self.stepper = stepper
        self.counts = BridgeCounts()
        self.last: Sample | None = None
        self.rig = rig
        self.max_seq_jump, self.max_time_jump = max_seq_jump, max_time_jump
        self.limits: dict[str, tuple[float, float]] = dict(getattr(stepper, "limits", {}))
        self._pending: list[Sample] = []  # samples beyond a jump that continue each other
        self._restart = False  # the observer failed: start it again at the next good sample
        self._record_fh = record
        self._record = csv.writer(record) if record is not None else None
        if self._record is not None:
            self._record.writerow(["stream", "seq", "time", "acc_s", "acc_us", "u", "F_D",
                                   "F_D_hat", "gap"])
            record.flush()

    def handle(self, data: bytes, source: tuple[str, int] | None = None) -> bytes | None:
        """Process one datagram from ``source``; the reply to send, or None when dropped.

        Nothing a datagram holds ends the session: an observer failure drops the sample."""
        self.counts.datagrams += 1
        if source is not None and not self._from_rig(source):
            return self._reject("foreign", f"a datagram from {source[0]}:{source[1]}, not "
                                f"from the rig ({self._rig_text()})")
        s = self._decode(data)
        if s is None:
            return None
        if source is not None and self.rig is None:
            self.rig = (source[0], source[1])  # the first good sample names the rig
            log.info("rig at %s:%d (only its datagrams are accepted)", *source)
        last = self.last
        if last is None:
            return self._start(s)
        if s.stream != last.stream:
            if s.start or self._switching(s):
                return self._switch(s, last)
            return self._reject("out_of_order", f"seq {s.seq} of stream {s.stream}, not the "
                                f"current stream {last.stream} (a packet of an earlier "
                                "stream, or of one that never started)")
        if s.seq < last.seq:
            return self._reject("out_of_order", f"seq {s.seq} is older than the last, "
                                f"{last.seq} (stream {s.stream})")
        if s.seq == last.seq:
            return self._reject("duplicate", f"seq {s.seq} received twice")
        if not s.time > last.time:
            return self._reject("bad_time", f"seq {s.seq}: time {s.time!r} is not after the "
                                f"last sample's {last.time!r}")
        gap = s.seq - last.seq - 1
        if gap > self.max_seq_jump or s.time - last.time > self.max_time_jump:
            return self._jump(s, last)
        self._pending = []
        if self._restart:
            return self._start(s, restart=True)
        if gap:
            self.counts.lost += gap
            self.counts.gaps += 1
            if self.counts.gaps <= _LOG_FIRST or self.counts.gaps % 1000 == 0:
                log.info("gap #%d: %d sample(s) lost before seq %d, stepping over %.3g ms",
                         self.counts.gaps, gap, s.seq, 1e3 * (s.time - last.time))
        try:
            f_hat = self.stepper.step(s.time, s.acc_s, s.acc_us, s.u)
        except CosimUserError as exc:
            return self._failed(s, exc)
        return self._accept(s, f_hat, FLAG_GAP if gap else 0)

    def _jump(self, s: Sample, last: Sample) -> bytes | None:
        """A sample too far from the last accepted one: dropped, unless it is the RESYNC-th
        of samples that continue each other (the rig really jumped)."""
        p = self._pending[-1] if self._pending else None
        if p is not None and s.stream == p.stream and s.seq == p.seq + 1 and \
                p.time < s.time <= p.time + self.max_time_jump:
            self._pending.append(s)
        else:
            self._pending = [s]
        if len(self._pending) >= RESYNC:
            self._pending = []
            log.warning("stream %d resynchronised at seq %d, t = %.6g s (after a jump from "
                        "seq %d, t = %.6g s)", s.stream, s.seq, s.time, last.seq, last.time)
            return self._start(s, restart=True)
        return self._reject("jump", f"seq {s.seq}, t = {s.time!r}: {s.seq - last.seq - 1} "
                            f"samples and {s.time - last.time:.6g} s after the last accepted "
                            f"one (limits {self.max_seq_jump} samples, {self.max_time_jump:g} "
                            "s)")

    def _switching(self, s: Sample) -> bool:
        """True when ``s`` may continue the samples of a new stream awaiting admission."""
        return bool(self._pending) and self._pending[0].start \
            and self._pending[0].stream == s.stream

    def _switch(self, s: Sample, last: Sample) -> bytes | None:
        """A new stream (a restarted rig, or a datagram posing as one): admitted as a jump
        is, after RESYNC of its samples that continue each other."""
        p = self._pending[-1] if self._switching(s) else None
        if s.start:
            self._pending = [s]
        elif p is not None and s.seq == p.seq + 1 and p.time < s.time <= \
                p.time + self.max_time_jump:
            self._pending.append(s)
        else:
            self._pending = []
            return self._reject("switch", f"stream {s.stream} seq {s.seq}: does not continue "
                                "the new stream's samples awaiting admission")
        if len(self._pending) >= RESYNC:
            self._pending = []
            log.warning("stream %d replaces stream %d at seq %d, t = %.6g s (after %d samples "
                        "that continue each other)", s.stream, last.stream, s.seq, s.time,
                        RESYNC)
            return self._start(s)
        return self._reject("switch", f"stream {s.stream} seq {s.seq}: a new stream, admitted "
                            f"after {RESYNC} samples that continue each other "
                            f"({len(self._pending)} so far; stream {last.stream} goes on "
                            "meanwhile)")

    def _start(self, s: Sample, restart: bool = False) -> bytes | None:
        if restart:
            self.counts.restarts += 1
        else:
            self.counts.streams += 1
            log.info("stream %d starts at seq %d, t = %.6g s", s.stream, s.seq, s.time)
        try:
            f_hat = self.stepper.start(s.time, s.acc_s, s.acc_us, s.u)
        except CosimUserError as exc:
            return self._failed(s, exc)
        self._restart = False
        return self._accept(s, f_hat, FLAG_RESTART if restart else 0)

    def _failed(self, s: Sample, exc: CosimUserError) -> None:
        """The observer refused a sample: drop it, restart the observer at the next one."""
        self._restart = True
        self.last = s if self.last is None else self.last
        return self._reject("observer", f"seq {s.seq}, t = {s.time!r}: {exc} (the observer "
                            "restarts at the next sample)")

    def _from_rig(self, source: tuple[str, int]) -> bool:
        return self.rig is None or (source[0] == self.rig[0]
                                    and self.rig[1] in (None, source[1]))

    def _rig_text(self) -> str:
        assert self.rig is not None
        return self.rig[0] + ("" if self.rig[1] is None else f":{self.rig[1]}")

    def _accept(self, s: Sample, f_hat: float, flags: int) -> bytes:
        self.last = s
        self.counts.accepted += 1
        if self._record is not None and self._record_fh is not None:
            self._record.writerow([s.stream, s.seq, s.time, s.acc_s, s.acc_us, s.u, s.force,
                                   f_hat, flags & FLAG_GAP])
            self._record_fh.flush()  # a killed bridge loses no accepted sample
        return encode_reply(s.stream, s.seq, s.time, f_hat, flags)

    def _decode(self, data: bytes) -> Sample | None:
        if len(data) < SAMPLE.size:
            return self._reject("truncated", f"{len(data)} bytes, a sample has {SAMPLE.size}")
        if len(data) > SAMPLE.size:
            return self._reject("malformed", f"{len(data)} bytes, a sample has {SAMPLE.size}")
        version, kind, flags, stream, seq, t, a_s, a_us, u, force = SAMPLE.unpack(data)
        if version != VERSION or kind != KIND_SAMPLE:
            return self._reject("malformed", f"version {version}, kind {kind} (expected "
                                f"version {VERSION}, kind {KIND_SAMPLE})")
        values = {"time": t, "acc_s": a_s, "acc_us": a_us, "u": u}
        if flags & FLAG_FORCE:
            values["F_D"] = force
        bad = [k for k, v in values.items() if not math.isfinite(v)]
        if bad:
            return self._reject("nan", f"seq {seq}: {bad[0]} = {values[bad[0]]!r}")
        if not abs(t) <= MAX_TIME:
            return self._reject("implausible", f"seq {seq}: time {t!r} s is beyond "
                                f"{MAX_TIME:g} s, where the observer's steps could not advance "
                                "it")
        out = [k for k, (lo, hi) in self.limits.items() if k in values
               and not lo <= values[k] <= hi]
        if out:
            lo, hi = self.limits[out[0]]
            return self._reject("implausible", f"seq {seq}: {out[0]} = {values[out[0]]!r} is "
                                f"outside the observer's limits [{lo:g}, {hi:g}]")
        force = force if flags & FLAG_FORCE else math.nan
        return Sample(seq, t, a_s, a_us, u, force, bool(flags & FLAG_START), stream)

    def _reject(self, reason: str, detail: str) -> None:
        n = self.counts.rejected[reason] = self.counts.rejected[reason] + 1
        if n <= _LOG_FIRST or n % 1000 == 0:
            more = " (further ones logged every 1000th)" if n == _LOG_FIRST else ""
            log.warning("dropped %s datagram #%d: %s%s", REASONS[reason], n, detail, more)
        return None


def serve(bridge: Bridge, listen: tuple[str, int], reply: tuple[str, int], *,
          max_packets: int | None = None, idle_timeout: float | None = None,
          duration: float | None = None, ready: Any = None) -> BridgeCounts:
    """Receive on ``listen`` until a limit, an interrupt or SIGTERM; reply to ``reply``."""
    from cosim.hil.realtime import raise_priority, restore_priority

    sock = bind_udp(listen, "--listen")
    scheduler, old_sched = raise_priority()  # blocks in recv: no busy loop at RT priority
    if ready is not None:
        ready(sock.getsockname(), scheduler)
    sock.settimeout(0.1)
    t_start = time.monotonic()
    t_last = math.inf  # the idle timeout starts with the first datagram
    old = signal.getsignal(signal.SIGTERM)
    if old in (signal.SIG_DFL, None):  # under `cosim`, SIGTERM already interrupts
        signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        while max_packets is None or bridge.counts.datagrams < max_packets:
            now = time.monotonic()
            if duration is not None and now - t_start >= duration:
                break
            if idle_timeout is not None and now - t_last >= idle_timeout:
                log.info("no datagram for %g s: stopping", idle_timeout)
                break
            try:
                data, source = sock.recvfrom(MAX_DATAGRAM)
            except TimeoutError:
                continue
            except OSError:  # an ICMP error of an earlier reply (connection refused) ...
                continue
            t_last = time.monotonic()
            out = bridge.handle(data, source)
            if out is not None:
                _send(sock, out, reply, bridge.counts)
    except KeyboardInterrupt:
        bridge.counts.interrupted = True
        log.info("interrupted: stopping")
    finally:
        if signal.getsignal(signal.SIGTERM) is _raise_interrupt:
            signal.signal(signal.SIGTERM, old if old is not None else signal.SIG_DFL)
        restore_priority(old_sched)
        sock.close()
    return bridge.counts


def _send(sock: socket.socket, data: bytes, to: tuple[str, int], counts: BridgeCounts) -> None:
    try:
        sock.sendto(data, to)
        counts.replies += 1
    except OSError as exc:
        counts.send_errors += 1
        if counts.send_errors <= _LOG_FIRST:
            log.warning("reply to %s:%d not sent (%s)", to[0], to[1], exc.strerror)


def _raise_interrupt(_signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt


def check_record(path: str | None) -> None:
    """A --record path under a file is refused before any work is done."""
    if path is None:
        return
    blocked = next((p for p in Path(path).parents if p.exists() and not p.is_dir()), None)
    if blocked is not None:
        raise HilError(f"--record {path}: cannot write ({blocked} is a file, not a folder)")


def open_record(path: str | None) -> IO[str] | None:
    """The --record CSV opened for writing (its folder made), or None without one."""
    if path is None:
        return None
    check_record(path)
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        return open(path, "w", newline="", encoding="utf-8")
    except OSError as exc:
        raise HilError(f"--record {path}: cannot write ({exc.strerror})") from None


def setup_logging(prefix: str) -> None:
    """The bridge's log lines to stderr, each after ``prefix``."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"{prefix}: %(message)s"))
    log.handlers[:] = [handler]
    log.setLevel(logging.INFO)
    log.propagate = False
