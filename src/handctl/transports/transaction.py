"""One request/reply transaction on a serial port: write, read until done or the deadline.

Every serial driver's exchange is the same loop: write the request, then read
and feed a protocol's conversation until it has what it awaits or the
deadline passes. It is written once here; the protocol's sans-I/O side (a
Dynamixel :class:`~protocols.dynamixel.conversation.Conversation`, a
:class:`FixedReply` of known length for a Maestro query) only says how many
bytes it still waits for.

The wait (measured in docs/dynamixel.md, "How the host waits"): the caller
knows from wire-time arithmetic when the reply should have ended (``due``).
Until then the port sleeps in the kernel until the *whole* expected reply is
there (one wake-up, not one per chunk); after ``due`` it waits for the least
that could complete the conversation (an error status is shorter than a
data reply), until the deadline -- or, with ``gap_s``, while a packet is under
way (:attr:`Exchange.mid_packet`), only until ``gap_s`` after the last bytes
came: a reply whose bytes stopped mid-packet (a byte lost on the line) then
ends the wait after a few character times, not after the whole reply window.
"""

from __future__ import annotations

import enum
import time
from typing import Protocol

from .serial_port import SerialPort


class Ended(enum.Enum):
    """How :func:`transact` ended; true only when the exchange completed."""

    COMPLETE = "complete"
    #: the deadline passed with the exchange incomplete
    DEADLINE = "deadline"
    #: a packet under way stopped: no byte for ``gap_s`` (before the deadline)
    STALLED = "stalled"

    def __bool__(self) -> bool:
        return self is Ended.COMPLETE


class Exchange(Protocol):
    """What the transaction loop needs from a protocol's conversation."""

    @property
    def complete(self) -> bool:
        """Nothing more to wait for."""
        ...

    @property
    def mid_packet(self) -> bool:
        """Bytes of a packet have come and its rest has not (a reply under way)."""
        ...

    def bytes_expected(self) -> int:
        """Bytes still to come if everything answers as hoped (>= 1 unless complete)."""
        ...

    def bytes_needed(self) -> int:
        """The fewest bytes that could complete it (>= 1 unless complete)."""
        ...

    def receive_data(self, data: memoryview) -> object:
        """Take bytes read from the port."""
        ...


class FixedReply:
    """An exchange whose reply is ``length`` raw bytes, no framing (a Maestro query)."""

    def __init__(self, length: int) -> None:
        if length < 0:
            raise ValueError(f"reply length must be >= 0, got {length}")
        self.length = length
        self._data = bytearray()

    @property
    def complete(self) -> bool:
        return len(self._data) >= self.length

    @property
    def mid_packet(self) -> bool:
        return 0 < len(self._data) < self.length

    def bytes_expected(self) -> int:
        return max(0, self.length - len(self._data))

    bytes_needed = bytes_expected

    def receive_data(self, data: memoryview) -> None:
        self._data += data

    @property
    def data(self) -> bytes:
        """The reply (its first ``length`` bytes; bytes beyond are not part of it)."""
        return bytes(self._data[: self.length])


def transact(port: SerialPort, request: bytes | None, exchange: Exchange, *,
             deadline: float, due: float | None = None, gap_s: float | None = None,
             last_rx: float | None = None) -> Ended:
    """Write ``request`` (unless None) and read into ``exchange`` until it is complete.

    ``deadline`` and ``due`` are ``time.monotonic()`` instants: ``due`` is when
    the reply should have arrived whole (None: not known). After ``due`` a
    packet under way may pause at most ``gap_s`` seconds between reads that
    bring bytes (None: no bound but the deadline); ``last_rx`` is when bytes
    last came, if some were read before this call. Returns how it ended
    (:class:`Ended`, true when complete); what did arrive has been handed to
    the exchange either way.
    """
    if request is not None:
        port.write(request)
    view = port.rx_view
    while not exchange.complete:
        now = time.monotonic()
        gapped = False
        if due is not None and now < due:
            want, until = exchange.bytes_expected(), due
        else:
            want, until = exchange.bytes_needed(), deadline
            if gap_s is not None and exchange.mid_packet:
                # A packet is under way: its bytes come a character time apart (in bursts
                # from a USB adapter); a longer silence means the rest was lost.
                bound = (last_rx if last_rx is not None else now) + gap_s
                if bound < deadline:
                    until, gapped = bound, True
            elif gap_s is not None:
                # Nothing under way: look again after gap_s whether a (late) reply has
                # begun (the port wakes only once ``want`` bytes are in, and a cut reply
                # never brings them all).
                until = min(deadline, now + gap_s)
        n = port.read_into(view, want, until)
        if n:
            exchange.receive_data(view[:n])
            last_rx = time.monotonic()
        elif gapped:
            return Ended.STALLED
        elif until >= deadline:
            return Ended.DEADLINE
    return Ended.COMPLETE
