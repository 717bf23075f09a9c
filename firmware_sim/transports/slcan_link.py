"""The devices' side of an slcan adapter, linked in-process: no virtual channel, no threads.

:class:`~firmware_sim.transports.slcan_pty.SlcanPtyAdapter` built with
``channel=None`` serves its devices (the drive nodes) through this python-can
bus instead of a ``virtual`` channel. It models the same wire: every frame
still occupies the bus for its exact bit time, reaches the host only once its
last bit has passed, and a host frame reaches the devices only once its last
bit has passed. What it saves is the machinery between the two ends, which
cost the whole TUM hand more CPU than the drive physics (docs/simulated_hands.md,
"What the TUM hand's CPU goes to"): python-can's virtual bus deep-copies every frame per
receiver and wakes a reader thread per frame, the adapter's transmit thread
woke once per host frame, and the pty writer once per device frame.

* device -> host: :meth:`SlcanDeviceBus.send` runs the adapter's wire model
  at once (in the sender's thread) and holds the ASCII line; a stepped owner
  (the TUM hand's 1 ms lock-step tick) calls :meth:`SlcanDeviceBus.deliver_held`
  once per tick, which hands every line of that tick to the pty writer as one
  paced chain (each line still leaves at its own instant). With
  ``hold=False`` each line goes to the pty at once.
* host -> device: the adapter queues each host frame with the instant its last
  bit passes; :meth:`recv` returns it from then on (the devices poll every
  tick), so no thread has to wake at that instant.

Filters are not supported (the drive nodes read everything and dispatch by id).
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time
from typing import TYPE_CHECKING, Any

import can

if TYPE_CHECKING:
    from firmware_sim.transports.slcan_pty import SlcanPtyAdapter


class SlcanDeviceBus(can.BusABC):
    """python-can bus of the devices behind ``adapter`` (module docstring)."""

    def __init__(self, adapter: SlcanPtyAdapter, *, hold: bool = True, **kwargs: Any) -> None:
        super().__init__(channel=f"slcan-link {adapter.path}", **kwargs)
        self.channel_info = f"slcan adapter {adapter.path} (devices' side)"
        self._adapter = adapter
        self.hold = hold
        self._inbox: list[tuple[float, int, can.Message]] = []  # (due, seq, frame): a heap
        self._seq = itertools.count()
        self._ready = threading.Condition()
        self._held: list[tuple[float, bytes]] = []
        self._held_bytes = 0
        self._held_lock = threading.Lock()

    # -- device -> host -----------------------------------------------------------------------
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """A device puts ``msg`` on the bus now (never blocks: the adapter's FIFO decides)."""
        with self._held_lock:
            part = self._adapter.frame_for_host(msg, time.monotonic(), self._held_bytes)
            if part is None:
                return
            if not self.hold:
                self._adapter.endpoint.send(part[1], at=part[0])
                return
            self._held.append(part)
            self._held_bytes += len(part[1])

    def deliver_held(self) -> int:
        """Hand the lines held since the last call to the pty as one chain; how many."""
        with self._held_lock:
            held, self._held, self._held_bytes = self._held, [], 0
        if held:
            self._adapter.endpoint.send_chain(held)
        return len(held)

    # -- host -> device -----------------------------------------------------------------------
    def deliver(self, msg: can.Message, due: float | None = None) -> None:
        """The adapter's: ``msg`` reaches the devices at ``due`` (monotonic s; None = now)."""
        with self._ready:
            heapq.heappush(self._inbox, (time.monotonic() if due is None else due,
                                         next(self._seq), msg))
            self._ready.notify_all()

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The next frame whose last bit has passed; waits up to ``timeout`` s (None: ever)."""
        inbox = self._inbox
        if inbox and inbox[0][0] <= time.monotonic():
            with self._ready:
                if inbox and inbox[0][0] <= time.monotonic():
                    return heapq.heappop(inbox)[2]
        if timeout is not None and timeout <= 0:
            return None
        end = None if timeout is None else time.monotonic() + timeout
        with self._ready:
            while not self._is_shutdown:
                now = time.monotonic()
                if inbox and inbox[0][0] <= now:
                    return heapq.heappop(inbox)[2]
                wait = None if end is None else end - now
                if inbox:
                    wait = inbox[0][0] - now if wait is None else min(wait, inbox[0][0] - now)
                if wait is not None and wait <= 0:
                    return None
                self._ready.wait(wait)
        return None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.recv(timeout), False

    def shutdown(self) -> None:
        """Stop: waiting readers return None."""
        with self._ready:
            super().shutdown()
            self._ready.notify_all()
