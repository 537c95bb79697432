"""The UDP bridge against hostile or broken traffic: implausible values, stray datagrams from
another host, huge sequence or time jumps, observer failures; records that survive a kill."""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from cosim.design import ObserverDesign
from cosim.hil.bridge import Bridge
from cosim.hil.protocol import (
    FLAG_RESTART,
    REPLY,
    SAMPLE,
    Sample,
    decode_reply,
    encode_sample,
)
from cosim.hil.replay import ObserverStepper
from rig_packets import packets, start_bridge

RIG = ("127.0.0.1", 40000)
STREAM = 11
SRC = Path(__file__).resolve().parents[1] / "src"





def _with(packet: bytes, **fields: float | int) -> bytes:
    names = ("version", "kind", "flags", "stream", "seq", "time", "acc_s", "acc_us", "u", "F_D")
    values = dict(zip(names, SAMPLE.unpack(packet), strict=True))
    values.update(fields)
    return SAMPLE.pack(*values.values())


def _feed(bridge: Bridge, datagrams: list[tuple[bytes, tuple[str, int]]]) -> dict[int, float]:
    out = {}
    for data, source in datagrams:
        reply = bridge.handle(data, source)
        if reply is not None:
            _, seq, _, f_hat = decode_reply(reply)
            out[seq] = f_hat
    return out


def _clean(fmus: dict[str, Path], design: ObserverDesign, good: list[bytes]) -> dict[int, float]:
    with ObserverStepper(fmus["observer"], design) as st:
        return _feed(Bridge(st), [(p, RIG) for p in good])


def test_implausible_values_are_dropped_and_the_estimate_goes_on(
        fmus: dict[str, Path], design: ObserverDesign, samples: np.ndarray) -> None:
    """One datagram with acc_s = 1e308 made the observer fail and `cosim hil` exit 2 with no
    summary; acc_us = 1e200 made it reply about -8.8e197 N to every later sample."""
    good = packets(samples, STREAM)
    clean = _clean(fmus, design, good)
    bad = [_with(good[40], acc_s=1e308), _with(good[41], acc_us=1e200),
           _with(good[42], u=5.0)]
    with ObserverStepper(fmus["observer"], design) as st:
        bridge = Bridge(st)
        got = _feed(bridge, [(p, RIG) for p in [*good[:40], *bad, *good[40:]]])
    assert got == clean  # the bad ones never reached the observer
    assert bridge.counts.rejected["implausible"] == 3
    assert all(abs(f) < 100 for f in got.values())


def test_an_observer_error_drops_one_sample_not_the_session(
        fmus: dict[str, Path], design: ObserverDesign, samples: np.ndarray) -> None:
    """Without the admission limits the FMU itself refuses acc_s = 1e308: that sample is
    dropped, the observer restarts at the next one (reply flag bit 1), the session goes on."""
    good = packets(samples, STREAM)
    with ObserverStepper(fmus["observer"], design) as st:
        bridge = Bridge(st)
        bridge.limits = {}  # let the bad value through to the FMU
        replies = [bridge.handle(p, RIG) for p in [*good[:40], _with(good[40], acc_s=1e308),
                                                   *good[41:]]]
    assert replies[40] is None and bridge.counts.rejected["observer"] == 1
    assert REPLY.unpack(replies[41])[2] & FLAG_RESTART
    assert all(r is not None for r in replies[41:]) and bridge.counts.restarts == 1
    assert "restarts  1" in bridge.counts.summary()


def test_only_the_rig_may_speak(fmus: dict[str, Path], design: ObserverDesign,
                                samples: np.ndarray) -> None:
    """A "first sample" with a new stream id from 127.0.0.2 took the bridge over: 0 of 20 real
    samples were answered after it."""
    good = packets(samples, STREAM)
    clean = _clean(fmus, design, good)
    intruder = encode_sample(Sample(0, 0.0, 1.0, 1.0, 0.1, math.nan, start=True, stream=999))
    feed = [(p, RIG) for p in good[:50]] + [(intruder, ("127.0.0.2", 40000))]
    feed += [(p, RIG) for p in good[50:70]]
    with ObserverStepper(fmus["observer"], design) as st:
        bridge = Bridge(st)
        got = _feed(bridge, feed)
    assert [got[k] for k in range(70)] == [clean[k] for k in range(70)]
    assert bridge.counts.rejected["foreign"] == 1 and bridge.counts.streams == 1
    with ObserverStepper(fmus["observer"], design) as st:  # --rig HOST:PORT pins the port
        bridge = Bridge(st, rig=("127.0.0.1", 40000))
        _feed(bridge, [(good[0], RIG), (good[1], ("127.0.0.1", 40001))])
    assert bridge.counts.rejected["foreign"] == 1


@pytest.mark.parametrize("stray", [{"seq": 2**64 - 2}, {"time": 1e9}])
def test_a_stray_jump_does_not_blind_the_bridge(fmus: dict[str, Path], design: ObserverDesign,
                                                samples: np.ndarray,
                                                stray: dict[str, float]) -> None:
    """One sample with seq near 2^64, or at t = 1e9, made every later sample drop."""
    good = packets(samples, STREAM)
    clean = _clean(fmus, design, good)
    feed = [*good[:60], _with(good[60], **stray), *good[60:100]]
    with ObserverStepper(fmus["observer"], design) as st:
        bridge = Bridge(st)
        got = _feed(bridge, [(p, RIG) for p in feed])
    assert [got[k] for k in range(100)] == [clean[k] for k in range(100)]
    assert bridge.counts.rejected["jump"] == 1


def test_a_real_jump_resynchronises_after_three_samples(
        fmus: dict[str, Path], design: ObserverDesign, samples: np.ndarray) -> None:
    good = packets(samples, STREAM)
    later = [_with(p, seq=SAMPLE.unpack(p)[4] + 10_000, time=SAMPLE.unpack(p)[5] + 60.0)
             for p in good[100:110]]
    with ObserverStepper(fmus["observer"], design) as st:
        bridge = Bridge(st)
        replies = [bridge.handle(p, RIG) for p in [*good[:100], *later]]
    assert replies[100] is None and replies[101] is None  # the first two: maybe a stray
    assert REPLY.unpack(replies[102])[2] & FLAG_RESTART
    assert all(r is not None for r in replies[102:])
    assert bridge.counts.rejected["jump"] == 2 and bridge.counts.restarts == 1


def test_the_record_is_flushed_row_by_row(fmus: dict[str, Path], design: ObserverDesign,
                                          samples: np.ndarray, tmp_path: Path) -> None:
    path = tmp_path / "rec.csv"
    with path.open("w", newline="") as fh, ObserverStepper(fmus["observer"], design) as st:
        bridge = Bridge(st, fh)
        _feed(bridge, [(p, RIG) for p in packets(samples, STREAM)[:123]])
        assert path.read_text().count("\n") == 124  # on disk before the file is closed


def _start_bridge(tmp_path: Path, fmu_dir: Path, djson: Path, reply_port: int
                  ) -> tuple[subprocess.Popen[str], int]:
    return start_bridge(tmp_path, reply_port, fmu_dir, djson,
                        env={**os.environ, "PYTHONPATH": str(SRC)})


def test_a_killed_bridge_keeps_every_answered_sample(tmp_path: Path, fmus: dict[str, Path],
                                                     design: ObserverDesign,
                                                     samples: np.ndarray) -> None:
    """SIGKILL after 500 samples left 486 rows of the --record file."""
    djson = tmp_path / "design.json"
    design.to_json(djson)
    rig = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rig.bind(("127.0.0.1", 0))
    rig.settimeout(10.0)
    proc, port = _start_bridge(tmp_path, fmus["observer"].parent, djson, rig.getsockname()[1])
    try:
        many = np.concatenate([samples] * 2)
        many["time"] = np.arange(len(many)) * 1e-3
        datagrams = packets(many, STREAM)[:500]
        rig.sendto(_with(datagrams[0], acc_s=1e308), ("127.0.0.1", port))  # dropped, not fatal
        for p in datagrams:
            rig.sendto(p, ("127.0.0.1", port))
            rig.recv(64)  # one reply per sample, in step
    finally:
        proc.kill()
        proc.communicate(timeout=30)
        rig.close()
    assert (tmp_path / "rec.csv").read_text().count("\n") == 501


def test_sigterm_prints_the_summary_and_exits_130(tmp_path: Path, fmus: dict[str, Path],
                                                  design: ObserverDesign) -> None:
    djson = tmp_path / "design.json"
    design.to_json(djson)
    proc, port = _start_bridge(tmp_path, fmus["observer"].parent, djson, 9)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(b"junk", ("127.0.0.1", port))
    time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)  # a second one changes nothing
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "hil bridge: 1 datagrams" in out and "1 truncated" in out
    assert "Traceback" not in err
    assert (tmp_path / "rec.csv").read_text().startswith("stream,seq,time")


# ------------------------------------------------- round two: another process on the rig's host

SPOOF = ("127.0.0.1", 40999)  # the rig's host, another port


@pytest.mark.parametrize("spoof", [
    "start",  # one start datagram of a new stream: the real rig was answered 0/200 after it
    "three",  # three continuing samples of a new stream: 0/500
    "within",  # one sample 998 ahead within the jump limits: 998 real samples dropped
])
def test_another_port_on_the_rigs_host_cannot_take_the_stream(
        fmus: dict[str, Path], design: ObserverDesign, samples: np.ndarray, spoof: str) -> None:
    good = packets(samples, STREAM)
    clean = _clean(fmus, design, good)
    head = SAMPLE.unpack(good[60])
    fake = {"start": [_with(good[0], stream=777)],
            "three": [_with(good[k], stream=777) for k in range(3)],
            "within": [_with(good[60], seq=head[4] + 998, time=head[5] + 0.9)]}[spoof]
    feed = [(p, RIG) for p in good[:60]] + [(p, SPOOF) for p in fake]
    feed += [(p, RIG) for p in good[60:200]]
    with ObserverStepper(fmus["observer"], design) as st:
        bridge = Bridge(st)  # no --rig: the first good sample's host and port
        got = _feed(bridge, feed)
    assert [got[k] for k in range(200)] == [clean[k] for k in range(200)]
    assert bridge.counts.rejected["foreign"] == len(fake) and bridge.counts.streams == 1


def test_a_stream_switch_from_the_rig_needs_the_admission_of_a_jump(
        fmus: dict[str, Path], design: ObserverDesign, samples: np.ndarray) -> None:
    """With --rig HOST (any port, the explicit choice) one start datagram of another stream
    took the bridge over; now it waits for RESYNC samples that continue each other."""
    good = packets(samples, STREAM)
    clean = _clean(fmus, design, good)
    feed = [(p, RIG) for p in good[:60]] + [(_with(good[0], stream=777), SPOOF)]
    feed += [(p, RIG) for p in good[60:200]]
    with ObserverStepper(fmus["observer"], design) as st:
        bridge = Bridge(st, rig=("127.0.0.1", None))
        got = _feed(bridge, feed)
    assert [got[k] for k in range(200)] == [clean[k] for k in range(200)]
    assert bridge.counts.rejected["switch"] == 1 and bridge.counts.streams == 1


def test_an_absurd_time_cannot_start_a_stream(fmus: dict[str, Path], design: ObserverDesign,
                                             samples: np.ndarray) -> None:
    """A start datagram at t = 1e308 from the rig's own socket: the stream could never step
    again (t + dt == t)."""
    good = packets(samples, STREAM)
    clean = _clean(fmus, design, good)
    absurd = _with(good[0], stream=777, time=1e308)
    with ObserverStepper(fmus["observer"], design) as st:
        bridge = Bridge(st)
        got = _feed(bridge, [(absurd, RIG), *((p, RIG) for p in good[:100])])
    assert [got[k] for k in range(100)] == [clean[k] for k in range(100)]
    assert bridge.counts.rejected["implausible"] == 1
