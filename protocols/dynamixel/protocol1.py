"""Dynamixel Protocol 1.0 instructions: builders (host side) and parameter decoders (device side).

Parameter layouts follow the e-manual "Protocol 1.0" instruction sections.
The packet types and the stream parser are re-exported here, so
``protocol1`` is the one module a caller needs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from .errors import ProtocolError
from .packet1 import (
    BROADCAST_ID1,
    HEADER1,
    MAX_ID1,
    MAX_PARAMS1,
    ErrorBit1,
    Instruction1,
    InstructionPacket1,
    StatusPacket1,
    check_id1,
    check_u8,
    checksum,
    describe_error1,
    frame1,
)
from .parser1 import ParserEvent1, Protocol1Parser
from .stream import Discarded, DiscardReason, Echo

__all__ = [
    "BROADCAST_ID1",
    "HEADER1",
    "MAX_ID1",
    "MAX_PARAMS1",
    "DiscardReason",
    "Discarded",
    "Echo",
    "ErrorBit1",
    "Instruction1",
    "InstructionPacket1",
    "ParserEvent1",
    "Protocol1Parser",
    "ProtocolError",
    "StatusPacket1",
    "action",
    "bulk_read",
    "checksum",
    "decode_bulk_read",
    "decode_ping_status",
    "decode_read",
    "decode_sync_write",
    "decode_write",
    "describe_error1",
    "factory_reset",
    "frame1",
    "ping",
    "read",
    "reg_write",
    "sync_write",
    "write",
]


# ---------------------------------------------------------------- builders


def ping(packet_id: int) -> InstructionPacket1:
    return InstructionPacket1(packet_id, Instruction1.PING)


def read(packet_id: int, address: int, length: int) -> InstructionPacket1:
    """READ ``length`` bytes at ``address`` (both one byte in Protocol 1.0)."""
    check_u8(address, "read address")
    check_u8(length, "read length")
    return InstructionPacket1(packet_id, Instruction1.READ, bytes((address, length)))


def write(packet_id: int, address: int, data: bytes) -> InstructionPacket1:
    check_u8(address, "write address")
    return InstructionPacket1(packet_id, Instruction1.WRITE, bytes((address,)) + bytes(data))


def reg_write(packet_id: int, address: int, data: bytes) -> InstructionPacket1:
    check_u8(address, "reg_write address")
    return InstructionPacket1(packet_id, Instruction1.REG_WRITE, bytes((address,)) + bytes(data))


def action(packet_id: int) -> InstructionPacket1:
    return InstructionPacket1(packet_id, Instruction1.ACTION)


def factory_reset(packet_id: int) -> InstructionPacket1:
    """FACTORY_RESET (Protocol 1.0 takes no option byte)."""
    return InstructionPacket1(packet_id, Instruction1.FACTORY_RESET)


def sync_write(address: int, length: int, data_by_id: Mapping[int, bytes]) -> InstructionPacket1:
    """SYNC_WRITE: params ``address, length, [ID, data * length] * N``; LEN = (L+1)*N + 4."""
    check_u8(address, "sync_write address")
    check_u8(length, "sync_write length")
    if not data_by_id:
        raise ProtocolError("sync_write", "needs at least one servo")
    parts = [bytes((address, length))]
    for servo_id, data in data_by_id.items():
        check_id1(servo_id, "sync_write", broadcast=False)
        if len(data) != length:
            raise ProtocolError(
                "sync_write", f"ID {servo_id}: {len(data)} data bytes, expected {length}"
            )
        parts.append(bytes((servo_id,)) + bytes(data))
    return InstructionPacket1(BROADCAST_ID1, Instruction1.SYNC_WRITE, b"".join(parts))


def bulk_read(items: Sequence[tuple[int, int, int]]) -> InstructionPacket1:
    """BULK_READ (MX series) of (id, address, length): params ``00, [length, ID, address] * N``."""
    if not items:
        raise ProtocolError("bulk_read", "needs at least one servo")
    ids = [i[0] for i in items]
    if len(set(ids)) != len(ids):
        raise ProtocolError("bulk_read", f"duplicate IDs in {ids}")
    parts = [b"\x00"]
    for servo_id, address, length in items:
        check_id1(servo_id, "bulk_read", broadcast=False)
        check_u8(address, f"bulk_read address (ID {servo_id})")
        check_u8(length, f"bulk_read length (ID {servo_id})")
        parts.append(bytes((length, servo_id, address)))
    return InstructionPacket1(BROADCAST_ID1, Instruction1.BULK_READ, b"".join(parts))


# ---------------------------------------------------------------- decoders (device side)


def decode_read(params: bytes) -> tuple[int, int]:
    """READ parameters → (address, length)."""
    if len(params) != 2:
        raise ProtocolError(
            "READ parameters", f"expected 2 bytes (address, length), got {len(params)}"
        )
    return params[0], params[1]


def decode_write(params: bytes) -> tuple[int, bytes]:
    """WRITE / REG_WRITE parameters → (address, data)."""
    if len(params) < 2:
        raise ProtocolError("WRITE parameters", f"expected address + data, got {len(params)} bytes")
    return params[0], bytes(params[1:])


def decode_sync_write(params: bytes) -> tuple[int, int, dict[int, bytes]]:
    """SYNC_WRITE parameters → (address, length, {id: data})."""
    if len(params) < 2:
        raise ProtocolError(
            "SYNC_WRITE parameters", f"expected address and length, got {len(params)} bytes"
        )
    address, length = params[0], params[1]
    rest = len(params) - 2
    if length == 0 or rest == 0 or rest % (length + 1):
        raise ProtocolError(
            "SYNC_WRITE parameters",
            f"{rest} bytes are not whole blocks of ID + {length} data bytes",
        )
    ids = [params[p] for p in range(2, len(params), length + 1)]
    if len(set(ids)) != len(ids):  # as in Protocol 2.0's decoder: one block per servo
        raise ProtocolError("SYNC_WRITE parameters", f"an ID appears more than once in {ids}")
    return (
        address,
        length,
        {
            params[p]: bytes(params[p + 1 : p + 1 + length])
            for p in range(2, len(params), length + 1)
        },
    )


def decode_bulk_read(params: bytes) -> list[tuple[int, int, int]]:
    """BULK_READ parameters → [(id, address, length)] in reply order."""
    if len(params) < 4 or (len(params) - 1) % 3 or params[0] != 0:
        raise ProtocolError(
            "BULK_READ parameters",
            f"expected 00 then [length, ID, address] blocks, got {len(params)} bytes",
        )
    items = [(params[p + 1], params[p + 2], params[p]) for p in range(1, len(params), 3)]
    ids = [i[0] for i in items]
    if len(set(ids)) != len(ids):
        raise ProtocolError("BULK_READ parameters", f"an ID appears more than once in {ids}")
    return items


def decode_ping_status(params: bytes) -> None:
    """A Protocol 1.0 PING status carries no parameters (the model is read at address 0)."""
    if params:
        raise ProtocolError("PING status parameters", f"expected none, got {len(params)} bytes")
