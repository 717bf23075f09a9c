"""A serial-line CAN adapter (slcan / LAWICEL ASCII protocol) on a pseudo-terminal.

The simulator poses as a CANable-type USB-CAN adapter: a pty (the shared
:class:`PtySerialEndpoint`) speaking the LAWICEL commands, bridged to an
internal python-can ``virtual`` channel on which the simulated drive nodes
live. The host opens it exactly like hardware::

    can.Bus(interface="slcan", channel="/dev/pts/7", bitrate=1_000_000,
            sleep_after_open=0)

What python-can 4.6.1's ``slcan`` interface sends (can/interfaces/slcan.py):
``C\\r`` ``S8\\r`` ``\\r`` ``O\\r`` on open with a bit rate (set_bitrate closes,
sets ``Sn``, sends the empty data-bitrate code, opens), ``C\\r`` on shutdown,
``tIIIL<data>\\r`` / ``TIIIIIIIIL<data>\\r`` / ``r``/``R`` to transmit, ``V\\r``
and ``N\\r`` for versions. It splits input at ``\\r`` (OK) and ``\\a`` (error).

Commands answered (LAWICEL CAN232/CANUSB manual): ``Sn`` (n = 0..8, 10 k ..
1 Mbit/s), ``sxxyy`` (BTR0/BTR1, 8 MHz SJA1000 clock), ``O`` open, ``L``
listen only, ``C`` close, ``t``/``T``/``r``/``R`` transmit (ack ``z\\r`` /
``Z\\r``), ``F`` status flags, ``V`` version, ``v`` firmware version, ``N``
serial number, ``Z0``/``Z1`` time stamps, ``M``/``m`` acceptance code/mask,
empty line; anything else, or a command in the wrong state (bit rate while
open, transmit while closed), answers ``\\a``.

The CAN wire is modelled: every frame (either direction) occupies the bus for
its exact bit count with stuffing (protocols.hydraulic.can_timing) at the bus
bit rate, one after the other; a frame from the bus reaches the host only
once its last bit has passed. If the host selected a different bit rate than
the bus runs at, the adapter sees only bus errors: nothing is received,
transmissions never appear, and ``F`` reports bus error / error passive. A
backlog longer than ``max_backlog_s`` (bus overloaded) loses frames and sets
the data-overrun flag.

The adapter's own receive FIFO towards the host is modelled too: a host that
reads slower than the bus delivers (python-can's slcan reader on a loaded
machine) fills it, and once ``max_host_backlog_bytes`` wait in the pty's
transmit queue (:attr:`PtySerialEndpoint.queued_bytes`) every further frame
is **dropped whole**, counted in :attr:`frames_lost` /
:attr:`frames_lost_host_backlog` and reported with the data-overrun flag
(``F`` bit 3), as a real adapter's overrun does. A frame is never cut: the
host sees either a complete ``t...`` line or none.

``frames_on_bus`` / ``bits_on_bus`` count what crossed the modelled bus:
measured load = bits_on_bus / (bitrate · elapsed), to set against
``protocols.hydraulic.frames.bus_load`` (worst-case stuffing).
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import logging
import threading
import time

import can

from firmware_sim.transports.pty_serial import PtySerialEndpoint
from firmware_sim.transports.slcan_codec import (
    ERR,
    FIRMWARE_VERSION,
    FLAG_BUS_ERROR,
    FLAG_ERR_PASSIVE,
    FLAG_OVERRUN,
    FLAG_TX_FULL,
    HARDWARE_VERSION,
    OK,
    SLCAN_BITRATES,
    btr_bitrate,
    format_frame,
    is_hex,
    parse_frame,
)
from firmware_sim.transports.slcan_link import SlcanDeviceBus
from protocols.hydraulic.can_timing import exact_frame_bits

log = logging.getLogger(__name__)

class SlcanPtyAdapter:
    """LAWICEL adapter on a pty, bridged to python-can virtual channel ``channel``.

    ``channel=None``: no virtual channel; the devices use :attr:`device_bus`
    instead, an in-process link with the same wire model and no per-frame
    threads or copies (:mod:`firmware_sim.transports.slcan_link`).

    ``bitrate_bps`` is the bus's bit rate (what the drive nodes run at).
    ``wire_timing=False`` delivers frames without bit-time delays (fast tests).
    ``max_host_backlog_bytes`` is the adapter's receive FIFO towards the host
    (default 4096 bytes, about 180 standard 8-byte frames as ASCII).
    """

    def __init__(self, channel: str | None, *, bitrate_bps: int = 1_000_000,
                 wire_timing: bool = True, max_backlog_s: float = 0.05,
                 max_host_backlog_bytes: int = 4096, serial_number: str = "HC01") -> None:
        if bitrate_bps not in SLCAN_BITRATES.values():
            raise ValueError(f"bus bit rate {bitrate_bps} is not an slcan rate; allowed: "
                             f"{sorted(SLCAN_BITRATES.values())}")
        self.channel = channel
        self.bitrate_bps = bitrate_bps
        self.wire_timing = wire_timing
        self.max_backlog_s = max_backlog_s
        if max_host_backlog_bytes < 64:
            raise ValueError(f"max_host_backlog_bytes must be >= 64, got "
                             f"{max_host_backlog_bytes}")
        self.max_host_backlog_bytes = max_host_backlog_bytes
        self.serial_number = serial_number
        self.host_bitrate_bps: int | None = None  # None: never set, adapter default = bus rate
        #: False while the CAN cable between this adapter and the nodes is pulled: as at a
        #: wrong bit rate, nothing is received and no transmission is acknowledged
        self.bus_connected = True
        self.is_open = False
        self.listen_only = False
        self.timestamps = False
        self.flags = 0
        self.frames_to_host = 0
        self.frames_from_host = 0
        self.frames_lost = 0
        #: of :attr:`frames_lost`, those dropped because the host read too slowly
        self.frames_lost_host_backlog = 0
        #: Frames and bits that crossed the modelled bus (for measured bus load).
        self.frames_on_bus = 0
        self.bits_on_bus = 0
        self._rx_buffer = b""
        self._bus_free_at = 0.0
        self._t0 = time.monotonic()
        self._lock = threading.Condition()
        self._tx_queue: list[tuple[float, int, can.Message]] = []
        self._seq = itertools.count()
        self._closed = False
        self.endpoint = PtySerialEndpoint(baud=115200, wire_timing=False,
                                          check_client_baud=False)
        self.path = self.endpoint.path
        self._bus: can.BusABC | None = None
        #: the devices' bus when ``channel`` is None (the in-process link), else None
        self.device_bus: SlcanDeviceBus | None = None
        self._threads: list[threading.Thread] = []
        if channel is None:
            self.device_bus = SlcanDeviceBus(self)
        else:
            self._bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
            self._threads = [
                threading.Thread(target=self._bus_loop, name=f"slcan-rx {self.path}",
                                 daemon=True),
                threading.Thread(target=self._tx_loop, name=f"slcan-tx {self.path}",
                                 daemon=True)]
        self.endpoint.start(self._on_host_bytes)
        for thread in self._threads:
            thread.start()

    # -- wire model -------------------------------------------------------------------------
    @property
    def bitrate_matches(self) -> bool:
        """False when the host configured a bit rate other than the bus's."""
        return self.host_bitrate_bps is None or self.host_bitrate_bps == self.bitrate_bps

    def _occupy_bus(self, msg: can.Message, ready_at: float) -> float | None:
        """Reserve the bus for ``msg``; returns when its last bit has passed (None = lost)."""
        data = b"" if msg.is_remote_frame else bytes(msg.data)
        bits = exact_frame_bits(msg.arbitration_id, data, extended=msg.is_extended_id,
                                remote=msg.is_remote_frame)
        with self._lock:
            if not self.wire_timing:
                self.frames_on_bus += 1
                self.bits_on_bus += bits
                return ready_at
            start = max(ready_at, self._bus_free_at)
            if start - ready_at > self.max_backlog_s:
                self.flags |= FLAG_OVERRUN
                self.frames_lost += 1
                return None
            self.frames_on_bus += 1
            self.bits_on_bus += bits
            self._bus_free_at = start + bits / self.bitrate_bps
            return self._bus_free_at

    # -- bus -> host ------------------------------------------------------------------------
    def _bus_loop(self) -> None:
        assert self._bus is not None
        while not self._closed:
            try:
                msg = self._bus.recv(timeout=0.2)
            except (can.CanError, OSError, ValueError):
                if self._closed:
                    return
                raise
            if msg is None or msg.is_error_frame:
                continue
            part = self.frame_for_host(msg, time.monotonic())
            if part is not None:
                self.endpoint.send(part[1], at=part[0])

    def frame_for_host(self, msg: can.Message, now: float,
                       held_bytes: int = 0) -> tuple[float, bytes] | None:
        """A frame a device put on the bus at ``now``: (when it reaches the host, its line).

        Runs the wire model and the counters; None when the host never sees it (a
        wrong bit rate, the cable pulled, the adapter closed, a frame lost). The
        caller hands the line to the pty (:attr:`endpoint`); ``held_bytes`` are lines
        it still holds for the pty, counted in the host FIFO's fill.
        """
        if not self.bitrate_matches or not self.bus_connected:
            self.flags |= FLAG_BUS_ERROR | FLAG_ERR_PASSIVE
            return None
        done = self._occupy_bus(msg, now)
        if done is None or not self.is_open:
            return None  # a closed adapter does not report traffic
        stamp = None
        if self.timestamps:
            stamp = int((done - self._t0) * 1000)
        line = (format_frame(msg, stamp) + "\r").encode("ascii")
        if self.endpoint.queued_bytes + held_bytes + len(line) > self.max_host_backlog_bytes:
            # The FIFO towards the host is full: the whole frame is lost, never a part.
            with self._lock:
                self.flags |= FLAG_OVERRUN
                self.frames_lost += 1
                self.frames_lost_host_backlog += 1
            return None
        self.frames_to_host += 1
        return done, line

    # -- host -> bus ------------------------------------------------------------------------
    def _tx_loop(self) -> None:
        while True:
            with self._lock:
                while not self._tx_queue and not self._closed:
                    self._lock.wait()
                if self._closed:
                    return
                due, _, msg = self._tx_queue[0]
                delay = due - time.monotonic()
                if delay > 0:
                    self._lock.wait(delay)
                    continue
                heapq.heappop(self._tx_queue)
            assert self._bus is not None
            try:
                self._bus.send(msg)
            except can.CanError as exc:
                log.warning("slcan adapter: bus send failed: %s", exc)

    def _transmit(self, msg: can.Message) -> bool:
        """Queue a host frame for the bus; False when the transmit FIFO is full."""
        self.frames_from_host += 1
        if not self.bitrate_matches or not self.bus_connected:
            # No node acknowledges (wrong bit rate, or none on the cable): it never appears.
            self.flags |= FLAG_BUS_ERROR | FLAG_ERR_PASSIVE
            return True
        done = self._occupy_bus(msg, time.monotonic())
        if done is None:
            self.flags |= FLAG_TX_FULL
            return False
        if self.device_bus is not None:  # the link: the devices see it once it has passed
            self.device_bus.deliver(msg, done)
            return True
        with self._lock:
            heapq.heappush(self._tx_queue, (done, next(self._seq), msg))
            self._lock.notify_all()
        return True

    def _on_host_bytes(self, chunk: bytes, t_done: float) -> None:
        self._rx_buffer += chunk
        while True:
            cut = self._rx_buffer.find(b"\r")
            if cut < 0:
                if len(self._rx_buffer) > 64:  # no command is this long: garbage
                    self._rx_buffer = b""
                    self.endpoint.send(ERR)
                return
            line, self._rx_buffer = self._rx_buffer[:cut], self._rx_buffer[cut + 1:]
            self.endpoint.send(self._command(line.strip(b"\n").decode("ascii", "replace")))

    def _command(self, cmd: str) -> bytes:
        """Execute one LAWICEL command line; returns the reply bytes."""
        if cmd == "":
            return OK
        head = cmd[0]
        if head in "tTrR":
            if not self.is_open or self.listen_only:
                return ERR
            msg = parse_frame(cmd)
            if msg is None:
                return ERR
            if not self._transmit(msg):
                return ERR  # transmit FIFO full: the bus is overloaded
            return b"Z\r" if head in "TR" else b"z\r"
        if head == "S" and len(cmd) == 2:
            if self.is_open or cmd not in SLCAN_BITRATES:
                return ERR
            self.host_bitrate_bps = SLCAN_BITRATES[cmd]
            return OK
        if head == "s":
            rate = btr_bitrate(cmd[1:])
            if self.is_open or rate is None:
                return ERR
            self.host_bitrate_bps = rate
            return OK
        if cmd in ("O", "L"):
            if self.is_open:
                return ERR
            self.is_open, self.listen_only = True, cmd == "L"
            return OK
        if cmd == "C":
            if not self.is_open:
                return ERR
            self.is_open = False
            return OK
        if cmd == "F":
            with self._lock:
                flags, self.flags = self.flags, 0
            return f"F{flags:02X}\r".encode("ascii")
        if cmd == "V":
            return (HARDWARE_VERSION + "\r").encode("ascii")
        if cmd == "v":
            return (FIRMWARE_VERSION + "\r").encode("ascii")
        if cmd == "N":
            return f"N{self.serial_number}\r".encode("ascii")
        if cmd in ("Z0", "Z1"):
            if self.is_open:
                return ERR
            self.timestamps = cmd == "Z1"
            return OK
        if head in "Mm" and len(cmd) == 9:
            return OK if is_hex(cmd[1:]) and not self.is_open else ERR
        return ERR

    def stats(self) -> dict[str, int]:
        """Counters for the backdoor and benchmarks."""
        return {"frames_to_host": self.frames_to_host, "frames_from_host": self.frames_from_host,
                "frames_lost": self.frames_lost,
                "frames_lost_host_backlog": self.frames_lost_host_backlog,
                "frames_on_bus": self.frames_on_bus, "bits_on_bus": self.bits_on_bus,
                "host_backlog_bytes": self.endpoint.queued_bytes,
                "bytes_lost_by_pty": self.endpoint.bytes_lost}

    # -- lifecycle --------------------------------------------------------------------------
    def close(self) -> None:
        """Stop the bridge and release the pty and the virtual bus (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._lock.notify_all()
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=2.0)
        self.endpoint.close()
        with contextlib.suppress(can.CanError, OSError):
            if self._bus is not None:
                self._bus.shutdown()
            if self.device_bus is not None:
                self.device_bus.shutdown()

    def __enter__(self) -> SlcanPtyAdapter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
