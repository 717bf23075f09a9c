"""CAN bus for the hand computer: python-can opened from ``INTERFACE:CHANNEL``.

One string names a bus the way a user types it on the command line:

* ``slcan:/dev/ttyACM0`` (or a simulator's ``slcan:/dev/pts/5?bitrate=1000000``):
  a serial-line CAN adapter (CANable-type, Lawicel slcan ASCII protocol);
* ``socketcan:can0``: a Linux SocketCAN interface;
* ``virtual:name``: python-can's in-process virtual bus (tests).

:class:`CanBus` wraps the python-can bus with the few things the hydraulic
drivers need on top: typed errors (:class:`CanOpenError`, :class:`CanSendError`,
:class:`BusOffError`) instead of python-can's generic ones, bus-off detection
from error frames (SocketCAN error class ``CAN_ERR_BUSOFF``), from the
interface's :attr:`can.BusABC.state` and from repeated transmit failures, and a
frame counter for bus-load accounting.

A malformed frame from the interface (python-can's slcan parser raises
``ValueError: non-hexadecimal number found in fromhex()`` on a cut line) is a
*counted, reported bus error*, not an exception: :meth:`CanBus.recv` returns
None for it and counts it in :attr:`CanBus.bus_errors` (the last reason in
:attr:`CanBus.last_bus_error`). Every frame line is checked against the LAWICEL
format first (:func:`slcan_frame_line_ok`), because python-can's parser also
*accepts* many malformed lines: a line cut after two of its seven data bytes
became a frame with DLC 7 and two bytes, signs and spaces pass ``int(x, 16)``.
The drive nodes speak classic CAN, so CAN FD lines (``d``/``D``/``b``/``B``) and
CANdapter's ``x`` are malformed here too. The slcan adapter's overrun flag (frames the
adapter dropped because the host read too slowly) is polled once a second
and counted in :attr:`CanBus.adapter_overruns`.

slcan is opened through :class:`ChunkedSlcanBus`, python-can's own slcan
interface with one method replaced: its reader takes the serial line **one
byte per system call** (``serial.read(1)`` in a loop), which at 12 drives ×
200 Hz (about 53 000 bytes/s) costs most of a core and fell behind on a loaded
2-core machine (104-112 of 200 frames/s per drive were received). Ours reads
every byte waiting in one call and splits the lines itself.
"""

from __future__ import annotations

import contextlib
import logging
import os
import select
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import can
from can.interfaces.slcan import slcanBus

from handctl.errors import TransportError
from handctl.transports import tap as _tap
from protocols.endpoint import Endpoint, EndpointError

#: SocketCAN error-frame class bits (linux/can/error.h).
CAN_ERR_BUSOFF = 0x40
CAN_ERR_CRTL = 0x04

#: Interfaces accepted in a bus spec, with the python-can interface name.
INTERFACES: dict[str, str] = {"slcan": "slcan", "socketcan": "socketcan", "virtual": "virtual"}

#: Consecutive failed sends after which the bus is reported as off.
SEND_FAILURES_BUS_OFF = 3
#: How often the slcan adapter's status flags are polled, s.
SLCAN_FLAG_POLL_S = 1.0
#: LAWICEL status flag: data overrun (the adapter lost received frames).
SLCAN_FLAG_OVERRUN = 0x08

log = logging.getLogger(__name__)


_HEX_DIGITS = frozenset("0123456789ABCDEFabcdef")
#: first characters python-can's slcan reader takes for a frame
_FRAME_KINDS = frozenset("tTrRdDbBx")


def slcan_frame_line_ok(line: str) -> bool:
    """True for a well-formed LAWICEL frame line, ``\r`` included: ``tIIIL`` + 2·L hex
    digits (id < 0x800), ``TIIIIIIIIL`` + data (id < 2^29), ``rIIIL`` / ``RIIIIIIIIL``;
    L = 0..8; an adapter in time-stamp mode adds four hex digits."""
    if not line.endswith("\r") or line[:1] not in ("t", "T", "r", "R"):
        return False
    body = line[1:-1]
    width = 8 if line[0] in "TR" else 3
    if len(body) < width + 1 or not all(c in _HEX_DIGITS for c in body):
        return False
    dlc = body[width]
    if dlc not in "012345678" or int(body[:width], 16) >= (1 << (29 if width == 8 else 11)):
        return False
    data = 0 if line[0] in "rR" else 2 * int(dlc)
    return len(body) - width - 1 in (data, data + 4)


class ChunkedSlcanBus(slcanBus):
    """python-can's slcan interface reading the serial line in chunks (module docstring).

    Every complete line (ending in ``\\r`` or ``\\a``) read is queued and handed
    out one per :meth:`_read`, exactly what the base class returns; a line the
    base parser cannot decode is counted in :attr:`malformed_lines` and
    skipped. Status replies to the ``F`` poll are taken here: an overrun bit
    is counted in :attr:`overruns`.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._lines: deque[str] = deque()
        self._partial = bytearray()
        self.malformed_lines = 0
        self.last_malformed = ""
        self.overruns = 0
        self._next_flag_poll = time.monotonic() + SLCAN_FLAG_POLL_S
        super().__init__(*args, **kwargs)

    def _read(self, timeout: float | None) -> str | None:
        line = self._read_line(timeout)
        if line and line[0] in _FRAME_KINDS and not slcan_frame_line_ok(line):
            self.malformed_lines += 1
            self.last_malformed = f"malformed slcan line {line!r}"
            return ""  # the base class makes no frame of an empty line
        return line

    def _read_line(self, timeout: float | None) -> str | None:
        if self._lines:
            return self._lines.popleft()
        port = self.serialPortOrig
        try:
            fd = port.fileno()
        except (AttributeError, OSError, ValueError):  # not a plain serial device
            return super()._read(timeout)
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                ready, _, _ = select.select([fd], [], [], remaining)
                chunk = os.read(fd, 65536) if ready else b""
            except BlockingIOError:
                chunk = b""
            except OSError as exc:
                raise can.CanOperationError(f"could not read from serial device: {exc}"
                                            ) from exc
            if chunk:
                self._split(chunk)
                if self._lines:
                    return self._lines.popleft()
            if deadline is not None and time.monotonic() >= deadline:
                return None

    def _split(self, chunk: bytes) -> None:
        buf = self._partial
        buf.extend(chunk)
        start = 0
        for i in range(len(buf)):
            if buf[i] in (0x0D, 0x07):  # \r OK, \a error: what the base class splits at
                line = buf[start:i + 1].decode("ascii", "replace")
                start = i + 1
                if len(line) == 4 and line[0] == "F":  # reply to our status poll
                    self._take_flags(line)
                else:
                    self._lines.append(line)
        del buf[:start]

    def flush(self) -> None:
        self._lines.clear()
        self._partial.clear()
        super().flush()

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        now = time.monotonic()
        if now >= self._next_flag_poll:
            self._next_flag_poll = now + SLCAN_FLAG_POLL_S
            with contextlib.suppress(can.CanError, OSError):
                self._write("F")
        try:
            msg, filtered = super()._recv_internal(timeout)
        except (ValueError, IndexError, KeyError) as exc:
            self.malformed_lines += 1
            self.last_malformed = f"malformed slcan line ({exc})"
            return None, False
        return msg, filtered

    def _take_flags(self, line: str) -> None:
        try:
            flags = int(line[1:3], 16)
        except ValueError:
            return
        if flags & SLCAN_FLAG_OVERRUN:
            self.overruns += 1


class CanError(TransportError):
    """Base class of CAN transport errors; names the bus."""

    def __init__(self, spec: str, why: str) -> None:
        self.spec = spec
        self.why = why
        super().__init__(f"CAN bus {spec!r}: {why}")


class CanOpenError(CanError):
    """The bus spec is malformed or the interface could not be opened."""


class CanSendError(CanError):
    """A frame could not be transmitted."""


class BusOffError(CanError):
    """The controller reports bus-off (or transmits fail persistently)."""


@dataclass(frozen=True)
class BusSpec:
    """A parsed ``INTERFACE:CHANNEL`` string."""

    interface: str
    channel: str
    bitrate_bps: int | None = None

    @classmethod
    def parse(cls, spec: str) -> BusSpec:
        """Parse an endpoint; raise :class:`CanOpenError` naming the allowed interfaces."""
        iface, sep, channel = spec.partition(":")
        if not sep or not channel:
            raise CanOpenError(spec, "expected INTERFACE:CHANNEL, e.g. slcan:/dev/ttyACM0, "
                                     "socketcan:can0 or virtual:test")
        if iface not in INTERFACES:
            raise CanOpenError(spec, f"unknown interface {iface!r}; allowed: "
                                     f"{', '.join(sorted(INTERFACES))}")
        try:
            endpoint = Endpoint.parse(spec)
            bitrate = endpoint.int_param("bitrate")
        except EndpointError as exc:
            raise CanOpenError(spec, exc.why) from None
        return cls(iface, endpoint.address, bitrate)

    def __str__(self) -> str:
        return f"{self.interface}:{self.channel}"


class CanBus:
    """A python-can bus with typed errors and bus-off detection.

    ``bitrate_bps`` is applied where the interface sets it (slcan; SocketCAN's
    bit rate is set with ``ip link`` and is ignored here). ``slcan_settle_s`` is
    the pause after opening a serial adapter (python-can's default of 2 s is
    for adapters that reset on open; a pty needs none).
    """

    def __init__(self, spec: str, *, bitrate_bps: int | None = None,
                 slcan_settle_s: float = 0.1, receive_own_messages: bool = False) -> None:
        self.spec = BusSpec.parse(spec)
        given, announced = bitrate_bps, self.spec.bitrate_bps
        if given is not None and announced is not None and given != announced:
            raise CanOpenError(spec, f"bit rate {given} given, but the endpoint says "
                                     f"bitrate={announced}")
        self.bitrate_bps = given or announced or 1_000_000
        bitrate_bps = self.bitrate_bps
        self.frames_sent = 0
        self.frames_received = 0
        #: frames that arrived but could not be decoded (counted, not raised)
        self.bus_errors = 0
        self.last_bus_error = ""
        self._send_failures = 0
        self._bus_off = False
        kwargs: dict[str, Any] = {"interface": INTERFACES[self.spec.interface],
                                  "channel": self.spec.channel}
        if self.spec.interface == "slcan":
            kwargs.update(bitrate=bitrate_bps, sleep_after_open=slcan_settle_s)
        elif self.spec.interface == "virtual":
            kwargs.update(receive_own_messages=receive_own_messages)
        try:
            if self.spec.interface == "slcan":
                kwargs.pop("interface")
                self.bus: can.BusABC = ChunkedSlcanBus(**kwargs)
            else:
                self.bus = can.Bus(**kwargs)
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise CanOpenError(str(self.spec), f"cannot open: {exc}") from exc

    # -- health --------------------------------------------------------------------------
    @property
    def bus_off(self) -> bool:
        """True once bus-off was seen (error frame, interface state or failed sends)."""
        if self._bus_off:
            return True
        try:
            state = self.bus.state
        except NotImplementedError:
            return False
        return state is can.BusState.ERROR

    def check(self) -> None:
        """Raise :class:`BusOffError` if the bus is off."""
        if self.bus_off:
            raise BusOffError(str(self.spec), "controller is bus-off: check wiring, "
                                              "termination and bit rate, then reopen")

    def note_error_frame(self, msg: can.Message) -> None:
        """Inspect an error frame; bus-off class bits latch :attr:`bus_off`."""
        if msg.is_error_frame and msg.arbitration_id & CAN_ERR_BUSOFF:
            self._bus_off = True

    @property
    def adapter_overruns(self) -> int:
        """Overrun flags the slcan adapter reported (it dropped frames); 0 elsewhere."""
        return getattr(self.bus, "overruns", 0)

    def _bus_error(self, why: str, count: int = 1) -> None:
        before = self.bus_errors
        self.bus_errors += count
        self.last_bus_error = why
        # a warning at the 1st, 10th, 100th, 1000th and every 10000th
        marks = (1, 10, 100, 1000, (before // 10000 + 1) * 10000)
        if any(before < mark <= self.bus_errors for mark in marks):
            log.warning("CAN bus %s: %s (%d bus errors so far)", self.spec, why,
                        self.bus_errors)

    # -- traffic -------------------------------------------------------------------------
    def send(self, arbitration_id: int, data: bytes, *, timeout_s: float = 0.25) -> None:
        """Transmit one standard-id data frame; typed errors on failure."""
        self.check()
        msg = can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False)
        try:
            self.bus.send(msg, timeout=timeout_s)
        except (can.CanError, OSError) as exc:
            self._send_failures += 1
            if self._send_failures >= SEND_FAILURES_BUS_OFF:
                self._bus_off = True
                raise BusOffError(str(self.spec), f"{self._send_failures} consecutive "
                                                  f"transmit failures, last: {exc}") from exc
            raise CanSendError(str(self.spec), f"send of id 0x{arbitration_id:03X} "
                                               f"failed: {exc}") from exc
        self._send_failures = 0
        self.frames_sent += 1
        if _tap.sink is not None:
            _tap.sink.record(str(self.spec), "tx", data, arbitration_id)

    def recv(self, timeout_s: float) -> can.Message | None:
        """Receive one frame or ``None`` after ``timeout_s``; error frames are inspected."""
        malformed = getattr(self.bus, "malformed_lines", 0)
        try:
            msg = self.bus.recv(timeout=timeout_s)
        except (can.CanError, OSError) as exc:
            raise CanError(str(self.spec), f"receive failed: {exc}") from exc
        except (ValueError, IndexError, KeyError) as exc:
            # A malformed frame from the interface's parser: a bus error, not a crash.
            self._bus_error(f"malformed frame from the interface ({exc})")
            return None
        skipped = getattr(self.bus, "malformed_lines", 0) - malformed
        if skipped:  # one recv may pass several malformed lines
            self._bus_error(getattr(self.bus, "last_malformed", "malformed frame"), skipped)
        if msg is not None:
            if msg.is_error_frame:
                self.note_error_frame(msg)
            else:
                self.frames_received += 1
                if _tap.sink is not None:
                    _tap.sink.record(str(self.spec), "rx", bytes(msg.data), msg.arbitration_id)
        return msg

    def close(self) -> None:
        """Shut the interface down (idempotent)."""
        with contextlib.suppress(can.CanError, OSError):
            self.bus.shutdown()

    def __enter__(self) -> CanBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
