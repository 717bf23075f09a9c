"""Maestro command and reply parsers (``protocols/servo_pwm/maestro_parser.py``).

Commands: every event's bytes must be in the stream in order; a received command
re-encodes to exactly its bytes; with CRC on, its CRC-7 (recomputed here from the
guide's definition) holds; a valid packet after garbage or after a packet cut short
comes out, except where the format itself swallows it (a stray 0xFF starts a Mini SSC
packet that takes the next two bytes, guide 5.c: counted as a collision).
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fuzz_harness.common import Piece, Report, chunking, exception_text, mutate
from fuzz_harness.common import split as split_chunks
from protocols.servo_pwm import maestro as m
from protocols.servo_pwm.maestro_parser import (
    CommandParser,
    ForOtherDevice,
    ParseError,
    Received,
    ReplyParser,
    UnexpectedBytes,
)


def crc7_reference(data: bytes) -> int:
    """CRC-7 of the Maestro guide 5.d: polynomial x^7 + x^3 + 1, bits LSB first."""
    crc = 0
    for byte in data:
        for bit in range(8):
            fed = (byte >> bit) & 1
            top = crc & 1  # the register shifts right: its LSB is the oldest bit
            crc >>= 1
            if top ^ fed:
                crc ^= 0x48  # reflected 0x09 (x^3 + 1) in 7 bits
    return crc


def _command(rng: random.Random) -> m.Command:
    ch = rng.randint(0, 23)

    def v14() -> int:
        return rng.randint(0, m.VALUE14_MAX)
    choices: list[Callable[[], m.Command]] = [
        lambda: m.SetTarget(ch, v14()), lambda: m.SetSpeed(ch, v14()),
        lambda: m.SetAcceleration(ch, v14()), lambda: m.SetPwm(v14(), v14()),
        lambda: m.GetPosition(ch), m.GetMovingState, m.GetErrors, m.GoHome, m.StopScript,
        lambda: m.RestartScript(rng.randint(0, 127)),
        lambda: m.RestartScriptWithParameter(rng.randint(0, 127), v14()), m.GetScriptStatus,
        lambda: m.SetMultipleTargets(rng.randint(0, 12),
                                     tuple(v14() for _ in range(rng.randint(1, 6)))),
    ]
    return rng.choice(choices)()


@dataclass(frozen=True)
class CommandCase:
    device_number: int
    crc: bool
    pieces: tuple[Piece, ...]  # intact packets carry (command, framing)
    chunks: tuple[int, ...]

    @property
    def stream(self) -> bytes:
        return b"".join(p.data for p in self.pieces)


def show_command_case(case: CommandCase) -> dict[str, Any]:
    return {"device_number": case.device_number, "crc": case.crc,
            "stream_hex": case.stream.hex(), "chunks": list(case.chunks)[:40]}


def generate_commands(rng: random.Random) -> CommandCase:
    """Valid commands in both framings with garbage, cut packets and mutations among them."""
    device = rng.choice((12, 12, 0, 127, rng.randint(0, 127)))
    crc = rng.random() < 0.4
    pieces: list[Piece] = []
    if rng.random() < 0.15:
        pieces.append(Piece(rng.randbytes(rng.randint(0, 200))))
    for _ in range(rng.randint(1, 8)):
        what = rng.random()
        if what < 0.15:
            pieces.append(Piece(bytes(b for b in rng.randbytes(rng.randint(1, 12)) if b != 0xFF)))
        elif what < 0.2:  # a packet for another device number
            other = (device + rng.randint(1, 127)) % 128
            pieces.append(Piece(m.encode(_command(rng), "pololu", other, crc)))
        cmd = _command(rng)
        framing: m.Protocol = rng.choice(("compact", "pololu"))
        raw = m.encode(cmd, framing, device, crc)
        if what > 0.8 and len(raw) > 1:
            pieces.append(Piece(raw[:rng.randint(1, len(raw) - 1)]))  # cut short
        elif what > 0.7:
            pieces.append(Piece(mutate(rng, raw, rng.randint(1, 2))))
        elif what > 0.65:
            mini = m.MiniSscSetTarget(rng.randint(0, 254), rng.randint(0, 254))
            pieces.append(Piece(m.encode(mini), (mini, "mini_ssc")))
        else:
            pieces.append(Piece(raw, (cmd, framing)))
    stream_len = sum(len(p.data) for p in pieces)
    return CommandCase(device, crc, tuple(pieces), tuple(chunking(rng, stream_len)))


def check_commands(case: CommandCase) -> Report:
    """See the module docstring."""
    report = Report()
    stream = case.stream
    try:
        parser = CommandParser(case.device_number, case.crc)
        events = []
        for chunk in split_chunks(stream, case.chunks):
            events += parser.feed(chunk)
    except Exception as exc:  # the parser declares no error for bad input
        report.exception = exception_text(exc)
        return report
    pos = 0
    received: dict[int, Received] = {}
    for event in events:
        raw = event.raw
        at = stream.find(raw, pos) if raw else pos
        if at < 0:
            report.problems.append(f"{type(event).__name__} bytes {raw.hex()} not in the stream "
                                   f"after offset {pos}")
            return report
        pos = at + len(raw)
        if isinstance(event, Received):
            received[at] = event
            _check_received(case, event, report)
        elif not isinstance(event, ForOtherDevice | ParseError):
            report.problems.append(f"unknown event {event!r}")
    start = 0
    for piece in case.pieces:
        if piece.packet is not None:
            report.valid_packets += 1
            got = received.get(start)
            if got is None or got.raw != piece.data or got.command != piece.packet[0]:
                if 0xFF in stream[max(0, start - 2):start]:
                    report.collisions += 1  # a Mini SSC start swallows the next two bytes
                else:
                    report.lost.append(f"{piece.packet[0]} at offset {start}")
        start += len(piece.data)
    return report


def _check_received(case: CommandCase, event: Received, report: Report) -> None:
    raw = event.raw
    if event.framing == "mini_ssc":
        if len(raw) != 3 or raw[0] != 0xFF or 0xFF in raw[1:]:
            report.problems.append(f"Mini SSC packet {raw.hex()}")
        return
    if case.crc and crc7_reference(raw[:-1]) != raw[-1]:
        report.bad_checksum.append(f"{event.command} with CRC byte {raw[-1]:#04x}: {raw.hex()}")
    try:
        again = m.encode(event.command, event.framing, case.device_number, case.crc)
    except m.MaestroEncodeError:
        return  # e.g. Set Multiple Targets past channel 127: for the firmware to refuse
    if again != raw:
        report.problems.append(f"{event.command} re-encodes to {again.hex()}, received "
                               f"{raw.hex()}")


# -- replies ------------------------------------------------------------------------------------
_KINDS = (m.PositionReply, m.MovingStateReply, m.ErrorsReply, m.ScriptStatusReply)


@dataclass(frozen=True)
class ReplyCase:
    kinds: tuple[type, ...]
    replies: tuple[Any, ...]
    stream: bytes
    chunks: tuple[int, ...]
    clean: bool


def generate_replies(rng: random.Random) -> ReplyCase:
    """Replies to a few requests, sometimes with bytes added, lost or changed."""
    kinds = tuple(rng.choice(_KINDS) for _ in range(rng.randint(0, 6)))
    replies: list[Any] = []
    for kind in kinds:
        if kind in (m.PositionReply, m.ErrorsReply):
            replies.append(kind(rng.randint(0, 0xFFFF)))
        else:
            replies.append(kind(rng.random() < 0.5))
    stream = b"".join(m.encode_reply(r) for r in replies)
    clean = rng.random() < 0.5
    if not clean:
        stream = mutate(rng, stream, rng.randint(1, 3)) if rng.random() < 0.7 else rng.randbytes(
            rng.randint(0, 20))
    return ReplyCase(kinds, tuple(replies), stream, tuple(chunking(rng, len(stream))), clean)


def check_replies(case: ReplyCase) -> Report:
    """Never raises; intact replies come back in order with nothing left over."""
    report = Report()
    try:
        parser = ReplyParser()
        for kind in case.kinds:
            parser.expect(kind)
        events = []
        for chunk in split_chunks(case.stream, case.chunks):
            events += parser.feed(chunk)
    except Exception as exc:
        report.exception = exception_text(exc)
        return report
    got = [e for e in events if not isinstance(e, UnexpectedBytes)]
    if len(got) > len(case.kinds) or any(type(g) is not k for g, k in zip(got, case.kinds,
                                                                           strict=False)):
        report.problems.append(f"replies {got} for requests {[k.__name__ for k in case.kinds]}")
    if case.clean:
        report.valid_packets += len(case.replies)
        if got != list(case.replies) or len(got) != len(events) or parser.pending:
            report.lost.append(f"sent {case.replies}, parsed {events}")
    return report
