"""``cosim hil``: the UDP bridge that steps the observer FMU on a live rig's samples."""

from __future__ import annotations

import argparse

from cosim.cli.options import (
    DEFAULT_DESIGN_PARAMS_HELP,
    RECORD_DESIGN_HELP,
    add_design,
    add_fmu_dir,
    add_params,
    design_of,
)
from cosim.errors import Interrupted
from cosim.hil.bridge import MAX_SEQ_JUMP, MAX_TIME_JUMP, RESYNC
from cosim.hil.protocol import (
    DEFAULT_LISTEN,
    DEFAULT_REPLY,
    check_positive,
    parse_address,
    parse_rig,
)

HELP = "UDP bridge: run the observer FMU on a live rig's sample stream"
DESCRIPTION = """\
Receive one sample per UDP datagram (seq, rig time, acc_s, acc_us, u, optional measured
force), step the observer FMU by each sample's time difference and reply seq, time and
F_D_hat. Bad datagrams are dropped, counted and logged; a summary is printed at exit
(Ctrl-C, SIGTERM or a limit). Packet format: see the README.
"""


def arguments(p: argparse.ArgumentParser) -> None:
    """The addresses, the rig, the jump limits, the design, the record and the limits."""
    p.add_argument("--listen", default=DEFAULT_LISTEN, metavar="HOST:PORT",
                   help=f"address to bind, and only this one (default {DEFAULT_LISTEN})")
    p.add_argument("--reply", default=DEFAULT_REPLY, metavar="HOST:PORT",
                   help=f"where replies go (default {DEFAULT_REPLY})")
    p.add_argument("--rig", default=None, metavar="HOST[:PORT]",
                   help="accept samples only from this source; HOST alone: any port of it "
                   "(default: the host and port of the first good sample)")
    p.add_argument("--max-seq-jump", type=int, default=MAX_SEQ_JUMP, metavar="N",
                   help=f"drop a sample after more than N lost ones (default {MAX_SEQ_JUMP}); "
                   f"{RESYNC} consecutive ones resynchronise")
    p.add_argument("--max-time-jump", type=float, default=MAX_TIME_JUMP, metavar="S",
                   help=f"drop a sample more than S seconds after the last accepted one "
                   f"(default {MAX_TIME_JUMP:g}); {RESYNC} consecutive ones resynchronise")
    add_design(p, RECORD_DESIGN_HELP)
    p.add_argument("--record", metavar="CSV", default=None,
                   help="write every accepted sample and its estimate to this CSV "
                   "(`cosim replay` re-runs it offline)")
    p.add_argument("--max-packets", type=int, default=None, metavar="N",
                   help="stop after N datagrams")
    p.add_argument("--idle-timeout", type=float, default=None, metavar="S",
                   help="stop after S seconds without a datagram, once traffic has started")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds")
    add_params(p, DEFAULT_DESIGN_PARAMS_HELP)
    add_fmu_dir(p)


def run(args: argparse.Namespace) -> int:
    """Serve the rig until a limit or a signal; the counts are printed however it ends."""
    from cosim.hil.bridge import Bridge, check_record, open_record, serve, setup_logging
    from cosim.hil.replay import ObserverStepper, observer_fmu

    listen = parse_address(args.listen, "--listen")
    reply = parse_address(args.reply, "--reply")
    rig = parse_rig(args.rig, "--rig")
    for option in ("max_packets", "idle_timeout", "duration", "max_seq_jump",
                   "max_time_jump"):
        check_positive(getattr(args, option), "--" + option.replace("_", "-"))
    check_record(args.record)  # before the design and the FMU: a bad path fails at once
    setup_logging("cosim hil")
    design = design_of(args.design, args.params)
    fmu = observer_fmu(args.fmu_dir)
    record = open_record(args.record)

    def ready(addr: tuple[str, int], scheduler: str) -> None:
        print(f"cosim hil: listening on {addr[0]}:{addr[1]}, replying to {reply[0]}:"
              f"{reply[1]} ({scheduler})", flush=True)

    bridge = None
    try:
        with ObserverStepper(fmu, design) as stepper:
            bridge = Bridge(stepper, record, rig=rig, max_seq_jump=args.max_seq_jump,
                            max_time_jump=args.max_time_jump)
            serve(bridge, listen, reply, max_packets=args.max_packets,
                  idle_timeout=args.idle_timeout, duration=args.duration, ready=ready)
    finally:
        if record is not None:
            record.close()
        if bridge is not None:  # whatever ended the session, its counts are reported
            print(bridge.counts.summary(), flush=True)
    if bridge.counts.interrupted:
        raise Interrupted(f"hil bridge stopped after {bridge.counts.datagrams} datagrams")
    return 0
