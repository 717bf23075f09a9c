"""A pseudo-terminal serial endpoint with honest wire timing.

The simulator's side of a serial line: it opens a pty, puts it in raw mode and
publishes the slave path (``/dev/pts/N``), which pyserial and unmodified
third-party clients open exactly like ``/dev/ttyUSB0``.

A pty moves bytes instantly whatever baud rate the client sets, so the endpoint
models the wire itself (reference/architecture.md §2.3):

* bytes written by the host are taken to finish arriving
  ``len(chunk) * bits_per_char / baud`` after they appear (the device sees the
  instruction complete only then);
* bytes sent by the device are released as they cross the modelled wire (one
  character time each), never earlier, in bursts at most 1 ms apart
  (:data:`PACE_CHUNK_S`), the last byte of a transmission exactly on time; a
  part of a transmission that takes at most that long (a status packet) is
  released whole once its last byte has crossed, so a late wake-up of the
  pacing thread never splits a packet;
  a transmission starts no earlier than the time the device asks for (e.g. end
  of request + Return Delay Time) and may be a chain of parts, each with its own
  start instant (:meth:`PtySerialEndpoint.send_chain`);
* the line is one half-duplex wire: a transmission waits for the previous one;
* with ``echo=True`` the host's own bytes come back to it as on a half-duplex
  bus whose adapter hears its own transmitter;
* the client's termios baud rate is read back and, when it is a standard rate
  different from the device's, the traffic is garbled as a UART at the wrong
  speed would garble it (so baud scans behave as on hardware).

The reader waits in ``poll`` on the master and a wake-up pipe: latency is that
of the kernel, not of a polling tick.
"""

from __future__ import annotations

import contextlib
import errno
import heapq
import itertools
import logging
import os
import select
import threading
import time
import tty
from collections.abc import Callable, Sequence

from firmware_sim.faults import ByteFaults
from firmware_sim.transports.pacing import (
    IDLE_WORK_MIN_S,
    PACE_CHUNK_S,
    pace,
    sleep_until,
    tighten_timer_slack,
)
from firmware_sim.transports.uart import garble, termios_baud

log = logging.getLogger(__name__)

ReceiveCallback = Callable[[bytes, float], None]


class PtySerialEndpoint:
    """Device side of a serial line on a pseudo-terminal.

    ``on_receive(chunk, t_done)`` is called in the reader thread for every chunk
    the host writes; ``t_done`` is the ``time.monotonic()`` instant (s) at which
    the chunk's last byte has finished arriving on the modelled wire.
    """

    def __init__(
        self,
        *,
        baud: int,
        wire_timing: bool = True,
        echo: bool = False,
        bits_per_char: int = 10,
        faults: ByteFaults | None = None,
        check_client_baud: bool = True,
    ) -> None:
        if baud <= 0:
            raise ValueError(f"baud must be positive, got {baud}")
        self.baud = baud
        self.wire_timing = wire_timing
        self.echo = echo
        self.bits_per_char = bits_per_char
        self.faults = faults or ByteFaults()
        self.check_client_baud = check_client_baud
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        # Raw master too, so nothing in the line discipline rewrites bytes.
        tty.setraw(self._master)
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._lock = threading.Condition()
        self._queue: list[tuple[float, int, tuple[tuple[float, bytes], ...]]] = []
        self._queued = 0  # bytes in _queue (kept as a count: an adapter asks per frame)
        self._seq = itertools.count()
        self._rx_wire_end = 0.0
        self._line_free = 0.0
        #: a transmission is being paced (by the writer or in :meth:`transmit_here`)
        self._busy = False
        self._closed = False
        self._on_receive: ReceiveCallback | None = None
        #: idle work of the device: called by the reader when nothing has arrived by
        #: the instant it last returned (and after every chunk), it does what is due
        #: and returns the next instant (``time.monotonic()`` s) it wants to be
        #: called, or None (see :attr:`on_idle`)
        self.on_idle: Callable[[], float | None] | None = None
        self._reader: threading.Thread | None = None
        self._writer: threading.Thread | None = None
        #: False while the line beyond the port is cut (a cable pulled between the host's
        #: adapter and the device): the host's bytes reach nobody (its own echo, made in the
        #: adapter, still comes back) and the device's transmissions are lost.
        self.connected = True
        #: Counters for tests and diagnostics.
        self.bytes_in = 0
        self.bytes_out = 0
        self.bytes_lost = 0

    # -- timing -------------------------------------------------------------
    @property
    def byte_time_s(self) -> float:
        """Duration of one character on the wire at the current baud, s."""
        return self.bits_per_char / self.baud

    def reply_start(self, t_request_done: float, delay_s: float) -> float:
        """When a reply may start: request end + device delay (+ fault latency).

        With wire timing off only the fault latency is kept, so fast tests still
        see injected latency but no modelled delays.
        """
        extra = self.faults.latency_s
        if not self.wire_timing:
            return t_request_done + extra
        return t_request_done + delay_s + extra

    def client_baud(self) -> int | None:
        """The baud rate the client configured on the pty, if a standard one."""
        return termios_baud(self._slave)

    def baud_matches(self) -> bool:
        """False if the client set a standard baud rate different from ours."""
        if not self.check_client_baud:
            return True
        client = self.client_baud()
        return client is None or client == self.baud

    # -- lifecycle ----------------------------------------------------------
    def start(self, on_receive: ReceiveCallback) -> None:
        """Start the reader and writer threads."""
        self._on_receive = on_receive
        self._reader = threading.Thread(target=self._read_loop, name=f"pty-rx {self.path}",
                                        daemon=True)
        self._writer = threading.Thread(target=self._write_loop, name=f"pty-tx {self.path}",
                                        daemon=True)
        self._reader.start()
        self._writer.start()

    def close(self) -> None:
        """Stop the threads and release the pty."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._lock.notify_all()
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")
        for thread in (self._reader, self._writer):
            if thread is not None and thread is not threading.current_thread():
                thread.join(timeout=2.0)
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> PtySerialEndpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- sending ------------------------------------------------------------
    def send(self, data: bytes, *, at: float | None = None) -> None:
        """Queue ``data`` to go out on the line, its first byte starting at ``at``.

        ``at`` is a ``time.monotonic()`` instant (default: now). Byte faults are
        applied here, so a dropped byte is never transmitted.
        """
        self.send_chain(((time.monotonic() if at is None else at, data),))

    def send_chain(self, parts: Sequence[tuple[float, bytes]]) -> None:
        """Queue one transmission made of several parts, each with its start instant.

        A device that answers with several packets (a SYNC_READ chain: one
        status per servo, each after its own return delay) hands them over in
        one call, so the writer paces the whole chain in one pass: a late
        wake-up delays only the bytes already due and never adds up from part
        to part. Part *k* starts at ``max(at_k, modelled end of part k-1)``; the
        line is idle in between. Instants are ``time.monotonic()`` seconds.
        Byte faults are applied per part.
        """
        if not self.connected:
            return
        kept = []
        for at, data in parts:
            data = self.faults.apply(data) if data else data
            if data:
                kept.append((at, data))
        if not kept:
            return
        with self._lock:
            heapq.heappush(self._queue, (kept[0][0], next(self._seq), tuple(kept)))
            self._queued += sum(len(d) for _, d in kept)
            self._lock.notify_all()

    def transmit_here(self, parts: Sequence[tuple[float, bytes]],
                      idle: Callable[[], None] | None = None) -> bool:
        """Send a transmission like :meth:`send_chain`, but paced in the calling thread,
        returning once its last byte is written; False (nothing done) if the line is
        not idle (a transmission queued or under way, or echo on): then use
        :meth:`send_chain`.

        For a device answering from the reader thread (the ``on_receive`` callback):
        the reply then leaves when the modelled wire allows, without a hand-over to
        the writer thread (a futex wake-up and a GIL hand-over per reply, 50-100 µs
        on a loaded 2-core machine and often more). The reader does not read while
        it sends; on a half-duplex line the host does not send then either (where
        it might, as with modelled collisions, the device keeps using
        :meth:`send_chain`).

        ``idle`` (if given, and only when this returns True) is run once in this
        thread: while the transmission waits for its bytes' wire time if at least
        :data:`IDLE_WORK_MIN_S` of waiting is ahead, else after its last byte. A device
        does there what it would otherwise do after the reply (its physics up to the
        reply's end), so it is listening again when the host's next request comes.
        """
        with self._lock:
            if self._busy or self._queue or self.echo or self._closed:
                return False
            self._busy = True
        try:
            if self.connected:
                kept = []
                for at, data in parts:
                    data = self.faults.apply(data) if data else data
                    if data:
                        kept.append((at, data))
                if kept:
                    idle = self._transmit(tuple(kept), idle)
        finally:
            with self._lock:
                self._busy = False
                self._lock.notify_all()
        if idle is not None:
            idle()
        return True

    def _write_loop(self) -> None:
        tighten_timer_slack()
        while True:
            with self._lock:
                while (not self._queue or self._busy) and not self._closed:
                    self._lock.wait()
                if self._closed:
                    return
                _, _, parts = heapq.heappop(self._queue)
                self._queued -= sum(len(d) for _, d in parts)
                self._busy = True
            try:
                self._transmit(parts)
            finally:
                with self._lock:
                    self._busy = False

    def _transmit(self, parts: tuple[tuple[float, bytes], ...],
                  idle: Callable[[], None] | None = None) -> Callable[[], None] | None:
        """Pace ``parts`` onto the pty; returns ``idle`` if it was not run on the way."""
        if not self.wire_timing:
            for at, data in parts:
                sleep_until(at)
                self._write_master(data)
            return idle
        self._line_free, idle = pace(parts, self._line_free, self.byte_time_s,
                                     self._write_master, idle)
        return idle

    @property
    def queued_bytes(self) -> int:
        """Bytes handed to :meth:`send` and not yet written to the pty (the device's
        transmit backlog; an adapter models its buffer overrun on it)."""
        with self._lock:
            return self._queued

    def _write_master(self, data: bytes) -> None:
        """Write all of ``data``: wait while the pty is full (the client reads slowly).

        A message is never cut: bytes are lost only when the client has stopped
        reading for :data:`WRITE_STALL_S` (or has gone), and then the rest of
        this message is counted in :attr:`bytes_lost`.
        """
        if not self.baud_matches():
            data = garble(data)
        view = memoryview(data)
        deadline: float | None = None
        while view:
            try:
                written = os.write(self._master, view)
            except BlockingIOError:
                written = 0
            except OSError as exc:
                if exc.errno in (errno.EIO, errno.EBADF):
                    break
                raise
            self.bytes_out += written
            view = view[written:]
            if not view:
                return
            now = time.monotonic()
            if deadline is None:
                deadline = now + WRITE_STALL_S
            if now >= deadline or self._closed:
                break
            with contextlib.suppress(InterruptedError):
                select.select([], [self._master], [], min(0.01, deadline - now))
        if view:
            self.bytes_lost += len(view)
            log.warning("%s: client not reading; %d bytes of a %d-byte message lost",
                        self.path, len(view), len(data))

    # -- receiving ----------------------------------------------------------
    def _read_loop(self) -> None:
        tighten_timer_slack()  # replies may be paced from here (transmit_here)
        poller = select.poll()
        poller.register(self._master, select.POLLIN)
        poller.register(self._wake_r, select.POLLIN)
        idle_at: float | None = None
        while not self._closed:
            timeout_ms = 500.0
            if idle_at is not None:
                timeout_ms = min(timeout_ms, max(0.0, (idle_at - time.monotonic()) * 1e3))
            try:
                events = poller.poll(timeout_ms)
            except InterruptedError:
                continue
            if not events:
                on_idle = self.on_idle
                idle_at = on_idle() if on_idle is not None and idle_at is not None else None
                continue
            for fd, _ in events:
                if fd == self._wake_r:
                    return
            try:
                chunk = os.read(self._master, 4096)
            except BlockingIOError:
                continue
            except OSError as exc:
                # EIO: no client has the slave open right now (we hold the slave
                # ourselves, so this is rare); wait and keep serving.
                if exc.errno == errno.EIO:
                    time.sleep(0.01)
                    continue
                if self._closed:
                    return
                raise
            if not chunk:
                continue
            self._handle_chunk(chunk)
            on_idle = self.on_idle
            if on_idle is not None:
                idle_at = on_idle()

    def _handle_chunk(self, chunk: bytes) -> None:
        now = time.monotonic()
        self.bytes_in += len(chunk)
        if self.wire_timing:
            begin = max(now, self._rx_wire_end)
            self._rx_wire_end = begin + len(chunk) * self.byte_time_s
        else:
            begin = now
            self._rx_wire_end = now
        if self.echo:
            # The host's transmitter is wired to its own receiver: the echo
            # comes back byte by byte as it is sent, and occupies the line.
            self.send(chunk, at=begin)
        if not self.connected:
            return
        if not self.baud_matches():
            chunk = garble(chunk)
        callback = self._on_receive
        if callback is not None:
            try:
                callback(chunk, self._rx_wire_end)
            except Exception:  # a device bug must not kill the port
                log.exception("device handler failed on %d bytes", len(chunk))


#: How long a write waits for a client that does not read before bytes are lost, s.
WRITE_STALL_S = 1.0

__all__ = ["IDLE_WORK_MIN_S", "PACE_CHUNK_S", "WRITE_STALL_S", "PtySerialEndpoint"]
