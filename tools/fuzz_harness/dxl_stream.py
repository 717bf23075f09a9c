"""Dynamixel Protocol 1.0 and 2.0 stream parsers (``protocols/dynamixel/parser1.py``,
``parser2.py``): cases, generators and the oracle.

The oracle accounts for every byte of the input: each event is located in the
stream (a :class:`Discarded` event's bytes, or a packet's encoding, must be the
bytes found there), every packet's CRC (2.0) or checksum (1.0) is recomputed on
those bytes by :func:`crc16_reference` / :func:`checksum1_reference`, and every
valid packet put into the stream untouched must come out at its place.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from fuzz_harness.common import (
    Piece,
    Report,
    chunking,
    exception_text,
    mutate,
    random_bytes,
    show_bytes,
)
from fuzz_harness.common import split as split_chunks
from protocols.dynamixel import packet1 as p1
from protocols.dynamixel import packet2 as p2
from protocols.dynamixel.parser1 import Protocol1Parser
from protocols.dynamixel.parser2 import Protocol2Parser
from protocols.dynamixel.stream import Discarded, DiscardReason, Echo


# -- the formats, written again from the e-manual ----------------------------------------------
def _crc_table() -> list[int]:
    # CRC-16, polynomial x^16 + x^15 + x^2 + 1 (0x8005), MSB first, initial value 0.
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = (crc << 1) ^ 0x8005 if crc & 0x8000 else crc << 1
        table.append(crc & 0xFFFF)
    return table


_TABLE = _crc_table()


def crc16_reference(data: bytes) -> int:
    """The Protocol 2.0 CRC of ``data`` (e-manual "CRC"), independent of protocols.dynamixel."""
    crc = 0
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ _TABLE[((crc >> 8) ^ byte) & 0xFF]
    return crc


def crc_holds(raw: bytes) -> bool:
    """True if the last two bytes of a 2.0 packet are the CRC of the rest (little endian)."""
    return len(raw) >= 10 and crc16_reference(raw[:-2]) == raw[-2] | (raw[-1] << 8)


def checksum1_reference(raw: bytes) -> bool:
    """True if a 1.0 packet's last byte is ~(ID + LEN + INST/ERR + params) & 0xFF."""
    return len(raw) >= 6 and (~sum(raw[2:-1]) & 0xFF) == raw[-1]


# -- cases ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class StreamCase:
    """Bytes for one parser, built from pieces (intact packets are known by position)."""

    protocol: int  # 1 or 2
    pieces: tuple[Piece, ...]
    chunks: tuple[int, ...]
    receives: str = "status"  # Protocol 1.0: the direction the parser reads
    max_length: int = 4096  # Protocol 2.0: the LEN bound
    fast_lengths: tuple[int, ...] | None = None  # Protocol 2.0: expect_fast before feeding

    @property
    def stream(self) -> bytes:
        return b"".join(p.data for p in self.pieces)


def show_case(case: StreamCase) -> dict[str, Any]:
    """The case as JSON: the stream in hex and how it was fed."""
    stream = case.stream
    byte_by_byte = len(case.chunks) > 1 and all(c == 1 for c in case.chunks)
    out: dict[str, Any] = {"protocol": case.protocol, "stream_hex": show_bytes(stream, 600),
                           "chunks": "byte by byte" if byte_by_byte else list(case.chunks)[:40]}
    if case.protocol == 1:
        out["receives"] = case.receives
    else:
        out["max_length"] = case.max_length
        if case.fast_lengths is not None:
            out["expect_fast"] = list(case.fast_lengths)
    return out


def _encode(event: Any) -> bytes:
    return event.encode() if hasattr(event, "encode") else b""


def check_stream(case: StreamCase) -> Report:
    """Feed the case to a fresh parser; account for every byte (see the module docstring)."""
    report = Report()
    stream = case.stream
    parser: Protocol1Parser | Protocol2Parser
    try:
        if case.protocol == 2:
            parser = Protocol2Parser(case.max_length)
            if case.fast_lengths is not None:
                parser.expect_fast(case.fast_lengths)
        else:
            parser = Protocol1Parser("status" if case.receives == "status" else "instruction")
        events: list[Any] = []
        for chunk in split_chunks(stream, case.chunks):
            events += parser.feed(chunk)
        pending_at_end = parser.pending
        events += parser.reset()
    except Exception as exc:  # the parsers declare no error for bad input at all
        report.exception = exception_text(exc)
        return report
    accepted: list[tuple[int, int]] = []  # spans of packets (and CRC-valid discards)
    emitted: dict[tuple[int, int], bytes] = {}
    flushed_from = len(stream) - pending_at_end
    pos = 0
    for event in events:
        if isinstance(event, Discarded):
            data = event.data
            if stream[pos:pos + len(data)] != data:
                report.problems.append(f"discarded bytes {data[:12].hex()} not found at "
                                       f"offset {pos}")
                return report
            if event.reason in (DiscardReason.WRONG_KIND, DiscardReason.FAST_LAYOUT):
                accepted.append((pos, pos + len(data)))  # a whole packet with a good CRC
            pos += len(data)
            continue
        if isinstance(event, Echo):
            report.problems.append("an Echo event though no echo was expected")
            return report
        try:
            raw_expected = _encode(event)
        except Exception as exc:  # a packet its own encoder refuses (an ID out of range)
            report.bad_checksum.append(f"{event!r} at offset {pos}: {exception_text(exc)}")
            return report
        raw = stream[pos:pos + len(raw_expected)]
        tail = 2 if case.protocol == 2 else 1  # CRC or checksum bytes, checked below
        if len(raw) != len(raw_expected) or raw[:-tail] != raw_expected[:-tail]:
            report.problems.append(f"{type(event).__name__} at offset {pos} is not the bytes "
                                   f"received there ({raw[:12].hex()}...)")
            return report
        good = crc_holds(raw) if case.protocol == 2 else checksum1_reference(raw)
        if not good:
            report.bad_checksum.append(f"{type(event).__name__} at offset {pos}: {raw.hex()}")
        if case.protocol == 1:
            kind = p1.StatusPacket1 if case.receives == "status" else p1.InstructionPacket1
            if not isinstance(event, kind):
                report.problems.append(f"{type(event).__name__} from a parser of "
                                       f"{case.receives} packets")
        span = (pos, pos + len(raw))
        accepted.append(span)
        emitted[span] = raw
        pos += len(raw)
    if pos != len(stream):
        report.problems.append(f"events account for {pos} of {len(stream)} bytes")
        return report
    start = 0
    for piece in case.pieces:
        end = start + len(piece.data)
        if piece.packet is not None:
            report.valid_packets += 1
            if emitted.get((start, end)) != piece.data:
                if any(a < end and start < b for a, b in accepted):
                    report.collisions += 1
                elif start >= flushed_from:
                    report.withheld += 1
                else:
                    report.lost.append(f"{type(piece.packet).__name__} at offset {start}: "
                                       f"{piece.data.hex()}")
        start = end
    return report


# -- packets -------------------------------------------------------------------------------
_P2_INSTRUCTIONS = [i for i in p2.Instruction if i != p2.Instruction.STATUS]


def p2_packet(rng: random.Random) -> Any:
    """A random valid Protocol 2.0 packet: status (most), instruction or fast reply."""
    kind = rng.random()
    params = random_bytes(rng, rng.randint(0, 24))
    if kind < 0.6:
        return p2.StatusPacket(rng.randint(0, p2.MAX_ID), rng.randrange(256), params)
    if kind < 0.85:
        pid = p2.BROADCAST_ID if rng.random() < 0.2 else rng.randint(0, p2.MAX_ID)
        return p2.InstructionPacket(pid, rng.choice(_P2_INSTRUCTIONS), params)
    entries = tuple(p2.FastStatusEntry(rng.randint(0, p2.MAX_ID), rng.randrange(256),
                                       random_bytes(rng, rng.randint(0, 8)))
                    for _ in range(rng.randint(1, 5)))
    return p2.FastStatusPacket(entries)


def p1_packet(rng: random.Random, receives: str) -> Any:
    """A random valid Protocol 1.0 packet of the direction a parser reads."""
    params = random_bytes(rng, rng.randint(0, 20))
    if receives == "status":
        return p1.StatusPacket1(rng.randint(0, p1.MAX_ID1), rng.randrange(0x80), params)
    pid = p1.BROADCAST_ID1 if rng.random() < 0.2 else rng.randint(0, p1.MAX_ID1)
    return p1.InstructionPacket1(pid, rng.randrange(256), params)


def _damaged(rng: random.Random, raw: bytes) -> bytes:
    """A packet that lost bytes at its end or inside (issue 9 item 3), or got mutated."""
    kind = rng.random()
    if kind < 0.4:
        return raw[:-rng.randint(1, min(len(raw) - 1, 4))]
    if kind < 0.6:
        where = rng.randrange(1, len(raw))
        return raw[:where] + raw[where + rng.randint(1, 3):]
    if kind < 0.75:
        return raw[:rng.randint(1, len(raw) - 1)]
    return mutate(rng, raw, rng.randint(1, 3))


#: Share of inputs that are issue 9 item 5's crafted streams (each costs up to ~1 s fed byte
#: by byte at max_length 4096, so they are few; the property tests run them separately).
CRAFTED_SHARE = 0.002


def generate_stream(rng: random.Random, protocol: int) -> StreamCase:
    """Random bytes, garbage + packets, damaged + packets, mutated traffic, or crafted."""
    receives = rng.choice(("status", "instruction")) if protocol == 1 else "status"

    def packet() -> Any:
        return p2_packet(rng) if protocol == 2 else p1_packet(rng, receives)

    kind = rng.random()
    pieces: list[Piece] = []
    if kind < CRAFTED_SHARE:  # item 5's adversary: long LENs, false headers, byte by byte
        pieces.append(Piece(crafted_waiting_stream(rng, protocol)))
        pkt = packet()
        pieces.append(Piece(pkt.encode(), pkt))
        stream_len = sum(len(p.data) for p in pieces)
        return StreamCase(protocol, tuple(pieces), tuple([1] * stream_len), receives,
                          max_length=4096)
    if kind < 0.15:  # random bytes
        pieces.append(Piece(random_bytes(rng, rng.randint(0, 300))))
    else:  # valid traffic with garbage and damaged packets among it
        for _ in range(rng.randint(1, 8)):
            what = rng.random()
            if what < 0.2:
                pieces.append(Piece(random_bytes(rng, rng.randint(1, 30))))
            pkt = packet()
            raw = pkt.encode()
            if what > 0.6:
                pieces.append(Piece(_damaged(rng, raw)))
            else:
                pieces.append(Piece(raw, pkt))
    stream_len = sum(len(p.data) for p in pieces)
    fast = next((p.packet for p in pieces if isinstance(p.packet, p2.FastStatusPacket)), None)
    lengths = None
    if fast is not None and rng.random() < 0.7:
        lengths = tuple(len(e.data) for e in fast.entries)
        if rng.random() < 0.2:  # a wrong declaration: the parser must infer the layout
            lengths = (*lengths, 4)
    return StreamCase(protocol, tuple(pieces), tuple(chunking(rng, stream_len)), receives,
                      max_length=rng.choice((4096, 1024, 128)), fast_lengths=lengths)


def crafted_waiting_stream(rng: random.Random, protocol: int, size: int | None = None) -> bytes:
    """A packet whose LEN makes the parser wait, then a false header every few bytes whose
    LEN also reaches far (each a complete candidate with a bad CRC): issue 9 item 5."""
    size = size or rng.choice((256, 1024, 4096))
    if protocol == 2:
        first = rng.choice((0x0FFF, 0x1000, 0x0800))
        out = p2.HEADER + bytes((1, first & 0xFF, first >> 8))
        while len(out) < size:
            inner = rng.randint(3, 0x0FFF)
            out += p2.HEADER + bytes((rng.randint(0, 252), inner & 0xFF, inner >> 8))
        return out[:size]
    out = b"\xff\xff\x01\xff"
    while len(out) < size:
        out += b"\xff\xff" + bytes((rng.randint(0, 0xFD), rng.randint(2, 0xFF)))
    return out[:size]


def stream_case(protocol: int, pieces: Sequence[Piece], chunks: Sequence[int],
                **kwargs: Any) -> StreamCase:
    """A case from pieces (for the hypothesis strategies)."""
    return StreamCase(protocol, tuple(pieces), tuple(chunks), **kwargs)
