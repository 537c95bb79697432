"""``cosim rig-emulator SCENARIO``: a scenario's plant played over UDP to ``cosim hil``."""

from __future__ import annotations

import argparse
from dataclasses import replace

from cosim.cli.options import add_fmu_dir, add_params, add_scenario, fmus_of, scenario_of
from cosim.errors import UsageError
from cosim.hil.protocol import DEFAULT_LISTEN, DEFAULT_REPLY, check_positive, parse_address
from cosim.hil.rig_emulator import FAULT_EVERY, FAULTS

HELP = "play a scenario's plant over UDP to `cosim hil` in real time"
DESCRIPTION = """\
Run the scenario's road, PWM and QoVPlant FMUs, send each sample to the bridge in real time,
collect the replies and print ESR and NRMSE of the returned estimate and the round-trip
latency (p50, p99).
"""


def arguments(p: argparse.ArgumentParser) -> None:
    """The scenario, the addresses, the duration, the pace, the faults and the outputs."""
    add_scenario(p)
    p.add_argument("--to", default=DEFAULT_LISTEN, metavar="HOST:PORT",
                   help=f"the bridge's --listen address (default {DEFAULT_LISTEN})")
    p.add_argument("--listen", default=DEFAULT_REPLY, metavar="HOST:PORT",
                   help=f"address for the replies: the bridge's --reply (default "
                   f"{DEFAULT_REPLY})")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="play only the first S seconds of the scenario")
    p.add_argument("--realtime", type=float, default=1.0, metavar="FACTOR",
                   help="1.0 real time (default), 0.5 half speed, 2 twice as fast")
    p.add_argument("--faults", action="store_true",
                   help=f"inject one bad datagram every {FAULT_EVERY} samples, in turn: "
                   + ", ".join(FAULTS))
    p.add_argument("--wait", type=float, default=1.0, metavar="S",
                   help="how long to wait for the last replies (default 1 s)")
    p.add_argument("--json", metavar="OUT", default=None,
                   help="also write the results to this JSON file (full precision)")
    add_params(p)
    add_fmu_dir(p)


def run(args: argparse.Namespace) -> int:
    """Play the scenario to the bridge, then print and score what came back."""
    from cosim.hil.realtime import check_factor
    from cosim.hil.rig_emulator import emulate, format_emulator, rig_samples, score_run, write_json

    to = parse_address(args.to, "--to")
    listen = parse_address(args.listen, "--listen")
    factor = check_factor(args.realtime)
    check_positive(args.wait, "--wait", zero=True)
    sc = scenario_of(args.scenario, args.params)
    if args.duration is not None:
        if not 0 < args.duration <= sc.duration:
            raise UsageError(f"--duration: expected 0 < S <= {sc.duration:g}, got "
                           f"{args.duration:g}")
        sc = replace(sc, duration=args.duration)
    samples = rig_samples(sc, fmus_of(args))
    print(f"rig emulator: playing {sc.name} ({sc.duration:g} s at {sc.step * 1e3:g} ms) to "
          f"{to[0]}:{to[1]}", flush=True)
    run = emulate(samples, sc.step, to, listen, factor=factor, faults=args.faults,
                  wait=args.wait)
    result = score_run(run, sc.metric_start)
    print(format_emulator(sc.name, run, result, sc.metric_start, to))
    if args.json:
        write_json(args.json, run, result)
    return 0
