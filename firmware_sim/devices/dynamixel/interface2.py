"""Protocol 2.0 *interface* of the simulated servos: instruction packet -> replies.

Implements the instruction set of reference/dynamixel.md §1.3 on top of the
codec in ``protocols.dynamixel`` (no framing or CRC code here):

* unicast instructions are answered by the addressed servo according to its
  Status Return Level (0 PING only, 1 + READ, 2 all) [inc:status_return_lv];
  a servo whose Secondary(Shadow) ID matches executes the instruction
  silently;
* broadcast (0xFE): only PING, SYNC_READ, BULK_READ and the fast variants are
  answered [P2 "Packet ID"]; FACTORY_RESET 0xFF by broadcast is ignored;
* SYNC_READ / BULK_READ: one status packet per servo in request order; the
  chain stops at the first listed servo that does not answer (missing,
  muted, booting), as every later servo waits for its predecessor's status
  [P2; ROBOTIS in ROBOTIS-GIT/DynamixelSDK#364];
* FAST_SYNC_READ / FAST_BULK_READ: one combined packet with running CRCs
  (:class:`FastStatusPacket`), truncated after the last servo that answered;
  models without fast-read support (MX-64) ignore these instructions;
* a packet with a bad CRC addressed to one servo gets a CRC Error status.

Replies are returned as :class:`Reply` items in wire order; the bus schedules
them (return delays, chaining) on the pty as one transmission.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field

from protocols.dynamixel import (
    BROADCAST_ID,
    Instruction,
    InstructionPacket,
    ProtocolError,
    StatusPacket,
    decode_backup,
    decode_bulk_read,
    decode_bulk_write,
    decode_clear,
    decode_factory_reset,
    decode_read,
    decode_sync_read,
    decode_sync_write,
    decode_write,
)
from protocols.dynamixel.crc import crc16
from protocols.dynamixel.protocol2 import FactoryResetMode
from protocols.dynamixel.status import ErrorNumber

from .memory import WriteRefused
from .servo import SimulatedServo

ERR_RESULT_FAIL = int(ErrorNumber.RESULT_FAIL)
ERR_INSTRUCTION = int(ErrorNumber.INSTRUCTION)
ERR_CRC = int(ErrorNumber.CRC)
ERR_DATA_LENGTH = int(ErrorNumber.DATA_LENGTH)

#: Fast reply header: FF FF FD 00, ID 0xFE, LEN (filled in), STATUS 0x55 [P2 "Fast Sync Read"]
FAST_HEADER = b"\xff\xff\xfd\x00\xfe\x00\x00\x55"

#: FACTORY_RESET option -> items kept [P2 "Factory Reset"]
FACTORY_KEEP: dict[int, tuple[str, ...]] = {
    FactoryResetMode.ALL: (),
    FactoryResetMode.EXCEPT_ID: ("ID",),
    FactoryResetMode.EXCEPT_ID_AND_BAUD: ("ID", "Baud Rate"),
}


@dataclass(slots=True)
class Reply:
    """Bytes one servo puts on the line; ``after`` runs once they are queued. ``cut``:
    the bytes already stop mid-packet (a ``truncate`` fault) and nothing follows them."""

    servo: SimulatedServo
    data: bytes
    after: list[Callable[[], None]] = field(default_factory=list)
    cut: bool = False


def _status(servo: SimulatedServo, packet_id: int, error: int = 0, params: bytes = b"") -> bytes:
    return StatusPacket(packet_id, servo.status_error(error), params).encode()


class Protocol2Interface:
    """Serves Protocol 2.0 instruction packets for the servos that hear them."""

    def __init__(self, *, fast_read: bool) -> None:
        self.fast_read = fast_read

    def handle(self, packet: InstructionPacket, servos: Mapping[int, SimulatedServo]
               ) -> Iterable[Reply]:
        """Execute ``packet`` on ``servos`` (id -> servo) and return the replies."""
        inst = packet.instruction
        pid = packet.id
        try:
            if inst in (Instruction.SYNC_READ, Instruction.FAST_SYNC_READ,
                        Instruction.BULK_READ, Instruction.FAST_BULK_READ,
                        Instruction.SYNC_WRITE, Instruction.BULK_WRITE):
                if pid != BROADCAST_ID:
                    return []
                return self._group(packet, servos)
        except ProtocolError:
            return []  # malformed group instruction: nobody can tell it is theirs
        replies: list[Reply] = []
        if pid == BROADCAST_ID:
            for sid in sorted(servos):
                servo = servos[sid]
                if servo.available:
                    servo.note_packet()
                    reply = self._single(packet, servo, sid, broadcast=True)
                    if reply is not None and inst == Instruction.PING:
                        replies.append(reply)
            return replies
        target = servos.get(pid)
        if target is not None and target.available:
            target.note_packet()
            reply = self._single(packet, target, pid, broadcast=False)
            if reply is not None:
                replies.append(reply)
        for shadow in servos.values():
            if shadow is not target and shadow.available and _shadow_id(shadow) == pid:
                shadow.note_packet()
                self._single(packet, shadow, pid, broadcast=True)  # executes, never answers
        return replies

    def crc_error(self, packet_id: int | None, servos: Mapping[int, SimulatedServo]
                  ) -> list[Reply]:
        """Status with CRC Error for a corrupt packet addressed to one servo."""
        if packet_id is None or packet_id == BROADCAST_ID:
            return []
        servo = servos.get(packet_id)
        if servo is None or not servo.available or _srl(servo) < 2:
            return []
        return [Reply(servo, _status(servo, packet_id, ERR_CRC))]

    # ------------------------------------------------------------ one servo
    def _single(self, packet: InstructionPacket, servo: SimulatedServo, pid: int, *,
                broadcast: bool) -> Reply | None:
        inst = packet.instruction
        params = packet.params
        srl = _srl(servo)
        if inst == Instruction.PING:
            model = servo.model_number
            return Reply(servo, _status(servo, pid, 0, bytes(
                (model & 0xFF, model >> 8, servo.firmware_version))))
        if inst == Instruction.READ:
            if broadcast:
                return None
            try:
                address, length = decode_read(params)
                data = servo.host_read(address, length)
            except ProtocolError:
                return self._answer(servo, pid, ERR_DATA_LENGTH, srl >= 1)
            except WriteRefused as exc:
                return self._answer(servo, pid, exc.error, srl >= 1)
            return Reply(servo, _status(servo, pid, 0, data)) if srl >= 1 else None
        error = 0
        after: list[Callable[[], None]] = []
        if inst in (Instruction.WRITE, Instruction.REG_WRITE):
            store = servo.host_write if inst == Instruction.WRITE else servo.reg_write
            try:
                address, data = decode_write(params)
                store(address, data)
            except ProtocolError:
                error = ERR_DATA_LENGTH
            except WriteRefused as exc:
                error = exc.error
        elif inst == Instruction.ACTION:
            error = servo.action()
        elif inst == Instruction.REBOOT:
            after.append(servo.reboot)
        elif inst == Instruction.FACTORY_RESET:
            try:
                mode = decode_factory_reset(params)
            except ProtocolError:
                error = ERR_DATA_LENGTH
            else:
                if broadcast and mode == FactoryResetMode.ALL:
                    return None  # refused by broadcast [P2 "Factory Reset"]
                keep = FACTORY_KEEP[mode]
                after.append(lambda: servo.factory_reset(keep))
        elif inst == Instruction.CLEAR:
            try:
                decode_clear(params)
            except ProtocolError:
                error = ERR_DATA_LENGTH
            else:
                error = servo.clear_multi_turn()
        elif inst == Instruction.CONTROL_TABLE_BACKUP:
            try:
                restore = decode_backup(params)
            except ProtocolError:
                error = ERR_DATA_LENGTH
            else:
                error = servo.backup(restore)
        else:
            error = ERR_INSTRUCTION
        if broadcast:
            for action in after:
                action()
            return None
        reply = self._answer(servo, pid, error, srl >= 2)
        if reply is None:
            for action in after:
                action()
            return None
        reply.after = after
        return reply

    @staticmethod
    def _answer(servo: SimulatedServo, pid: int, error: int, answers: bool) -> Reply | None:
        return Reply(servo, _status(servo, pid, error)) if answers else None

    # ------------------------------------------------------------ groups
    def _group(self, packet: InstructionPacket, servos: Mapping[int, SimulatedServo]
               ) -> Iterable[Reply]:
        inst = packet.instruction
        if inst == Instruction.SYNC_WRITE:
            address, _, data_by_id = decode_sync_write(packet.params)
            for sid, data in data_by_id.items():
                self._group_write(servos.get(sid), address, data)
            return []
        if inst == Instruction.BULK_WRITE:
            for sid, address, data in decode_bulk_write(packet.params):
                self._group_write(servos.get(sid), address, data)
            return []
        if inst in (Instruction.SYNC_READ, Instruction.FAST_SYNC_READ):
            address, length, ids = decode_sync_read(packet.params)
            requests = [(sid, address, length) for sid in ids]
        else:
            requests = decode_bulk_read(packet.params)
        fast = inst in (Instruction.FAST_SYNC_READ, Instruction.FAST_BULK_READ)
        if fast and not self.fast_read:
            return []  # MX-64(2.0) does not implement fast reads: silence
        for sid, _, _ in requests:
            servo = servos.get(sid)
            if servo is not None and servo.available:
                servo.note_packet()
        if not fast:
            return self._chain(requests, servos)
        return self._fast_chain(requests, servos)

    @staticmethod
    def _fast_chain(requests: list[tuple[int, int, int]], servos: Mapping[int, SimulatedServo]
                    ) -> list[Reply]:
        """The combined FAST_SYNC/BULK_READ reply, truncated after the last servo that
        answered.

        Each servo appends ERR ID DATA and the running CRC-16 over every byte sent so
        far (header included) [P2 "Fast Sync Read"]. The first servo sends LEN for
        the whole list, so a truncated reply is a short packet whose CRCs still
        check up to the gap -- what a host needs to tell which servos answered.
        """
        full_len = 1 + sum(length + 4 for _, _, length in requests)
        out = bytearray(FAST_HEADER)
        out[5:7] = full_len.to_bytes(2, "little")
        first: SimulatedServo | None = None
        crc = 0
        start = 0
        for sid, address, length in requests:
            servo = servos.get(sid)
            if servo is None or not servo.available or _srl(servo) < 1:
                break  # everyone after it waits for a status that never comes
            try:
                data = servo.host_read(address, length)
                error = 0
            except WriteRefused as exc:
                data, error = bytes(length), exc.error
            out.append(servo.status_error(error))
            out.append(servo.id)
            if servo.truncates:  # fault: the reply stops inside this servo's block
                out += data[:length // 2]
                return [Reply(first or servo, bytes(out), cut=True)]
            out += data
            crc = crc16(memoryview(out)[start:], crc)
            start = len(out)  # the next CRC also covers these two CRC bytes
            out += crc.to_bytes(2, "little")
            first = first or servo
        if first is None:
            return []
        return [Reply(first, bytes(out))]

    @staticmethod
    def _chain(requests: list[tuple[int, int, int]], servos: Mapping[int, SimulatedServo]
               ) -> list[Reply]:
        """SYNC/BULK READ statuses in request order (the bus sends them as one chain)."""
        replies: list[Reply] = []
        for sid, address, length in requests:
            servo = servos.get(sid)
            if servo is None or not servo.available or _srl(servo) < 1:
                break  # everyone after it waits for a status that never comes
            try:
                data = servo.host_read(address, length)
            except WriteRefused as exc:
                replies.append(Reply(servo, _status(servo, servo.id, exc.error)))
            else:
                replies.append(Reply(servo, _status(servo, servo.id, 0, data)))
        return replies

    @staticmethod
    def _group_write(servo: SimulatedServo | None, address: int, data: bytes) -> None:
        if servo is None or not servo.available:
            return
        servo.note_packet()
        servo.group_write(address, data)


def _srl(servo: SimulatedServo) -> int:
    return servo.status_return_level


def _shadow_id(servo: SimulatedServo) -> int:
    return servo.shadow_id
