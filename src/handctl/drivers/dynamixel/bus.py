"""``DynamixelBus``: the host side of one Dynamixel bus (Protocol 1.0 or 2.0).

What it adds over a bare codec, and where it differs from ROBOTIS's SDK
(reference/dynamixel.md §3):

* **Timeouts from wire time** and **no busy waiting** (:mod:`.link`): the
  thread sleeps in the kernel until the whole expected reply is there.
* **Group reads keep every servo's error byte** (:mod:`.group`); a missing
  servo raises :class:`DynamixelTimeout` naming it, with what did arrive in
  ``.partial``.
* **A whole hand per cycle** (:mod:`.fast`): :meth:`group_reader` reads
  several items of N servos into SI numpy arrays, :meth:`group_writer` writes
  one item from an array, without per-servo objects.
* **Typed failures** naming the servo and the cause (timeout, corrupt packet,
  error number, hardware alert), retried ``retries`` times where a retry is
  safe (reads, and writes that are answered).
* **Units and limits**: items by control-table name, values in SI units, and
  every write checked against the item's range and any user limit before it
  is sent (:class:`~handctl.errors.LimitError`).
* **Recovery in one call** after a hardware-error shutdown (:meth:`recover`,
  the policy in :mod:`.recovery`).

Alert policy: a read whose reply carries the alert bit still returns its data
(the servo answers reads while shut down; Hardware Error Status must stay
readable) and the servo is added to :attr:`alerts`; a write answered with the
alert bit raises :class:`HardwareError`, because a shut-down servo will not act
on it.

The sans-I/O side (requests, what they await, reply matching, echo) is
:mod:`protocols.dynamixel.conversation`; this package keeps the I/O, the
deadlines and the retries.
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import AbstractContextManager
from typing import TYPE_CHECKING

from protocols.dynamixel.ids import BROADCAST_ID

from .errors import CorruptPacketError, StatusError
from .group import GroupAccess
from .recovery import RecoveryReport, recover

if TYPE_CHECKING:  # numpy is imported with the whole-hand path only (a CLI starts faster)
    from .fast import GroupReader, GroupWriter


class DynamixelBus(GroupAccess, AbstractContextManager["DynamixelBus"]):
    """A half-duplex Dynamixel bus on a serial port (endpoint, path or pyserial URL).

    ``DynamixelBus(port, baud=1_000_000, protocol=2, *, echo=False,
    direction="none", host_latency_s=0.010, return_delay_s=0.0005, retries=2,
    status_return_level=2)``: ``host_latency_s`` is what a USB adapter adds to
    every reply (FTDI latency timer at 16 ms: 0.02; at 1 ms: 0.002),
    ``return_delay_s`` the servos' Return Delay Time assumed for deadlines,
    ``status_return_level`` what the servos are set to answer (1: writes get
    no status, so none is awaited).
    """

    # ------------------------------------------------------------ single-servo access
    def read_raw(self, servo_id: int, address: int, length: int) -> bytes:
        """READ ``length`` bytes at ``address``."""
        with self._supported(servo_id):  # Status Return Level 0: the servos answer PING only
            request = self.requests.read(servo_id, address, length)
        reply = self.link.exchange(request)[0]
        self._check_status(reply, request.what, writing=False)
        if len(reply.data) != length:
            raise CorruptPacketError(servo_id, f"{request.what} returned {len(reply.data)} "
                                               "bytes", device=self.device)
        return reply.data

    def write_raw(self, servo_id: int, address: int, data: bytes) -> None:
        """WRITE ``data`` at ``address`` (answered unless broadcast or SRL < 2)."""
        request = self.requests.write(servo_id, address, data)
        for reply in self.link.exchange(request):
            self._check_status(reply, request.what, writing=True)

    def read(self, servo_id: int, name: str) -> int:
        """Read control-table item ``name`` as its raw integer value."""
        table = self.table(servo_id)
        item = table.item(name)
        return table.decode(name, self.read_raw(servo_id, item.address, item.size))

    def read_value(self, servo_id: int, name: str) -> float:
        """Read item ``name`` in SI units (rad, rad/s, A, V, °C, s, %)."""
        return self.table(servo_id).from_raw(name, self.read(servo_id, name))

    def write(self, servo_id: int, name: str, raw: int) -> None:
        """Write item ``name`` as a raw integer, after the limit check."""
        table = self.table(servo_id)
        self.check_limits(servo_id, name, raw)
        item = table.item(name)
        try:
            self.write_raw(servo_id, item.address, table.encode(name, raw))
        except StatusError as exc:
            if item.area == "EEPROM" and exc.code & 0x7F == 7:
                exc.args = (f"{exc.args[0]} — {name} is an EEPROM item: turn torque off first",)
            raise

    def write_value(self, servo_id: int, name: str, value_si: float) -> None:
        """Write item ``name`` given in SI units (refused with LimitError if it cannot be)."""
        self.write(servo_id, name, self.to_raw(servo_id, name, value_si))

    # ------------------------------------------------------------ a whole hand per cycle
    def group_reader(self, ids: Sequence[int], names: Sequence[str], *,
                     fast: bool = True) -> GroupReader:
        """A compiled group read of ``names`` from ``ids`` into SI arrays (see :mod:`.fast`)."""
        from .fast import GroupReader

        return GroupReader(self, ids, names, fast=fast)

    def group_writer(self, ids: Sequence[int], name: str) -> GroupWriter:
        """A compiled SYNC_WRITE of item ``name`` to ``ids`` from an SI (or raw) array."""
        from .fast import GroupWriter

        return GroupWriter(self, ids, name)

    # ------------------------------------------------------------ maintenance
    def reboot(self, servo_id: int, *, wait_s: float = 1.0) -> None:
        """REBOOT a servo and wait until it answers PING again."""
        with self._supported(servo_id):
            request = self.requests.reboot(servo_id)
        # below Status Return Level 2 the servo sends no status for a REBOOT
        for reply in self.link.exchange(request, safe_to_retry=False):
            self._check_status(reply, "REBOOT", writing=False)
        self._wait_for(servo_id, wait_s)

    def factory_reset(self, servo_id: int, mode: int = 0x02) -> None:
        """FACTORY_RESET (0xFF all, 0x01 keep ID, 0x02 keep ID and baud rate).

        After 0xFF the servo answers as ID 1 at its default baud rate; its
        control table is forgotten here either way.
        """
        with self._supported(servo_id):
            request = self.requests.factory_reset(servo_id, mode)
        for reply in self.link.exchange(request, safe_to_retry=False):  # none below SRL 2
            self._check_status(reply, "FACTORY_RESET", writing=False)
        self.tables.pop(servo_id, None)

    def reg_write(self, servo_id: int, name: str, raw: int) -> None:
        """REG_WRITE item ``name``: held until :meth:`action`."""
        table = self.table(servo_id)
        self.check_limits(servo_id, name, raw)
        item = table.item(name)
        request = self.requests.reg_write(servo_id, item.address, table.encode(name, raw))
        reply = self.link.exchange(request)[0]
        self._check_status(reply, f"REG_WRITE {name}", writing=True)

    def action(self, servo_id: int = BROADCAST_ID) -> None:
        """ACTION: run the registered writes (broadcast by default, no reply then)."""
        self.link.exchange(self.requests.action(servo_id), safe_to_retry=False)

    def recover(self, servo_id: int) -> RecoveryReport:
        """Bring a servo back after a hardware-error shutdown (policy: :mod:`.recovery`)."""
        return recover(self, servo_id)

    def close(self) -> None:
        """Close the port (also on leaving a ``with`` block)."""
        self.port.close()

    def __exit__(self, *exc: object) -> None:
        self.close()
