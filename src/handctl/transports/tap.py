"""A tap on raw bus traffic: every byte a :class:`~handctl.transports.serial_port.SerialPort`
writes or reads and every frame a :class:`~handctl.transports.can_bus.CanBus` sends or
receives, for telemetry.

The transports call ``tap.sink.record(...)`` only when a sink is attached
(:func:`attach`); with none attached the cost is one module-attribute test per
write or read, nothing else. The sink is process-wide, so it sees the ports a
driver opens deep inside itself without any driver knowing about taps; each
record names its port (as the user named it: ``serial:/dev/pts/5?baud=1000000``,
``slcan:/dev/pts/6``), and the recorder maps ports to bus names.

:class:`RingTap` is the sink the daemon uses: ``record`` appends to a
bounded deque (called on the bus threads, it must not block or allocate
much); the telemetry thread drains it. When the ring is full the oldest
records are dropped and counted: a stalled recorder never grows memory and
never slows a bus.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Literal, NamedTuple, Protocol

Direction = Literal["tx", "rx"]
#: what the transports hand over (a record copies it: the caller reuses its buffers)
Bytes = bytes | bytearray | memoryview


class TapRecord(NamedTuple):
    """One write or read on a port, or one CAN frame."""

    t_s: float
    port: str
    direction: Direction
    data: bytes
    #: CAN arbitration id (None on a serial port)
    frame_id: int | None


class TapSink(Protocol):
    """Receives raw traffic (on the thread doing the I/O: keep it cheap)."""

    def record(self, port: str, direction: Direction, data: Bytes,
               frame_id: int | None = None) -> None: ...


#: the attached sink, or None (the transports test this before anything else)
sink: TapSink | None = None
_lock = threading.Lock()


def attach(new: TapSink) -> None:
    """Attach ``new`` as the process's tap (replacing any other)."""
    global sink
    with _lock:
        sink = new


def detach(old: TapSink | None = None) -> None:
    """Detach the tap (only if it is ``old``, when given)."""
    global sink
    with _lock:
        if old is None or sink is old:
            sink = None


class RingTap:
    """A bounded ring of :class:`TapRecord` (oldest dropped and counted when full)."""

    def __init__(self, size: int = 65536) -> None:
        self._ring: deque[TapRecord] = deque(maxlen=size)
        self.size = size
        self.recorded = 0
        self._drained = 0

    def record(self, port: str, direction: Direction, data: Bytes,
               frame_id: int | None = None) -> None:
        self._ring.append(TapRecord(time.monotonic(), port, direction, bytes(data), frame_id))
        self.recorded += 1

    def drain(self) -> list[TapRecord]:
        """Every record so far, oldest first (removed from the ring)."""
        out = []
        ring = self._ring
        while True:
            try:
                out.append(ring.popleft())
            except IndexError:
                break
        self._drained += len(out)
        return out

    @property
    def dropped(self) -> int:
        """Records lost because the ring was full before they were drained."""
        return max(0, self.recorded - self._drained - len(self._ring))
