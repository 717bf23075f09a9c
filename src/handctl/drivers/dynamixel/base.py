"""The core of :class:`~.bus.DynamixelBus`: its port and conversation, the servos it
knows (models, control tables), discovery, and the limit and status checks every
access goes through."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar, overload

from handctl.errors import LimitError
from handctl.transports.serial_port import Direction, SerialPort
from protocols.dynamixel.control_table import ControlItem, ControlTable
from protocols.dynamixel.conversation import Conversation, Reply
from protocols.dynamixel.errors import ControlTableError
from protocols.dynamixel.ids import BROADCAST_ID
from protocols.dynamixel.requests import Request, UnsupportedInstruction
from protocols.dynamixel.status import (
    alert_mask,
    error_names,
    failure_mask,
    is_alert,
    is_failure,
)

from .errors import (
    CorruptPacketError,
    DynamixelError,
    DynamixelTimeout,
    HardwareError,
    StatusError,
    UnsupportedError,
)
from .link import BusStats, Link


@dataclass(frozen=True, slots=True)
class PingResult:
    """A servo that answered PING."""

    id: int
    model_number: int
    firmware: int | None
    model_name: str


@dataclass(frozen=True, slots=True)
class ServoData:
    """One servo's part of a group read: raw bytes and its status error byte."""

    id: int
    data: bytes
    error: int
    alert: bool

    def raw(self, table: ControlTable, name: str, start_address: int) -> int:
        """Decode item ``name`` from this block, which starts at ``start_address``."""
        return self.raw_item(table.item(name), start_address)

    def raw_item(self, item: ControlItem, start_address: int) -> int:
        """Decode ``item`` from this block, which starts at ``start_address``."""
        offset = item.address - start_address
        return int.from_bytes(self.data[offset : offset + item.size], "little",
                              signed=item.signed)


T = TypeVar("T")


class _Read(Generic[T]):
    """A bus attribute that lives on its link or conversation (``owner``), read through."""

    def __init__(self, owner: str, doc: str) -> None:
        self.owner = owner
        self.__doc__ = doc
        self.name = ""

    def __set_name__(self, cls: type, name: str) -> None:
        self.name = name

    @overload
    def __get__(self, obj: None, cls: type | None = None) -> _Read[T]: ...
    @overload
    def __get__(self, obj: object, cls: type | None = None) -> T: ...
    def __get__(self, obj: object | None, cls: type | None = None) -> T | _Read[T]:
        if obj is None:
            return self
        value: T = getattr(getattr(obj, self.owner), self.name)
        return value


class _Forward(_Read[T]):
    """As :class:`_Read`, written through too."""

    def __set__(self, obj: object, value: T) -> None:
        setattr(getattr(obj, self.owner), self.name, value)


class BusBase:
    """A half-duplex Dynamixel bus on a serial port: what every kind of access shares."""

    #: Per-ID answer slot of a broadcast PING beyond the status bytes. The e-manual
    #: only says servos answer "according to their arranged order"; a servo with a
    #: high ID answers late even when it is alone (ROBOTIS-GIT/Dynamixel2Arduino#106).
    #: ROBOTIS's SDK waits 3 ms per possible ID, and so do we.
    BROADCAST_SLOT_S = 0.003

    def __init__(
        self,
        port: str,
        baud: int = 1_000_000,
        protocol: int = 2,
        *,
        echo: bool = False,
        direction: Direction = "none",
        host_latency_s: float = 0.010,
        return_delay_s: float = 0.0005,
        retries: int = 2,
        status_return_level: int = 2,
        gap_allowance_s: float | None = None,
    ) -> None:
        if protocol not in (1, 2):
            raise ValueError(f"Dynamixel protocol must be 1 or 2, got {protocol!r}")
        if host_latency_s < 0 or return_delay_s < 0 or retries < 0:
            raise ValueError("host_latency_s, return_delay_s and retries must be >= 0")
        #: the sans-I/O side: requests, reply matching, echo
        # ``status_return_level``: what the servos answer (68 / 16): 2 all (default),
        # 1 PING and reads (writes then wait for nothing), 0 PING only.
        self.conversation = Conversation(protocol, echo=echo,
                                         status_return_level=status_return_level)
        self.requests = self.conversation.requests
        # The echo is stripped by the conversation, which knows what it sent: the
        # port reads it back with the reply, in the same wait.
        serial_port = SerialPort(port, baud, echo=False, direction=direction)
        self.link = Link(serial_port, self.conversation, host_latency_s=host_latency_s,
                         return_delay_s=return_delay_s, retries=retries,
                         gap_allowance_s=gap_allowance_s)
        self._alert_mask = alert_mask(protocol)
        self._failure_mask = failure_mask(protocol)
        self.tables: dict[int, ControlTable] = {}
        self.limits: dict[tuple[int, str], tuple[int, int]] = {}
        # (servo, item names) -> (items, start address, length); name lookups in
        # the control table are too slow for a 1 kHz loop.
        self._spans: dict[tuple[int, tuple[str, ...]],
                          tuple[tuple[ControlItem, ...], int, int]] = {}
        self._sync_reads: dict[tuple[int, int, tuple[int, ...], bool], Request] = {}
        self._group_spans: dict[tuple[tuple[int, ...], tuple[str, ...]], tuple[int, int]] = {}

    # ------------------------------------------------------------ settings
    protocol: _Read[int] = _Read("conversation", "Protocol version spoken (1 or 2).")
    echo: _Forward[bool] = _Forward("conversation", "The adapter echoes what we send "
                                                    "(half-duplex without a tristate buffer).")
    port: _Read[SerialPort] = _Read("link", "The serial port.")
    device: _Read[str] = _Read("link", 'The bus as errors name it: "Dynamixel bus PORT".')
    stats: _Read[BusStats] = _Read("link", "Counters for diagnostics and benchmarks.")
    alerts: _Read[set[int]] = _Read("link", "Servos whose last reply carried the alert bit.")
    retries: _Forward[int] = _Forward("link", "Retries of a failed read or answered write.")
    host_latency_s: _Forward[float] = _Forward("link", "USB/OS latency added to every "
                                                       "timeout, s.")
    return_delay_s: _Forward[float] = _Forward("link", "Return Delay Time assumed for "
                                                       "timeouts, s (servo default 500 µs).")
    gap_allowance_s: _Forward[float | None] = _Forward(
        "link", "Allowance of the inter-byte bound beyond 4 character times, s (None: "
                "min(host_latency_s, 5 ms)); a reply cut mid-packet fails that long after "
                "its last byte (ReplyCutError).")

    def timeout_s(self, request_len: int, reply_lengths: Sequence[int]) -> float:
        """Time to wait for ``reply_lengths`` status packets after sending ``request_len`` bytes."""
        return self.link.timeout_s(request_len, tuple(reply_lengths))

    # ------------------------------------------------------------ checks
    @contextlib.contextmanager
    def _supported(self, servo_id: int | None) -> Iterator[None]:
        """Turn "this protocol has no such instruction" into a typed bus error."""
        try:
            yield
        except UnsupportedInstruction as exc:
            raise UnsupportedError(servo_id, str(exc), device=self.device) from None

    def _check_status(self, reply: Reply, what: str, *, writing: bool) -> None:
        # A shut-down servo refuses writes (often as Result Fail + alert): the
        # alert is the cause the user must act on, so it is reported first. An
        # alert whose causes are all outside the servo's Shutdown mask left torque on
        # (e-manual, Shutdown (63)): the write was taken, the alert stays in
        # ``alerts`` (reads report it) and the write does not fail.
        protocol = self.protocol
        if writing and is_alert(reply.error, protocol):
            # 2.0: the causes are Hardware Error Status; 1.0: the status byte's own bits,
            # which the 1.0 Shutdown item uses too
            bits = self.hardware_error(reply.id) if protocol == 2 else None
            causes = bits if protocol == 2 else reply.error & alert_mask(protocol)
            if causes is None or self._shuts_down(reply.id, causes):
                raise HardwareError(reply.id, bits, device=self.device)
        if is_failure(reply.error, protocol):
            names = error_names(reply.error, protocol)
            raise StatusError(reply.id, reply.error, [f"{what}: {n}" for n in names],
                              protocol, device=self.device)

    def _shuts_down(self, servo_id: int, causes: int) -> bool:
        """Whether alert bits ``causes`` are in the servo's Shutdown mask (unknown: True)."""
        mask = self._read_quietly(servo_id, "Shutdown")
        return mask is None or bool(causes & mask)

    def hardware_error(self, servo_id: int) -> int | None:
        """Hardware Error Status (70) of ``servo_id``, or None if unreadable or Protocol 1.0."""
        if self.protocol != 2:
            return None
        return self._read_quietly(servo_id, "Hardware Error Status")

    def _read_quietly(self, servo_id: int, name: str) -> int | None:
        """One item read without the status checks (the servo may be in alert), or None
        when the servo has no such item or gave no valid reply."""
        table = self.tables.get(servo_id)
        if table is None or name not in table:
            return None
        item = table.item(name)
        try:
            with self._supported(servo_id):
                request = self.requests.read(servo_id, item.address, item.size)
            reply = self.link.exchange(request)[0]
        except DynamixelError:
            return None
        if len(reply.data) != item.size:
            return None
        return table.decode(name, reply.data)

    def check_limits(self, servo_id: int, name: str, raw: int) -> None:
        """Raise :class:`LimitError` if ``raw`` is outside the item's range or a user limit."""
        self._check_item(servo_id, self.table(servo_id).item(name), raw)

    def _check_item(self, servo_id: int, item: ControlItem, raw: int) -> None:
        name = item.name
        unit = f"servo {servo_id}"
        if not item.writable:
            raise LimitError(f"{name} is read-only", device=self.device, unit=unit)
        if not item.in_range(raw):
            raise LimitError(f"{name} = {raw} outside its range {item.minimum}..{item.maximum}",
                             device=self.device, unit=unit)
        limit = self.limits.get((servo_id, name))
        if limit is not None and not limit[0] <= raw <= limit[1]:
            raise LimitError(f"{name} = {raw} outside the configured limit "
                             f"{limit[0]}..{limit[1]}; not sent", device=self.device, unit=unit)

    def to_raw(self, servo_id: int, name: str, value_si: float) -> int:
        """SI value of item ``name`` → raw; :class:`LimitError` if it has none (not a finite
        number, or too large for the item's bytes), so nothing is sent."""
        table = self.table(servo_id)
        unit = f"servo {servo_id}"
        if (isinstance(value_si, bool) or not isinstance(value_si, int | float)
                or not math.isfinite(value_si)):
            raise LimitError(f"{name} = {value_si!r} is not a finite number; not sent",
                             device=self.device, unit=unit)
        try:
            return table.to_raw(name, value_si)
        except ControlTableError as exc:
            raise LimitError(f"{exc}; not sent", device=self.device, unit=unit) from None

    def set_limit(self, servo_id: int, name: str, low_si: float, high_si: float) -> None:
        """Refuse any later write of ``name`` outside [low_si, high_si] (SI units)."""
        table = self.table(servo_id)
        low, high = sorted((self.to_raw(servo_id, name, low_si),
                            self.to_raw(servo_id, name, high_si)))
        self.limits[(servo_id, table.item(name).name)] = (low, high)

    def _span(self, servo_id: int, names: tuple[str, ...]
              ) -> tuple[tuple[ControlItem, ...], int, int]:
        """(items, start address, length) of the block covering ``names`` on a servo."""
        key = (servo_id, names)
        span = self._spans.get(key)
        if span is None:
            table = self.table(servo_id)
            items = tuple(table.item(n) for n in names)
            start = min(i.address for i in items)
            end = max(i.address + i.size for i in items)
            span = self._spans[key] = (items, start, end - start)
        return span

    # ------------------------------------------------------------ discovery
    def ping(self, servo_id: int) -> PingResult:
        """PING one servo; learns its model (and control table) on the way."""
        reply = self.link.exchange(self.requests.ping(servo_id))[0]
        if self.protocol == 2 and len(reply.data) >= 3:
            model = reply.data[0] | (reply.data[1] << 8)
            firmware: int | None = reply.data[2]
        else:
            what = f"READ Model Number of {servo_id}"
            with self._supported(servo_id):
                request = self.requests.read(servo_id, 0, 2)
            reply = self.link.exchange(request)[0]
            self._check_status(reply, what, writing=False)
            if len(reply.data) != 2:
                raise CorruptPacketError(servo_id, f"{what} returned {len(reply.data)} bytes",
                                         device=self.device)
            model = reply.data[0] | (reply.data[1] << 8)
            firmware = None
        return self._learn(servo_id, model, firmware)

    def _learn(self, servo_id: int, model: int, firmware: int | None) -> PingResult:
        try:
            table = ControlTable.for_model(model)
        except (KeyError, ControlTableError):
            return PingResult(servo_id, model, firmware, f"unknown model {model}")
        self.tables[servo_id] = table
        return PingResult(servo_id, model, firmware, table.model_name)

    def scan(self, ids: Iterable[int] | None = None, *, max_id: int = 252) -> list[PingResult]:
        """Find the servos on the bus.

        Protocol 2.0 without ``ids``: one broadcast PING; every servo answers in
        ID order, so the wait covers IDs 0..``max_id`` (0.9 s at 1 Mbps for all
        253; pass a smaller ``max_id`` when the IDs are known to be low).
        Otherwise each ID is pinged in turn (no retries: an absent ID is the
        common case).
        """
        if ids is None and self.protocol == 2:
            return self._broadcast_ping(max_id)
        found = []
        saved, self.retries = self.retries, 0
        try:
            for servo_id in (range(0, max_id + 1) if ids is None else ids):
                try:
                    found.append(self.ping(servo_id))
                except (DynamixelTimeout, CorruptPacketError):
                    continue
        finally:
            self.retries = saved
        return found

    def broadcast_wait_s(self, max_id: int = 252) -> float:
        """How long a broadcast PING listens: every ID 0..``max_id`` may answer in its slot.

        The request and one 14-byte status per ID on the wire, one answer slot per
        ID (:attr:`BROADCAST_SLOT_S`, which covers a servo's Return Delay Time, at
        most 508 µs) and the host latency; as ROBOTIS's SDK waits (reference §3.1).
        0.79 s for all 253 IDs at 4 Mbps, 0.82 s at 1 Mbps.
        """
        slots = max_id + 1
        wire = (len(self.requests.ping(BROADCAST_ID).data) + 14 * slots) * self.port.byte_time_s
        return wire + slots * self.BROADCAST_SLOT_S + self.host_latency_s

    def _broadcast_ping(self, max_id: int) -> list[PingResult]:
        request = self.requests.ping(BROADCAST_ID)
        wait = self.broadcast_wait_s(max_id)
        outcome = self.link.collect(request, wait)
        found = []
        for servo_id in sorted(outcome.replies):
            data = outcome.replies[servo_id].data
            if len(data) >= 3:
                found.append(self._learn(servo_id, data[0] | (data[1] << 8), data[2]))
        return found

    def table(self, servo_id: int) -> ControlTable:
        """Control table of ``servo_id`` (pinged once to learn the model)."""
        table = self.tables.get(servo_id)
        if table is None:
            result = self.ping(servo_id)
            table = self.tables.get(servo_id)
            if table is None:
                raise DynamixelError(servo_id, f"{result.model_name}: no control table known",
                                     device=self.device)
        return table

    def _wait_for(self, servo_id: int, wait_s: float) -> None:
        """Ping ``servo_id`` until it answers (after a reboot), at most ``wait_s``."""
        deadline = time.monotonic() + wait_s
        while True:
            try:
                self.ping(servo_id)
                return
            except (DynamixelTimeout, CorruptPacketError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.02)
