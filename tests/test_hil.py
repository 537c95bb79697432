"""The UDP rig bridge: packet handling in process, then bridge and emulator as two processes.

Loopback only, a bounded number of packets and bounded times; no timing is asserted.
"""

from __future__ import annotations

import csv
import json
import math
import signal
import socket
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cosim.design import ObserverDesign
from cosim.experiments.experiment import scenario_system, score
from cosim.experiments.metrics import esr
from cosim.experiments.scenario import load_scenario
from cosim.hil.bridge import RESYNC, Bridge
from cosim.hil.protocol import (
    FLAG_GAP,
    REPLY,
    SAMPLE,
    HilError,
    bind_udp,
    decode_reply,
    parse_address,
)
from cosim.hil.replay import ObserverStepper, estimate
from cosim.hil.rig_emulator import send_plan
from cosim.master import CoSimulation
from rig_packets import packets, start_bridge

DURATION = 1.5  # s of scenario played over UDP in the two-process test
STREAM = 7





def _feed(bridge: Bridge, datagrams: list[bytes]) -> dict[int, float]:
    out = {}
    for d in datagrams:
        reply = bridge.handle(d)
        if reply is not None:
            _, seq, _, f_hat = decode_reply(reply)
            out[seq] = f_hat
    return out


def test_bad_datagrams_never_touch_the_observer(fmus: dict[str, Path], design: ObserverDesign,
                                                samples: np.ndarray) -> None:
    good = packets(samples, STREAM)
    with ObserverStepper(fmus["observer"], design) as st:
        clean = _feed(Bridge(st), good)
    fields = list(SAMPLE.unpack(good[10]))
    nan_force = fields.copy()
    nan_force[2], nan_force[9] = 1, math.inf  # force flagged as measured, but Inf
    bad_time = list(SAMPLE.unpack(good[21]))
    bad_time[5] = float(samples["time"][19])  # newer seq, older time
    noisy = [*good[:11], good[10][:30], bytes([2]) + good[10][1:], good[10] + b"x",
             SAMPLE.pack(*fields[:6], math.nan, *fields[7:]), SAMPLE.pack(*nan_force),
             good[10], good[5], b"", *good[11:21], SAMPLE.pack(*bad_time), *good[21:]]
    with ObserverStepper(fmus["observer"], design) as st:
        bridge = Bridge(st)
        got = _feed(bridge, noisy)
    assert got == clean  # the same estimates, bit for bit
    c = bridge.counts
    assert c.rejected == {"truncated": 2, "malformed": 2, "nan": 2, "duplicate": 1,
                          "out_of_order": 1, "bad_time": 1}
    assert c.accepted == len(good) and c.lost == 0 and c.datagrams == len(noisy)
    assert "2 truncated" in c.summary() and "1 out of order" in c.summary()


def test_gap_is_stepped_over_and_a_new_stream_restarts(fmus: dict[str, Path],
                                                       design: ObserverDesign,
                                                       samples: np.ndarray) -> None:
    good = packets(samples, STREAM)
    keep = [k for k in range(len(good)) if k not in (30, 31, 32, 100)]
    with ObserverStepper(fmus["observer"], design) as st:
        bridge = Bridge(st)
        flags = [REPLY.unpack(bridge.handle(good[k]))[2] for k in keep]
        got = _feed(Bridge(st), [good[k] for k in keep])
        s = samples[keep]
        offline = estimate(st, s["time"], s["acc_s"], s["acc_us"], s["u"])
        assert bridge.counts.lost == 4 and bridge.counts.gaps == 2
        assert flags[keep.index(33)] == FLAG_GAP and flags[keep.index(101)] == FLAG_GAP
        assert flags[keep.index(34)] == 0
        np.testing.assert_allclose([got[k] for k in keep], offline, rtol=0, atol=1e-12)
        # a restarted rig: new stream id, seq 0 again -> admitted after RESYNC samples that
        # continue each other (a datagram posing as a restart is not enough), the observer
        # starting over at the last of them
        again = _feed(bridge, packets(samples[:50], STREAM + 1))
        fresh = estimate(st, *(samples[RESYNC - 1:50][n]
                               for n in ("time", "acc_s", "acc_us", "u")))
    assert sorted(again) == list(range(RESYNC - 1, 50))
    np.testing.assert_allclose([again[k] for k in range(RESYNC - 1, 50)], fresh, rtol=0,
                               atol=1e-12)
    assert bridge.counts.streams == 2 and bridge.counts.rejected["switch"] == RESYNC - 1


def test_addresses_and_binding() -> None:
    assert parse_address("127.0.0.1:9870", "--listen") == ("127.0.0.1", 9870)
    assert parse_address("localhost:0", "--listen") == ("127.0.0.1", 0)
    for bad in ("9870", "host:9870", "127.0.0.1:x", "127.0.0.1:70000", ":9870"):
        with pytest.raises(HilError, match="is not HOST:PORT"):
            parse_address(bad, "--listen")
    sock = bind_udp(("127.0.0.1", 0), "--listen")
    try:
        assert sock.getsockname()[0] == "127.0.0.1"
        with pytest.raises(HilError, match="cannot bind"):
            bind_udp(sock.getsockname(), "--listen")
    finally:
        sock.close()


def test_fault_plan_counts(samples: np.ndarray) -> None:
    plan, injected = send_plan(samples, STREAM, faults=True)  # 301 samples: faults at 50 ... 250
    assert injected == {"truncated": 1, "malformed": 1, "duplicate": 1, "nan": 1, "lost": 1}
    assert sum(len(p) for p in plan) == len(samples) + 4 - 1
    assert plan[250] == [] and len(plan[50]) == 2 and len(plan[50][0]) < SAMPLE.size


# --------------------------------------------------------------------------- two processes


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "cosim.cli", *args]


def _start_bridge(tmp_path: Path, reply: int, fmu_dir: Path, djson: Path
                  ) -> tuple[subprocess.Popen[str], int]:
    return start_bridge(tmp_path, reply, fmu_dir, djson)


def _emulate(port: int, reply: int, fmu_dir: Path, out: Path, *extra: str) -> dict:
    res = subprocess.run(
        _cli("rig-emulator", "test2", "--to", f"127.0.0.1:{port}", "--listen",
             f"127.0.0.1:{reply}", "--duration", str(DURATION), "--fmu-dir", str(fmu_dir),
             "--json", str(out), *extra),
        capture_output=True, text=True, timeout=90)
    assert res.returncode == 0, res.stderr
    assert "ESR" in res.stdout and "round trip  p50" in res.stdout
    return json.loads(out.read_text())


def test_bridge_and_emulator_over_loopback(tmp_path: Path, fmus: dict[str, Path],
                                           design: ObserverDesign) -> None:
    djson = tmp_path / "design.json"
    design.to_json(djson)
    fmu_dir = fmus["observer"].parent
    reply = _free_port()
    bridge, port = _start_bridge(tmp_path, reply, fmu_dir, djson)
    try:
        clean = _emulate(port, reply, fmu_dir, tmp_path / "clean.json")
        faulty = _emulate(port, reply, fmu_dir, tmp_path / "faults.json", "--faults")
    finally:
        bridge.send_signal(signal.SIGTERM)
        out, err = bridge.communicate(timeout=30)
    assert bridge.returncode == 130, err  # stopped by a signal: an interrupt (issue 12)
    # 1. no faults: every sample answered, ESR equal to the offline 4-FMU run
    sc = replace(load_scenario("test2"), duration=DURATION, observer={})
    with CoSimulation(scenario_system(sc, design, fmus)) as cosim:
        offline = score(sc, design, cosim.run(progress=False))
    assert clean["replies"] == clean["samples"] == 1501 and clean["missing"] == 0
    assert abs(clean["esr"] - offline.esr) <= 1e-9
    # 2. injected faults: counted by the bridge exactly as injected
    inj = faulty["injected"]
    assert sum(inj.values()) >= 20
    for key, label in (("truncated", "truncated"), ("malformed", "malformed"),
                       ("nan", "NaN/Inf"), ("duplicate", "duplicated"),
                       ("out_of_order", "out of order")):
        assert f" {inj.get(key, 0)} {label}" in out, (key, out)
    lost = inj.get("lost", 0) + inj.get("out_of_order", 0)
    assert f"lost      {lost} samples" in out and "2 stream(s)" in out
    assert "dropped truncated datagram #1" in err
    # ... and the ESR over UDP equals the offline run of the samples the bridge accepted
    rows = _recorded_stream(tmp_path / "rec.csv")
    with ObserverStepper(fmus["observer"], design) as st:
        f_hat = estimate(st, rows["time"], rows["acc_s"], rows["acc_us"], rows["u"])
    np.testing.assert_allclose(f_hat, rows["F_D_hat"], rtol=0, atol=1e-9)
    window = rows["time"] >= sc.metric_start
    # the restarted stream's first RESYNC - 1 samples await its admission, unanswered
    assert faulty["replies"] == len(rows["time"]) == 1501 - lost - (RESYNC - 1)
    assert abs(faulty["esr"] - esr(f_hat[window], rows["F_D"][window])) <= 1e-9


def _recorded_stream(path: Path) -> dict[str, np.ndarray]:
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    last = rows[-1]["stream"]
    rows = [r for r in rows if r["stream"] == last]
    return {k: np.array([float(r[k]) for r in rows]) for k in
            ("time", "acc_s", "acc_us", "u", "F_D", "F_D_hat")}


def test_cli_errors_are_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    from cosim.cli import main

    for argv, expect in ((["hil", "--listen", "0.0.0.0"], "--listen: '0.0.0.0' is not"),
                         (["hil", "--idle-timeout", "-1"], "--idle-timeout: expected"),
                         (["hil", "--rig", "127.0.0.1:0"], "a rig's port cannot be 0"),
                         (["rig-emulator", "test2", "--to", "x:1"], "--to: 'x:1' is not"),
                         (["rig-emulator", "test2", "--duration", "99"], "--duration")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("cosim: error: ") and expect in err and err.count("\n") == 1
