"""The UDP packet format shared by ``cosim hil`` and ``cosim rig-emulator``; addresses, sockets.

Packet format, version 1, little-endian, one sample or one reply per datagram:

- sample, rig -> bridge, 56 bytes, ``struct`` ``<BBHIQddddd``: version (u8, 1), kind (u8,
  1), flags (u16: bit 0 F_D holds a measured force, bit 1 first sample of a stream), stream
  (u32, random id of the rig's run), seq (u64), time (f64, s, rig clock), acc_s, acc_us (f64,
  m/s2), u (f64, duty 0..1), F_D (f64, N; ignored unless flag bit 0).
- reply, bridge -> rig, 32 bytes, ``<BBHIQdd``: version (1), kind (2), flags (bit 0: samples
  were lost just before this one and stepped over; bit 1: the observer restarted at this
  sample, after a jump or an observer error, so its estimate is in its initial transient),
  stream, seq, time (f64, the sample's), F_D_hat (f64, N, the estimate at that time).

The bridge (:mod:`cosim.hil.bridge`) drops and counts traffic that would corrupt the estimate; the
rig emulator (:mod:`cosim.hil.rig_emulator`) plays a scenario's plant in this format.
"""

from __future__ import annotations

import ipaddress
import math
import socket
import struct
from dataclasses import dataclass

from cosim.errors import CosimUserError, UsageError

VERSION = 1
KIND_SAMPLE, KIND_REPLY = 1, 2
FLAG_FORCE, FLAG_START = 0x01, 0x02
FLAG_GAP, FLAG_RESTART = 0x01, 0x02
SAMPLE = struct.Struct("<BBHIQddddd")  # 56 bytes
REPLY = struct.Struct("<BBHIQdd")  # 32 bytes
DEFAULT_LISTEN = "127.0.0.1:9870"
DEFAULT_REPLY = "127.0.0.1:9871"
MAX_DATAGRAM = 2048  # receive buffer size, above any valid datagram


class HilError(CosimUserError):
    """A bad address, a socket that cannot bind, or bad bridge/emulator options."""


class HilOptionError(HilError, UsageError):
    """A bridge option has a bad value: a bad command line (exit code 2)."""


@dataclass(frozen=True)
class Sample:
    """One decoded sample datagram."""

    seq: int
    time: float
    acc_s: float
    acc_us: float
    u: float
    force: float  # NaN when the rig has no load cell
    start: bool = False
    stream: int = 0


def encode_sample(s: Sample) -> bytes:
    """The 56-byte datagram of a sample."""
    flags = (FLAG_FORCE if math.isfinite(s.force) else 0) | (FLAG_START if s.start else 0)
    return SAMPLE.pack(VERSION, KIND_SAMPLE, flags, s.stream, s.seq, s.time, s.acc_s,
                       s.acc_us, s.u, s.force)


def encode_reply(stream: int, seq: int, t: float, f_hat: float, flags: int = 0) -> bytes:
    """The 32-byte reply datagram."""
    return REPLY.pack(VERSION, KIND_REPLY, flags, stream, seq, t, f_hat)


def decode_reply(data: bytes) -> tuple[int, int, float, float] | None:
    """(stream, seq, time, F_D_hat) of a reply, None if it is not a valid reply."""
    if len(data) != REPLY.size:
        return None
    version, kind, _flags, stream, seq, t, f_hat = REPLY.unpack(data)
    return (stream, seq, t, f_hat) if (version, kind) == (VERSION, KIND_REPLY) else None


def parse_address(text: str, option: str) -> tuple[str, int]:
    """``HOST:PORT`` with an IPv4 address (or ``localhost``) -> (host, port)."""
    host, sep, port = text.rpartition(":")
    host = "127.0.0.1" if host == "localhost" else host
    try:
        ipaddress.IPv4Address(host)
        number = int(port)
    except ValueError:
        number = -1
    if not sep or not 0 <= number <= 65535:
        raise HilOptionError(f"{option}: {text!r} is not HOST:PORT with an IPv4 address "
                       "(e.g. 127.0.0.1:9870)")
    return host, number


def bind_udp(address: tuple[str, int], option: str) -> socket.socket:
    """A UDP socket bound to exactly this address."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(address)
    except OSError as exc:
        sock.close()
        raise HilError(f"{option} {address[0]}:{address[1]}: cannot bind ({exc.strerror})"
                       ) from None
    return sock


def parse_rig(text: str | None, option: str) -> tuple[str, int | None] | None:
    """``HOST`` or ``HOST:PORT`` (IPv4 or ``localhost``) -> (host, port or None)."""
    if text is None:
        return None
    if ":" in text:
        host, port = parse_address(text, option)
        if port == 0:  # no datagram comes from port 0: the stream could never be admitted
            raise HilOptionError(f"{option}: {text!r}: a rig's port cannot be 0 (give its "
                                 "sending port, or HOST alone to take the first sender's)")
        return host, port
    host = "127.0.0.1" if text == "localhost" else text
    try:
        ipaddress.IPv4Address(host)
    except ValueError:
        raise HilOptionError(f"{option}: {text!r} is not HOST or HOST:PORT with an IPv4 address "
                       "(e.g. 192.168.1.20)") from None
    return host, None


def check_positive(value: float | None, option: str, zero: bool = False) -> None:
    """A command-line number that must be > 0 (>= 0 with ``zero``); None passes."""
    if value is None:
        return
    if not (math.isfinite(value) and (value >= 0 if zero else value > 0)):
        raise HilOptionError(f"{option}: expected a number {'>=' if zero else '>'} 0, "
                             f"got {value!r}")
