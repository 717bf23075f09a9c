"""slcan (LAWICEL) lines: the simulator's adapter (``firmware_sim/transports/slcan_pty.py``)
and the host's reader (``src/handctl/transports/can_bus.py``), both through real ptys.

The line format, written again from the LAWICEL manual: ``tIIIL`` + 2·L hex digits
(standard id < 0x800), ``TIIIIIIIIL`` + data (extended id < 2^29), ``rIIIL`` / ``RIIIIIIIIL``
(remote, no data), L = 0..8, hex digits only; an adapter in time-stamp mode adds
four hex digits. :func:`frame_of` is that definition; a parser may accept exactly
what it accepts.
"""

from __future__ import annotations

import os
import random
import re
import select
import time
import tty
from dataclasses import dataclass
from typing import Any

import can

from firmware_sim.transports.slcan_codec import parse_frame
from firmware_sim.transports.slcan_pty import SlcanPtyAdapter
from fuzz_harness.common import Report, exception_text

_HEX = "0123456789ABCDEFabcdef"


@dataclass(frozen=True)
class Frame:
    """A CAN frame as the line format gives it."""

    arbitration_id: int
    extended: bool
    remote: bool
    dlc: int
    data: bytes


def frame_of(line: str, *, timestamp: bool = False) -> Frame | None:
    """The frame a well-formed slcan frame line (without ``\\r``) carries, else None."""
    if not line or line[0] not in "tTrR":
        return None
    extended = line[0] in "TR"
    remote = line[0] in "rR"
    width = 8 if extended else 3
    ident, dlc_char, rest = line[1:1 + width], line[1 + width:2 + width], line[2 + width:]
    if len(ident) != width or any(c not in _HEX for c in ident) or dlc_char not in tuple(
            "012345678"):
        return None
    if any(c not in _HEX for c in rest):
        return None
    arbitration_id, dlc = int(ident, 16), int(dlc_char)
    if arbitration_id >= (1 << 29 if extended else 1 << 11):
        return None
    data_chars = 0 if remote else 2 * dlc
    if len(rest) != data_chars + (4 if timestamp else 0):
        return None
    return Frame(arbitration_id, extended, remote, dlc, bytes.fromhex(rest[:data_chars]))


def frame_from_message(msg: can.Message) -> Frame:
    return Frame(msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame, msg.dlc,
                 b"" if msg.is_remote_frame else bytes(msg.data))


def random_frame_line(rng: random.Random) -> str:
    """A well-formed frame line (random case of the hex digits)."""
    kind = rng.choice("tttTrR")
    extended = kind in "TR"
    ident = rng.randrange(1 << 29 if extended else 1 << 11)
    dlc = rng.randint(0, 8)
    text = f"{kind}{ident:0{8 if extended else 3}X}{dlc}"
    if kind in "tT":
        text += rng.randbytes(dlc).hex().upper()
    return text[0] + "".join(c.lower() if rng.random() < 0.2 else c for c in text[1:])


def mangle_line(rng: random.Random, line: str) -> str:
    """A line with characters inserted, removed or replaced (spaces, signs, underscores...)."""
    chars = list(line)
    for _ in range(rng.randint(1, 3)):
        where = rng.randrange(len(chars) + 1)
        junk = rng.choice(" +-_0Fx\u0663\t.zG9")
        kind = rng.random()
        if kind < 0.4 or not chars:
            chars.insert(where, junk)
        elif kind < 0.7:
            del chars[min(where, len(chars) - 1)]
        else:
            chars[min(where, len(chars) - 1)] = junk
    return "".join(chars)


# -- the adapter's parse_frame (pure) ---------------------------------------------------------
def generate_frame_line(rng: random.Random) -> str:
    line = random_frame_line(rng)
    return mangle_line(rng, line) if rng.random() < 0.6 else line


def check_frame_line(line: str) -> Report:
    """parse_frame accepts exactly the well-formed lines, with their frame."""
    report = Report()
    try:
        msg = parse_frame(line)
    except Exception as exc:  # parse_frame returns None for a malformed line
        report.exception = exception_text(exc)
        return report
    want = frame_of(line)
    if want is not None:
        report.valid_packets += 1
    if msg is None:
        if want is not None:
            report.lost.append(f"well-formed {line!r} refused")
        return report
    got = frame_from_message(msg)
    if want is None:
        report.bad_checksum.append(f"malformed {line!r} accepted as {got}")
    elif got != want:
        report.problems.append(f"{line!r} parsed as {got}, the line says {want}")
    return report


# -- the adapter on its pty, with a device bus listening -------------------------------------------
_REPLIES = re.compile(rb"(\r|\a|z\r|Z\r|F[0-9A-F]{2}\r|V\w+\r|v\w+\r|N\w+\r)")


class AdapterRig:
    """A running adapter, the host's end of its pty, and a device on its virtual bus."""

    _count = 0

    def __init__(self) -> None:
        AdapterRig._count += 1
        self.adapter = SlcanPtyAdapter(f"fuzz-slcan-{os.getpid()}-{AdapterRig._count}",
                                       wire_timing=False)
        self.device = can.Bus(interface="virtual", channel=self.adapter.channel)
        self.fd = os.open(self.adapter.path, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self.fd)

    def ask(self, line: bytes, timeout_s: float = 2.0) -> bytes:
        """Write one command line, return the adapter's reply (up to \\r or \\a)."""
        os.write(self.fd, line + b"\r")
        out = b""
        deadline = time.monotonic() + timeout_s
        while not out.endswith((b"\r", b"\a")):
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.fd], [], [], left)[0]:
                raise TimeoutError(f"no reply to {line!r} (got {out!r})")
            out += os.read(self.fd, 256)
        return out

    def frames(self, want: int, timeout_s: float = 1.0) -> list[can.Message]:
        """Frames the device received: ``want`` of them, or what came within the timeout."""
        got: list[can.Message] = []
        deadline = time.monotonic() + timeout_s
        while len(got) < want and time.monotonic() < deadline:
            msg = self.device.recv(timeout=0.02)
            if msg is not None:
                got.append(msg)
        while (msg := self.device.recv(timeout=0.0)) is not None:
            got.append(msg)
        return got

    def close(self) -> None:
        os.close(self.fd)
        self.device.shutdown()
        self.adapter.close()


_RIG: AdapterRig | None = None


def rig() -> AdapterRig:
    """The one adapter the harness talks to (started on first use)."""
    global _RIG
    if _RIG is None:
        _RIG = AdapterRig()
    return _RIG


_COMMANDS = ("O", "C", "L", "S8", "S6", "S9", "s0014", "sZZ14", "F", "V", "v", "N", "Z0", "Z1",
             "M00000000", "m-0000001", "", "X", "t", "T", "\n")


def generate_adapter_lines(rng: random.Random) -> tuple[str, ...]:
    """A session's command lines: set-up, frames (well-formed and mangled), other commands."""
    lines: list[str] = [rng.choice(("C", "")), "S8", "O"] if rng.random() < 0.8 else []
    for _ in range(rng.randint(1, 12)):
        kind = rng.random()
        if kind < 0.45:
            lines.append(random_frame_line(rng))
        elif kind < 0.8:
            lines.append(mangle_line(rng, random_frame_line(rng)))
        elif kind < 0.95:
            lines.append(rng.choice(_COMMANDS))
        else:
            lines.append("".join(chr(rng.randrange(32, 127)) for _ in range(rng.randint(1, 20))))
    return tuple(line.replace("\r", "") for line in lines)


def check_adapter_lines(lines: tuple[str, ...]) -> Report:
    """One reply per line; only well-formed frame lines reach the bus, unchanged; the
    adapter still works afterwards."""
    report = Report()
    r = rig()
    sent_ok: list[Frame] = []
    try:
        for line in lines:
            raw = line.encode("utf-8", "surrogateescape")
            reply = r.ask(raw)
            if not _REPLIES.fullmatch(reply):
                report.problems.append(f"{line!r} answered {reply!r}")
            frame = frame_of(line.strip("\n"))
            if frame is not None and reply in (b"z\r", b"Z\r"):
                sent_ok.append(frame)
        on_bus = [frame_from_message(m) for m in r.frames(len(sent_ok))]
        # liveness: the adapter answers and forwards a frame after the session
        for command in (b"C", b"S8", b"O"):
            r.ask(command)
        if r.ask(b"t7FF1A5") != b"z\r" or [frame_from_message(m) for m in r.frames(1)] != [
                Frame(0x7FF, False, False, 1, b"\xa5")]:
            report.problems.append("the adapter stopped forwarding frames after the session")
    except Exception as exc:  # a dead adapter, a missing reply
        report.exception = exception_text(exc)
        return report
    report.valid_packets += len(sent_ok)
    # What reached the bus is the frames of the well-formed lines acknowledged (a bus at the
    # wrong bit rate shows none), in order: never a frame no well-formed line carried.
    queue = list(sent_ok)
    for frame in on_bus:
        if frame in queue:
            del queue[:queue.index(frame) + 1]
        else:
            report.bad_checksum.append(f"{frame} reached the bus; no well-formed line sent it")
    return report


def show_lines(lines: Any) -> Any:
    return list(lines)
