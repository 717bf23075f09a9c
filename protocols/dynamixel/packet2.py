"""Dynamixel Protocol 2.0 packets: framing, byte stuffing, the packet types.

Framing (e-manual "Protocol 2.0", Instruction Packet / Status Packet)::

    FF FF FD 00 | ID | LEN_L LEN_H | INST | [ERR] | params... | CRC_L CRC_H

``LEN`` = number of bytes after it (INST, ERR for status, params, CRC), counted
*after* byte stuffing. Byte stuffing ("Packet Process"): inside INST..last
parameter every ``FF FF FD`` becomes ``FF FF FD FD``; LEN is then set and the
CRC (:mod:`.crc`) computed over the stuffed packet from the header on. The
combined reply to FAST_SYNC_READ / FAST_BULK_READ is never stuffed
(:class:`FastStatusPacket`). Multi-byte parameters are little endian.

This module is pure: bytes in, values out. Instruction builders and parameter
decoders are in :mod:`.protocol2`, the stream parser in :mod:`.parser2`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Final

from .crc import crc16
from .errors import ProtocolError
from .ids import BROADCAST_ID as BROADCAST_ID
from .ids import MAX_SERVO_ID
from .packet1 import instruction_name

# The status facts live in .status; re-exported for callers of this module.
from .status import ALERT_BIT as ALERT_BIT
from .status import ERROR_MEANING as ERROR_MEANING
from .status import ErrorNumber as ErrorNumber
from .status import describe_error as describe_error

HEADER: Final = b"\xff\xff\xfd\x00"
STUFF_PATTERN: Final = b"\xff\xff\xfd"
STUFFED_PATTERN: Final = b"\xff\xff\xfd\xfd"
MAX_ID: Final = MAX_SERVO_ID  # 0..252 address a servo; 0xFD and 0xFF are never IDs
FAST_REPLY_ID: Final = 0xFE  # the combined fast reply carries the broadcast ID


class Instruction(IntEnum):
    """Protocol 2.0 instruction codes (e-manual "Instruction")."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    CONTROL_TABLE_BACKUP = 0x20
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93
    FAST_BULK_READ = 0x9A


class FactoryResetMode(IntEnum):
    """Parameter 1 of FACTORY_RESET."""

    ALL = 0xFF
    EXCEPT_ID = 0x01
    EXCEPT_ID_AND_BAUD = 0x02


CLEAR_MULTI_TURN: Final = b"\x01\x44\x58\x4c\x22"  # CLEAR option 0x01 + fixed key "DXL\""
BACKUP_KEY: Final = b"\x43\x54\x52\x4c"  # "CTRL", after option 0x01 store / 0x02 restore
BACKUP_STORE: Final = 0x01
BACKUP_RESTORE: Final = 0x02


def stuff(body: bytes) -> bytes:
    """Insert the stuffing byte after every ``FF FF FD`` (sender side)."""
    if STUFF_PATTERN in body:
        return body.replace(STUFF_PATTERN, STUFFED_PATTERN)
    return body


def unstuff(body: bytes) -> bytes:
    """Remove stuffing bytes (receiver side); the inverse of :func:`stuff`."""
    if STUFF_PATTERN in body:
        return body.replace(STUFFED_PATTERN, STUFF_PATTERN)
    return body


def stuffing_valid(body: bytes) -> bool:
    """True if every ``FF FF FD`` in a stuffed body is followed by the stuffing ``FD``."""
    return body.count(STUFF_PATTERN) == body.count(STUFFED_PATTERN)


def frame(packet_id: int, body: bytes) -> bytes:
    """Wrap an unstuffed body (INST [ERR] params) into a complete packet."""
    body = stuff(body)
    length = len(body) + 2
    if length > 0xFFFF:
        raise ProtocolError("packet", f"LEN {length} after stuffing exceeds 65535")
    packet = HEADER + bytes((packet_id, length & 0xFF, length >> 8)) + body
    crc = crc16(packet)
    return packet + bytes((crc & 0xFF, crc >> 8))


def check_id(value: int, what: str, *, broadcast: bool) -> None:
    if not (0 <= value <= MAX_ID or (broadcast and value == BROADCAST_ID)):
        allowed = "0..252 or 254 (broadcast)" if broadcast else "0..252"
        raise ProtocolError(what, f"ID {value} out of range {allowed}")


def check_u16(value: int, what: str) -> None:
    if not 0 <= value <= 0xFFFF:
        raise ProtocolError(what, f"{value} does not fit in 2 bytes (0..65535)")


@dataclass(frozen=True, slots=True)
class InstructionPacket:
    """A host→servo packet: ``id`` (0..252 or 0xFE), instruction code, raw parameters."""

    id: int
    instruction: int
    params: bytes = b""

    def __post_init__(self) -> None:
        check_id(self.id, "instruction packet", broadcast=True)
        if not 0 <= self.instruction <= 0xFF or self.instruction == Instruction.STATUS:
            raise ProtocolError("instruction packet", f"invalid instruction {self.instruction}")

    def encode(self) -> bytes:
        """Stuffed, framed bytes with LEN and CRC."""
        return frame(self.id, bytes((self.instruction,)) + self.params)

    @property
    def name(self) -> str:
        """Instruction name, or hex code if undefined."""
        return instruction_name(Instruction, self.instruction)


class _ErrorByte:
    """What a Protocol 2.0 ERR byte says (for classes with an ``error`` field)."""

    __slots__ = ()
    error: int

    @property
    def alert(self) -> bool:
        """Bit 7 of ERR: the servo has a hardware error (see Hardware Error Status)."""
        return bool(self.error & ALERT_BIT)

    @property
    def error_number(self) -> int:
        """Bits 6..0 of ERR (0 = no error; see :class:`ErrorNumber`)."""
        return self.error & 0x7F


@dataclass(frozen=True, slots=True)
class StatusPacket(_ErrorByte):
    """A servo→host status packet: servo ``id``, ERR byte, raw parameters."""

    id: int
    error: int = 0
    params: bytes = b""

    def __post_init__(self) -> None:
        check_id(self.id, "status packet", broadcast=False)
        if not 0 <= self.error <= 0xFF:
            raise ProtocolError("status packet", f"error byte {self.error} out of 0..255")

    def encode(self) -> bytes:
        return frame(self.id, bytes((Instruction.STATUS, self.error)) + self.params)


@dataclass(frozen=True, slots=True)
class FastStatusEntry(_ErrorByte):
    """One servo's part of a fast sync/bulk read reply."""

    id: int
    error: int
    data: bytes


@dataclass(frozen=True, slots=True)
class FastStatusPacket:
    """The single combined reply to FAST_SYNC_READ / FAST_BULK_READ.

    Wire layout (e-manual "Fast Sync Read"), never byte-stuffed::

        FF FF FD 00 FE LEN_L LEN_H 55 | ERR1 ID1 D1.. CRC1 | ... | ERRn IDn Dn.. CRCn

    LEN = 1 + sum(len(data_k) + 4). CRC_k is the running CRC-16 over every byte
    from the header up to just before CRC_k (earlier CRC bytes included), so
    CRC_n is the packet CRC. This reproduces the e-manual example values
    0x0884, 0xCA16, 0x9ED1.
    """

    entries: tuple[FastStatusEntry, ...]

    def encode(self) -> bytes:
        if not self.entries:
            raise ProtocolError("fast status packet", "needs at least one entry")
        length = 1 + sum(len(e.data) + 4 for e in self.entries)
        check_u16(length, "fast status packet length")
        out = bytearray(HEADER)
        out += bytes((FAST_REPLY_ID, length & 0xFF, length >> 8, Instruction.STATUS))
        crc = 0
        start = 0
        for entry in self.entries:
            check_id(entry.id, "fast status entry", broadcast=False)
            out += bytes((entry.error, entry.id))
            out += entry.data
            crc = crc16(memoryview(out)[start:], crc)
            start = len(out)  # the next CRC also covers these two CRC bytes
            out += bytes((crc & 0xFF, crc >> 8))
        return bytes(out)

    def by_id(self) -> dict[int, FastStatusEntry]:
        return {e.id: e for e in self.entries}


def split_fast_body(
    packet: bytes, lengths: Sequence[int] | None
) -> tuple[FastStatusEntry, ...] | None:
    """Split a complete, CRC-checked fast reply into entries.

    ``packet`` is the whole packet, header to final CRC. With ``lengths`` (data
    length per servo in request order) the split is direct and only the final
    CRC is relied on, as the e-manual allows. Without, the layout is inferred
    from the running CRCs: a scan for the first position where the running CRC
    matches the next two bytes ends each entry; equal blocks are the fallback.
    Returns None if no layout fits, or if an entry names an ID no servo has
    (above 252: a packet whose CRC matched by chance).
    """
    body_end = len(packet)
    if lengths is not None:
        if 8 + sum(n + 4 for n in lengths) != body_end:
            return None
        entries = []
        pos = 8
        for n in lengths:
            entries.append(
                FastStatusEntry(packet[pos + 1], packet[pos], packet[pos + 2 : pos + 2 + n])
            )
            pos += n + 4
        return _servo_ids(tuple(entries))
    found = _servo_ids(_split_greedy(packet))
    if found is not None:
        return found
    # A false running-CRC match can derail the greedy scan; equal blocks (fast
    # sync read) are the fallback. A single block always "fits" (its CRC is the
    # packet CRC), so it is only reached through the greedy scan.
    span = body_end - 8
    for block in range(4, span):
        if span % block == 0:
            found = _servo_ids(_split_equal(packet, block))
            if found is not None:
                return found
    return None


def _servo_ids(entries: tuple[FastStatusEntry, ...] | None
               ) -> tuple[FastStatusEntry, ...] | None:
    """``entries`` if every one names a servo ID (0..252), else None."""
    if entries is None or any(e.id > MAX_ID for e in entries):
        return None
    return entries


def _split_equal(packet: bytes, block: int) -> tuple[FastStatusEntry, ...] | None:
    entries = []
    crc = 0
    start = 0
    for pos in range(8, len(packet), block):
        end = pos + block - 2
        crc = crc16(packet[start:end], crc)
        if packet[end] | (packet[end + 1] << 8) != crc:
            return None
        entries.append(FastStatusEntry(packet[pos + 1], packet[pos], packet[pos + 2 : end]))
        start = end
    return tuple(entries)


def _split_greedy(packet: bytes) -> tuple[FastStatusEntry, ...] | None:
    entries = []
    pos = 8
    crc = crc16(packet[:10])
    i = 10  # bytes [0, i) are in crc; an entry's CRC may follow ERR ID directly
    end = len(packet)
    while pos < end:
        while i + 2 <= end and packet[i] | (packet[i + 1] << 8) != crc:
            crc = crc16(packet[i : i + 1], crc)
            i += 1
        if i + 2 > end:
            return None
        entries.append(FastStatusEntry(packet[pos + 1], packet[pos], packet[pos + 2 : i]))
        crc = crc16(packet[i : i + 4], crc)  # this CRC plus the next ERR ID
        pos = i + 2
        i = pos + 2
    return tuple(entries)
