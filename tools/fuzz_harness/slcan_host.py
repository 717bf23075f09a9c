"""The host's slcan reader (``src/handctl/transports/can_bus.py``: handctl's CanBus on
python-can's slcan interface) fed through a real pty, as an adapter would feed it.

The oracle: recv raises nothing; it delivers only frames of well-formed lines
(:func:`fuzz_harness.slcan.frame_of`), every intact one (a well-formed line after a
line terminator), and counts each malformed frame line as a bus error.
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

from fuzz_harness.common import Report, chunking, exception_text, split
from fuzz_harness.slcan import (
    Frame,
    frame_from_message,
    frame_of,
    mangle_line,
    random_frame_line,
)

SENTINEL = "T1FFFFFFF0"  # a frame no case uses: everything before it has been read
_SENTINEL_FRAME = Frame(0x1FFFFFFF, True, False, 0, b"")


class HostRig:
    """handctl's CanBus opened on a pty whose far end the harness writes like an adapter."""

    def __init__(self) -> None:
        from handctl.transports.can_bus import CanBus

        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(self.slave)
        self.bus = CanBus(f"slcan:{os.ttyname(self.slave)}", slcan_settle_s=0.0)
        os.set_blocking(self.master, False)

    def drain(self) -> None:
        """Read what the host wrote (its open commands, its status polls)."""
        while select.select([self.master], [], [], 0)[0]:
            try:
                if not os.read(self.master, 4096):
                    return
            except BlockingIOError:
                return

    def close(self) -> None:
        self.bus.close()
        for fd in (self.master, self.slave):
            os.close(fd)


_HOST: HostRig | None = None


def host_rig() -> HostRig:
    """The one host bus the harness feeds (opened on first use)."""
    global _HOST
    if _HOST is None:
        _HOST = HostRig()
    return _HOST


@dataclass(frozen=True)
class HostCase:
    pieces: tuple[tuple[str, bool], ...]  # (text, intact well-formed frame line) in order
    chunks: tuple[int, ...]

    @property
    def stream(self) -> bytes:
        return "".join(t for t, _ in self.pieces).encode("utf-8", "surrogateescape")


def _frame_line_kind(line: str) -> bool:
    """A line the host's parser takes for a frame (python-can: t T r R d D b B x)."""
    return line[:1] in tuple("tTrRdDbBx")


def well_formed_host_line(line: str) -> Frame | None:
    """A frame line as an adapter sends it, with or without its time stamp."""
    return frame_of(line) or frame_of(line, timestamp=True)


def generate_host_case(rng: random.Random) -> HostCase:
    """Adapter output: frames, acknowledgements, status lines, cut lines, garbage."""
    pieces: list[tuple[str, bool]] = []
    terminated = True  # the previous piece ended with a line terminator
    for _ in range(rng.randint(1, 10)):
        kind = rng.random()
        if kind < 0.45:
            line = random_frame_line(rng)
            if line.upper().startswith("T1FFFFFFF"):
                line = "t0010"
            text, intact = line + "\r", terminated
        elif kind < 0.6:
            text, intact = rng.choice(("z\r", "Z\r", "\a", "\r", "F08\r", "F00\r", "FZZ\r",
                                       "V1013\r")), False
        elif kind < 0.8:
            text, intact = mangle_line(rng, random_frame_line(rng)) + rng.choice(("\r", "\a")), \
                False
        elif kind < 0.9:
            line = random_frame_line(rng)
            text, intact = line[:rng.randrange(len(line))], False  # cut: its \r lost too
        else:
            text = "".join(chr(rng.randrange(1, 128)) for _ in range(rng.randint(1, 30)))
            intact = False
        pieces.append((text, intact))
        terminated = text.endswith(("\r", "\a"))
    pieces.append(("\r" + SENTINEL + "\r", False))
    stream_len = len("".join(t for t, _ in pieces).encode("utf-8", "surrogateescape"))
    return HostCase(tuple(pieces), tuple(chunking(rng, stream_len)))


def check_host_case(case: HostCase) -> Report:
    """recv raises nothing; it returns only frames of well-formed lines, every intact one,
    and counts each malformed frame line as a bus error."""
    from handctl.transports.can_bus import CanError

    report = Report()
    rig_ = host_rig()
    bus = rig_.bus
    errors_before = bus.bus_errors
    got: list[Frame] = []
    try:
        for chunk in split(case.stream, case.chunks):
            os.write(rig_.master, chunk)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            msg = bus.recv(0.5)
            rig_.drain()
            if msg is None:
                continue
            frame = frame_from_message(msg)
            if frame == _SENTINEL_FRAME:
                break
            got.append(frame)
        else:
            report.problems.append("the sentinel frame never came back")
    except CanError as exc:
        report.problems.append(f"recv raised {exc}")
        return report
    except Exception as exc:
        report.exception = exception_text(exc)
        return report
    text = "".join(t for t, _ in case.pieces)
    lines = re.findall(r"[^\r\a]*[\r\a]", text)  # the complete lines, terminator kept

    def formed_frame(line: str) -> Frame | None:  # a frame line ends with \r, never \a
        return well_formed_host_line(line[:-1]) if line.endswith("\r") else None
    formed = [f for f in (formed_frame(x) for x in lines) if f is not None]
    malformed = sum(1 for x in lines if _frame_line_kind(x) and formed_frame(x) is None)
    queue = list(formed)
    for frame in got:
        if frame in queue:
            del queue[:queue.index(frame) + 1]
        else:
            report.bad_checksum.append(f"{frame} delivered; no well-formed line carried it")
    delivered = list(got)
    for piece, intact in case.pieces:
        if intact:
            report.valid_packets += 1
            want = frame_of(piece[:-1])
            if want in delivered:
                delivered.remove(want)
            else:
                report.lost.append(f"intact line {piece!r} not delivered")
    counted = bus.bus_errors - errors_before
    if counted != malformed:
        report.problems.append(f"{malformed} malformed frame lines, {counted} bus errors counted")
    return report


def show_host_case(case: HostCase) -> Any:
    return {"stream": case.stream.decode("ascii", "backslashreplace"),
            "chunks": list(case.chunks)[:40]}
