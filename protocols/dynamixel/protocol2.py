"""Dynamixel Protocol 2.0 instructions: builders (host side) and parameter decoders (device side).

Parameter layouts follow the e-manual "Protocol 2.0", section per instruction;
multi-byte fields are little endian. The packet types, framing and stuffing
live in :mod:`.packet2` and are re-exported here, so ``protocol2`` is the one
module a caller needs.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

from .errors import ProtocolError
from .packet2 import (
    ALERT_BIT,
    BACKUP_KEY,
    BACKUP_RESTORE,
    BACKUP_STORE,
    BROADCAST_ID,
    CLEAR_MULTI_TURN,
    ERROR_MEANING,
    FAST_REPLY_ID,
    HEADER,
    MAX_ID,
    ErrorNumber,
    FactoryResetMode,
    FastStatusEntry,
    FastStatusPacket,
    Instruction,
    InstructionPacket,
    StatusPacket,
    check_id,
    check_u16,
    describe_error,
    frame,
    split_fast_body,
    stuff,
    stuffing_valid,
    unstuff,
)
from .parser2 import ParserEvent, Protocol2Parser
from .stream import Discarded, DiscardReason

__all__ = [
    "ALERT_BIT",
    "BACKUP_KEY",
    "BACKUP_RESTORE",
    "BACKUP_STORE",
    "BROADCAST_ID",
    "CLEAR_MULTI_TURN",
    "ERROR_MEANING",
    "FAST_REPLY_ID",
    "HEADER",
    "MAX_ID",
    "DiscardReason",
    "Discarded",
    "ErrorNumber",
    "FactoryResetMode",
    "FastStatusEntry",
    "FastStatusPacket",
    "Instruction",
    "InstructionPacket",
    "ParserEvent",
    "Protocol2Parser",
    "ProtocolError",
    "StatusPacket",
    "action",
    "bulk_read",
    "bulk_write",
    "clear_multi_turn",
    "control_table_backup",
    "decode_backup",
    "decode_bulk_read",
    "decode_bulk_write",
    "decode_clear",
    "decode_factory_reset",
    "decode_ping_status",
    "decode_read",
    "decode_sync_read",
    "decode_sync_write",
    "decode_write",
    "describe_error",
    "factory_reset",
    "fast_bulk_read",
    "fast_sync_read",
    "frame",
    "ping",
    "ping_status",
    "read",
    "reboot",
    "reg_write",
    "split_fast_body",
    "stuff",
    "stuffing_valid",
    "sync_read",
    "sync_write",
    "unstuff",
    "write",
]


# ---------------------------------------------------------------- builders (host side)


def _u16(value: int) -> bytes:
    return bytes((value & 0xFF, value >> 8))


def ping(packet_id: int) -> InstructionPacket:
    """PING one servo, or all (0xFE: each answers in turn)."""
    return InstructionPacket(packet_id, Instruction.PING)


def read(packet_id: int, address: int, length: int) -> InstructionPacket:
    """READ ``length`` bytes from ``address``."""
    check_u16(address, "read address")
    check_u16(length, "read length")
    return InstructionPacket(packet_id, Instruction.READ, _u16(address) + _u16(length))


def write(packet_id: int, address: int, data: bytes) -> InstructionPacket:
    """WRITE ``data`` at ``address``."""
    check_u16(address, "write address")
    return InstructionPacket(packet_id, Instruction.WRITE, _u16(address) + bytes(data))


def reg_write(packet_id: int, address: int, data: bytes) -> InstructionPacket:
    """REG_WRITE: a write held until ACTION (sets Registered Instruction)."""
    check_u16(address, "reg_write address")
    return InstructionPacket(packet_id, Instruction.REG_WRITE, _u16(address) + bytes(data))


def action(packet_id: int) -> InstructionPacket:
    """ACTION: execute the registered write."""
    return InstructionPacket(packet_id, Instruction.ACTION)


def factory_reset(packet_id: int, mode: int = FactoryResetMode.ALL) -> InstructionPacket:
    """FACTORY_RESET with option 0xFF (all), 0x01 (keep ID) or 0x02 (keep ID and baud)."""
    if mode not in FactoryResetMode.__members__.values():
        raise ProtocolError("factory_reset mode", f"{mode} is not 0xFF, 0x01 or 0x02")
    return InstructionPacket(packet_id, Instruction.FACTORY_RESET, bytes((mode,)))


def reboot(packet_id: int) -> InstructionPacket:
    """REBOOT (the only way out of a hardware-error shutdown)."""
    return InstructionPacket(packet_id, Instruction.REBOOT)


def clear_multi_turn(packet_id: int) -> InstructionPacket:
    """CLEAR option 0x01: reset the multi-turn Present Position into one revolution."""
    return InstructionPacket(packet_id, Instruction.CLEAR, CLEAR_MULTI_TURN)


def control_table_backup(packet_id: int, restore: bool = False) -> InstructionPacket:
    """CONTROL_TABLE_BACKUP: store (0x01) or restore (0x02) the control table."""
    option = BACKUP_RESTORE if restore else BACKUP_STORE
    return InstructionPacket(
        packet_id, Instruction.CONTROL_TABLE_BACKUP, bytes((option,)) + BACKUP_KEY
    )


def _id_list(ids: Iterable[int], what: str) -> bytes:
    id_bytes = bytes(ids)
    if not id_bytes:
        raise ProtocolError(what, "needs at least one ID")
    for value in id_bytes:
        check_id(value, what, broadcast=False)
    if len(set(id_bytes)) != len(id_bytes):
        raise ProtocolError(what, f"duplicate IDs in {list(id_bytes)}")
    return id_bytes


def sync_read(address: int, length: int, ids: Iterable[int]) -> InstructionPacket:
    """SYNC_READ: the same item from several servos; one status packet each, in ID order."""
    check_u16(address, "sync_read address")
    check_u16(length, "sync_read length")
    params = _u16(address) + _u16(length) + _id_list(ids, "sync_read")
    return InstructionPacket(BROADCAST_ID, Instruction.SYNC_READ, params)


def fast_sync_read(address: int, length: int, ids: Iterable[int]) -> InstructionPacket:
    """FAST_SYNC_READ: as SYNC_READ, answered by one combined :class:`FastStatusPacket`."""
    check_u16(address, "fast_sync_read address")
    check_u16(length, "fast_sync_read length")
    params = _u16(address) + _u16(length) + _id_list(ids, "fast_sync_read")
    return InstructionPacket(BROADCAST_ID, Instruction.FAST_SYNC_READ, params)


def sync_write(address: int, length: int, data_by_id: Mapping[int, bytes]) -> InstructionPacket:
    """SYNC_WRITE ``length`` bytes at ``address`` on each servo; no reply."""
    check_u16(address, "sync_write address")
    check_u16(length, "sync_write length")
    if not data_by_id:
        raise ProtocolError("sync_write", "needs at least one servo")
    parts = [_u16(address), _u16(length)]
    for servo_id, data in data_by_id.items():
        check_id(servo_id, "sync_write", broadcast=False)
        if len(data) != length:
            raise ProtocolError(
                "sync_write", f"ID {servo_id}: {len(data)} data bytes, expected {length}"
            )
        parts.append(bytes((servo_id,)))
        parts.append(bytes(data))
    return InstructionPacket(BROADCAST_ID, Instruction.SYNC_WRITE, b"".join(parts))


def _bulk_read_params(items: Sequence[tuple[int, int, int]], what: str) -> bytes:
    if not items:
        raise ProtocolError(what, "needs at least one servo")
    _id_list((i[0] for i in items), what)  # each ID at most once (e-manual)
    parts = []
    for servo_id, address, length in items:
        check_u16(address, f"{what} address (ID {servo_id})")
        check_u16(length, f"{what} length (ID {servo_id})")
        parts.append(bytes((servo_id,)) + _u16(address) + _u16(length))
    return b"".join(parts)


def bulk_read(items: Sequence[tuple[int, int, int]]) -> InstructionPacket:
    """BULK_READ of (id, address, length) per servo; one status packet each, in order."""
    return InstructionPacket(
        BROADCAST_ID, Instruction.BULK_READ, _bulk_read_params(items, "bulk_read")
    )


def fast_bulk_read(items: Sequence[tuple[int, int, int]]) -> InstructionPacket:
    """FAST_BULK_READ: as BULK_READ, answered by one combined :class:`FastStatusPacket`."""
    params = _bulk_read_params(items, "fast_bulk_read")
    return InstructionPacket(BROADCAST_ID, Instruction.FAST_BULK_READ, params)


def bulk_write(items: Sequence[tuple[int, int, bytes]]) -> InstructionPacket:
    """BULK_WRITE of (id, address, data) per servo; no reply."""
    if not items:
        raise ProtocolError("bulk_write", "needs at least one servo")
    _id_list((i[0] for i in items), "bulk_write")
    parts = []
    for servo_id, address, data in items:
        check_u16(address, f"bulk_write address (ID {servo_id})")
        parts.append(bytes((servo_id,)) + _u16(address) + _u16(len(data)) + bytes(data))
    return InstructionPacket(BROADCAST_ID, Instruction.BULK_WRITE, b"".join(parts))


def ping_status(
    servo_id: int, model_number: int, firmware_version: int, error: int = 0
) -> StatusPacket:
    """The status reply to PING: model number (2 bytes LE) and firmware version."""
    check_u16(model_number, "ping status model number")
    if not 0 <= firmware_version <= 0xFF:
        raise ProtocolError("ping status firmware version", f"{firmware_version} not in 0..255")
    return StatusPacket(servo_id, error, _u16(model_number) + bytes((firmware_version,)))


# ---------------------------------------------------------------- decoders (device side)


def _get_u16(params: bytes, offset: int) -> int:
    return params[offset] | (params[offset + 1] << 8)


def decode_read(params: bytes) -> tuple[int, int]:
    """READ parameters → (address, length)."""
    if len(params) != 4:
        raise ProtocolError(
            "READ parameters", f"expected 4 bytes (address, length), got {len(params)}"
        )
    return _get_u16(params, 0), _get_u16(params, 2)


def decode_write(params: bytes) -> tuple[int, bytes]:
    """WRITE / REG_WRITE parameters → (address, data); data may not be empty."""
    if len(params) < 3:
        raise ProtocolError(
            "WRITE parameters", f"expected address + at least 1 data byte, got {len(params)} bytes"
        )
    return _get_u16(params, 0), bytes(params[2:])


def decode_sync_read(params: bytes) -> tuple[int, int, list[int]]:
    """SYNC_READ / FAST_SYNC_READ parameters → (address, length, ids in reply order)."""
    if len(params) < 5:
        raise ProtocolError(
            "SYNC_READ parameters", f"expected address, length and >= 1 ID, got {len(params)} bytes"
        )
    return _get_u16(params, 0), _get_u16(params, 2), list(params[4:])


def decode_sync_write(params: bytes) -> tuple[int, int, dict[int, bytes]]:
    """SYNC_WRITE parameters → (address, length, {id: data})."""
    if len(params) < 4:
        raise ProtocolError(
            "SYNC_WRITE parameters", f"expected address and length, got {len(params)} bytes"
        )
    address, length = _get_u16(params, 0), _get_u16(params, 2)
    rest = len(params) - 4
    if length == 0 or rest == 0 or rest % (length + 1):
        raise ProtocolError(
            "SYNC_WRITE parameters",
            f"{rest} bytes after address/length are not whole blocks of ID + {length} data bytes",
        )
    out: dict[int, bytes] = {}
    for pos in range(4, len(params), length + 1):
        if params[pos] in out:
            # As BULK_READ: a block per servo. (The e-manual does not say which block a
            # servo would take; no host sends two, so the packet is refused as malformed.)
            raise ProtocolError("SYNC_WRITE parameters",
                                f"ID {params[pos]} appears more than once")
        out[params[pos]] = bytes(params[pos + 1 : pos + 1 + length])
    return address, length, out


def decode_bulk_read(params: bytes) -> list[tuple[int, int, int]]:
    """BULK_READ / FAST_BULK_READ parameters → [(id, address, length)] in reply order."""
    if not params or len(params) % 5:
        raise ProtocolError(
            "BULK_READ parameters",
            f"{len(params)} bytes are not whole 5-byte blocks (ID, address, length)",
        )
    items = [
        (params[p], _get_u16(params, p + 1), _get_u16(params, p + 3))
        for p in range(0, len(params), 5)
    ]
    ids = [i[0] for i in items]
    if len(set(ids)) != len(ids):
        raise ProtocolError("BULK_READ parameters", f"an ID appears more than once in {ids}")
    return items


def decode_bulk_write(params: bytes) -> list[tuple[int, int, bytes]]:
    """BULK_WRITE parameters → [(id, address, data)]."""
    items: list[tuple[int, int, bytes]] = []
    pos = 0
    while pos < len(params):
        if len(params) - pos < 5:
            raise ProtocolError(
                "BULK_WRITE parameters", f"truncated block header at parameter {pos + 1}"
            )
        servo_id, address, length = (
            params[pos],
            _get_u16(params, pos + 1),
            _get_u16(params, pos + 3),
        )
        data = params[pos + 5 : pos + 5 + length]
        if length == 0 or len(data) != length:
            raise ProtocolError(
                "BULK_WRITE parameters",
                f"ID {servo_id}: declares {length} data bytes, has {len(data)}",
            )
        items.append((servo_id, address, bytes(data)))
        pos += 5 + length
    if not items:
        raise ProtocolError("BULK_WRITE parameters", "no blocks")
    return items


def decode_factory_reset(params: bytes) -> FactoryResetMode:
    """FACTORY_RESET parameter → mode (0xFF all, 0x01 keep ID, 0x02 keep ID and baud)."""
    if len(params) != 1 or params[0] not in FactoryResetMode.__members__.values():
        raise ProtocolError(
            "FACTORY_RESET parameters",
            f"expected one byte 0xFF/0x01/0x02, got {bytes(params).hex(' ')!r}",
        )
    return FactoryResetMode(params[0])


def decode_clear(params: bytes) -> None:
    """CLEAR parameters: only option 0x01 with the fixed key 44 58 4C 22 is defined."""
    if bytes(params) != CLEAR_MULTI_TURN:
        raise ProtocolError(
            "CLEAR parameters", f"expected 01 44 58 4c 22, got {bytes(params).hex(' ')!r}"
        )


def decode_backup(params: bytes) -> bool:
    """CONTROL_TABLE_BACKUP parameters → True for restore (0x02), False for store (0x01)."""
    if (
        len(params) != 5
        or params[0] not in (BACKUP_STORE, BACKUP_RESTORE)
        or bytes(params[1:]) != BACKUP_KEY
    ):
        raise ProtocolError(
            "CONTROL_TABLE_BACKUP parameters",
            f"expected 01|02 43 54 52 4c, got {bytes(params).hex(' ')!r}",
        )
    return params[0] == BACKUP_RESTORE


def decode_ping_status(params: bytes) -> tuple[int, int]:
    """PING status parameters → (model_number, firmware_version)."""
    if len(params) != 3:
        raise ProtocolError(
            "PING status parameters", f"expected 3 bytes (model, firmware), got {len(params)}"
        )
    return _get_u16(params, 0), params[2]
