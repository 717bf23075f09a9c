"""A bus of simulated Dynamixel servos behind one pseudo-terminal (time and transport).

``SimulatedDynamixelBus`` owns what the pure :class:`~.firmware.DynamixelFirmware`
does not: the clock, the pty endpoint (:class:`PtySerialEndpoint`: raw pty,
wire timing, echo, byte faults) and the schedule of replies on the wire.

* **Time** (:mod:`firmware_sim.clock`). With ``clock=REAL_TIME`` (default) the
  physics catches up with the wall clock on every received chunk and every
  backdoor access, in 1 ms ticks (an idle servo is fast-forwarded in closed
  form and costs nothing); ``step(dt_s)`` adds simulated time on top (faster
  than real time). With a :class:`~firmware_sim.clock.SteppedClock` the servos
  move only when that clock advances (every device sharing it moves
  together); ``step(dt_s)`` is then ``clock.advance(dt_s)``.
* **World coupling** (:meth:`attach_world`): a :class:`ServoWorld` steps all
  servos in lock-step, 1 ms tick by tick, and returns the external torque on
  each shaft (:mod:`.lockstep`). In real time a background thread keeps the
  physics within 10 ms of the wall clock while a world is attached.
* **Baud rates.** Every servo has its own Baud Rate and hears the host only at
  that rate; replies are paced at the host's rate.
* **Framing.** A gap of more than 1.5 ms of wire time inside a packet drops
  the partial packet [P2 "Byte to Byte Time"].
* **Reply timing.** A reply starts ``Return Delay Time + t_proc`` after the
  request's last byte (t_proc: the model's firmware turnaround,
  ``tables/models.toml``); in a SYNC/BULK READ chain (or a broadcast PING)
  each servo starts its own delay after the previous status ends. The whole
  chain goes to the pty writer as one transmission with each part's start
  instant (:meth:`PtySerialEndpoint.send_chain`), so 16 replies cost one paced
  write pass, not 16 sleeps. ``wire_timing=False`` drops all modelled delays.
  In real time the physics then runs ahead to the end of the replies on the
  modelled wire (no request can reach the servos before it) while the reply
  waits for its wire time, and, while a host cycles fast, each 1 ms tick runs
  just after its boundary in the reader's idle time, with the polled Present*
  items brought up to date (:meth:`SimulatedDynamixelBus._idle`), so the next
  request is answered without waiting for that work.
* **Faults that cut a reply** (``truncate=ID``): that servo's status stops
  after its first half and nothing follows it on the line.
* **Half-duplex collisions** (fault key ``collisions``, wire timing on): host
  bytes sent while a servo's reply occupies the modelled wire are lost to the
  servos (counted in ``collisions``).

Faults (``faults="corrupt=0.01,mute=2"`` or an already parsed mapping) are
parsed here with :func:`firmware_sim.faults.parse_fault_spec`; keys in
:data:`FAULT_KEYS` and README.md.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Protocol

from firmware_sim.clock import REAL_TIME, Clock
from firmware_sim.faults import BYTE_FAULT_KEYS, ByteFaults, FaultSpecError, parse_fault_spec
from firmware_sim.transports.pty_serial import PtySerialEndpoint
from protocols.dynamixel.ids import parse_ids
from protocols.dynamixel.wire import baud_register_value

from .factory import make_servo
from .firmware import DynamixelFirmware
from .interface2 import Reply
from .lockstep import LockStep
from .models import model_number, servo_model
from .physics import TICK_S
from .servo import HW_INPUT_VOLTAGE, HW_OVERHEATING, HW_OVERLOAD, SimulatedServo

log = logging.getLogger(__name__)

INTER_BYTE_TIMEOUT_S = 1.5e-3
#: Period of the background catch-up while a world is attached (real time), s.
WORLD_SYNC_S = 0.01
#: Replies are paced by the reader thread that received the request whenever the line
#: is idle (False: always by the pty's writer thread; kept for comparison benchmarks).
INLINE_REPLIES = True

#: While a host has sent something within this long, the physics ticks in the reader's
#: idle time, just after each 1 ms tick boundary (:meth:`SimulatedDynamixelBus._idle`),
#: not when the next request arrives and waits for it (16 servos: ~150 µs a tick), s.
#: Short: a loop faster than ~300 Hz, where that wait costs rate, keeps it going; a
#: slower one (the daemon's 200 Hz) costs at most three extra wake-ups per request.
IDLE_TICKS_WHILE_ACTIVE_S = 0.003
#: How long after a tick boundary the idle tick runs, s (the wake-up is late anyway).
IDLE_TICK_SLACK_S = 0.00002

FAULT_KEYS: dict[str, type] = {
    **BYTE_FAULT_KEYS,
    "mute": list,
    "truncate": list,
    "overload": list,
    "overheat": list,
    "voltage": list,
    "collisions": bool,
}
_FAULT_BITS = {"overload": HW_OVERLOAD, "overheat": HW_OVERHEATING, "voltage": HW_INPUT_VOLTAGE}


class ServoWorld(Protocol):
    """A mechanism that feels and moves the servos of a bus (``firmware_sim/world/``).

    Attached with :meth:`SimulatedDynamixelBus.attach_world`, it is stepped once
    per 1 ms servo tick with every servo of the bus in lock-step. Angles are the
    physical output shafts (rad; positive and zero as Present Position at the
    factory settings: Drive Mode bit 0 clear, Homing Offset 0), velocities rad/s;
    the returned torques (N·m) act on those shafts in that same tick.
    """

    def step(self, dt_s: float, angles_rad: dict[int, float],
             velocities_rad_s: dict[int, float]) -> dict[int, float]:
        """Advance the world by ``dt_s`` (one servo tick, s) given every bound servo's
        shaft angle (rad) and velocity (rad/s), keyed by servo ID; return the external
        torque on each servo's output shaft (N·m, positive towards increasing Present
        Position). A servo missing from the result feels no torque this tick."""
        ...


def parse_faults(faults: str | Mapping[str, Any] | None) -> dict[str, Any]:
    """A ``--faults`` spec (or an already parsed mapping) checked against :data:`FAULT_KEYS`."""
    if faults is None or isinstance(faults, str):
        return parse_fault_spec(faults, FAULT_KEYS)
    unknown = sorted(set(faults) - set(FAULT_KEYS))
    if unknown:
        raise FaultSpecError(f"unknown fault(s) {', '.join(map(repr, unknown))}; "
                             f"allowed: {', '.join(sorted(FAULT_KEYS))}")
    return dict(faults)


class SimulatedDynamixelBus:
    """Servos of one model on a pseudo-terminal; starts serving immediately."""

    def __init__(self, model: str = "XM430-W350", ids: str | Sequence[int] = (1,), *,
                 protocol: int = 2, baud: int = 1_000_000, wire_timing: bool = True,
                 echo: bool = False, faults: str | Mapping[str, Any] | None = "",
                 clock: Clock = REAL_TIME) -> None:
        if protocol not in (1, 2):
            raise ValueError(f"protocol must be 1 or 2, not {protocol}")
        spec = servo_model(model_number(model, protocol))
        parsed = parse_faults(faults)
        baud_value = baud_register_value(baud, spec.info.protocol)  # refuses unlisted rates
        if not spec.info.min_baud_bps <= baud <= spec.info.max_baud_bps:
            raise ValueError(f"{spec.name} runs at {spec.info.min_baud_bps}.."
                             f"{spec.info.max_baud_bps} bit/s, not {baud}")
        self.model = spec
        self.clock = clock
        self._lock = threading.RLock()
        self._sim_now = clock.now()
        self._offset_s = 0.0
        self._closed = False
        self._stepper = LockStep(())  # servos join below (their setup already reads time)
        servos: list[SimulatedServo] = []
        for sid in parse_ids(ids):
            servo = make_servo(spec, sid, self._advance, self._lock)
            servo.write_item(servo.BAUD_RATE, baud_value)
            if spec.info.protocol == 2 and protocol == 1:
                servo.write_item("Protocol Type", 1)
            servos.append(servo)
        self.firmware = DynamixelFirmware(servos, fast_read=spec.info.fast_read_supported)
        self._stepper.servos = servos
        for key, bits in _FAULT_BITS.items():
            for sid in parsed.get(key, []):
                self._servo_for_fault(key, sid).inject_hardware_error(bits)
        for sid in parsed.get("mute", []):
            self._servo_for_fault("mute", sid).muted = True
        for sid in parsed.get("truncate", []):
            self._servo_for_fault("truncate", sid).truncates = True
        self._last_rx_end = 0.0
        self._reply_end = 0.0
        self._tx_windows: deque[tuple[float, float]] = deque()
        #: host transmissions dropped because they overlapped a servo's reply
        self.collisions = 0
        #: host bytes fully processed (tests wait on it after unanswered packets)
        self.bytes_handled = 0
        self.model_collisions = bool(parsed.get("collisions", False))
        self.endpoint = PtySerialEndpoint(baud=baud, wire_timing=wire_timing, echo=echo,
                                          faults=ByteFaults.from_spec(parsed),
                                          check_client_baud=False)
        self.path = self.endpoint.path
        self._ticker: threading.Thread | None = None
        self._ticker_stop = threading.Event()
        on_advance = getattr(clock, "on_advance", None)
        if not clock.realtime and callable(on_advance):
            on_advance(self._on_clock)
        if clock.realtime and wire_timing:
            self.endpoint.on_idle = self._idle
        self.endpoint.start(self._on_receive)

    def _servo_for_fault(self, key: str, sid: int) -> SimulatedServo:
        for servo in self.firmware.all:
            if servo.id == sid:
                return servo
        raise FaultSpecError(f"--faults {key}={sid}: no servo with ID {sid} on this bus")

    # ------------------------------------------------------------ the backdoor's view
    @property
    def servos(self) -> dict[int, SimulatedServo]:
        """ID -> servo: the simulator's truth and fault injection (see servo.py)."""
        return self.firmware.servos

    @property
    def discarded(self) -> list[Any]:
        """Garbage the servos' parsers threw away (last 100 events)."""
        return self.firmware.discarded

    @property
    def world(self) -> ServoWorld | None:
        """The attached world, or None."""
        return self._stepper.world

    @property
    def sim_time_s(self) -> float:
        """Simulated time the physics has reached (clock time + ``step`` offsets), s."""
        return self._sim_now

    # ------------------------------------------------------------ time
    def _advance(self, until: float | None = None) -> None:
        """Bring the physics up to the clock (plus what ``step`` added), or to the later
        wall-clock instant ``until`` (real time only: see :meth:`_send`)."""
        with self._lock:
            target = self.clock.now() + self._offset_s
            if until is not None:
                target = max(target, until + self._offset_s)
            dt = target - self._sim_now
            if dt > 0:
                self._sim_now = target
                self._stepper.advance(dt)

    def _on_clock(self, now: float) -> None:
        if not self._closed:
            self._advance()

    def step(self, dt_s: float) -> None:
        """Advance every servo by ``dt_s`` simulated seconds.

        Stepped clock: ``clock.advance(dt_s)`` (every device on it moves).
        Real time: catch up with the wall clock, then add ``dt_s`` on top.
        """
        if not dt_s >= 0:
            raise ValueError(f"step dt_s must be >= 0, got {dt_s}")
        advance = getattr(self.clock, "advance", None)
        if not self.clock.realtime and callable(advance):
            advance(dt_s)
            return
        with self._lock:
            self._offset_s += dt_s
            self._advance()

    def attach_world(self, world: ServoWorld, ids: Iterable[int] | None = None) -> None:
        """Couple ``world`` to the servos ``ids`` (default: all), stepping in lock-step.

        The world is bolted to the servos present now: keys are their IDs at
        attach time, and a later ID change on the bus does not rewire it.
        """
        if not callable(getattr(world, "step", None)):
            raise TypeError(f"a world needs step(dt_s, angles, velocities); got {world!r}")
        with self._lock:
            self._advance()
            servos = self.servos
            wanted = sorted(servos) if ids is None else list(ids)
            missing = [i for i in wanted if i not in servos]
            if missing:
                raise ValueError(f"no servo with ID {missing} on this bus (IDs: {sorted(servos)})")
            self._stepper.attach(world, {i: servos[i] for i in wanted})
        if self.clock.realtime and self._ticker is None:
            self._ticker_stop.clear()
            self._ticker = threading.Thread(target=self._tick_loop, daemon=True,
                                            name=f"dxl-world {self.path}")
            self._ticker.start()

    def detach_world(self) -> None:
        """Uncouple the world; servos move on their own again."""
        self._stop_ticker()
        with self._lock:
            self._advance()
            if self._stepper.world is not None:
                self._stepper.detach()

    def _tick_loop(self) -> None:
        while not self._ticker_stop.wait(WORLD_SYNC_S):
            try:
                self._advance()
            except Exception:  # a world bug must not stop the bus; it is logged once a tick
                log.exception("world step failed")

    def _stop_ticker(self) -> None:
        self._ticker_stop.set()
        if self._ticker is not None and self._ticker is not threading.current_thread():
            self._ticker.join(timeout=2.0)
        self._ticker = None

    # ------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Stop serving and release the pty."""
        self._closed = True
        self._stop_ticker()
        self.endpoint.close()

    def __enter__(self) -> SimulatedDynamixelBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _idle(self) -> float | None:
        """The reader's idle work (PtySerialEndpoint.on_idle): while a host cycles fast,
        run the physics ticks that are due and bring the polled Present* items up to
        date now, so that the next request is answered without that work. Causal: a
        host byte not read yet has not arrived in the model (the reader timestamps
        arrival), so a tick whose boundary has passed cannot depend on it. Returns
        the next tick boundary (monotonic s), or None when the host is quiet."""
        if self._closed or self._stepper.world is not None:
            return None
        with self._lock:
            self._advance()
            for servo in self.firmware.all:
                servo.prepare_present()
            ahead = max(0.0, self._sim_now - (self.clock.now() + self._offset_s))
            carry = self._stepper.carry_s
        if time.monotonic() - self._last_rx_end > IDLE_TICKS_WHILE_ACTIVE_S:
            return None  # the host is not cycling fast: the next request catches up
        return time.monotonic() + ahead + (TICK_S - carry) + IDLE_TICK_SLACK_S

    # ------------------------------------------------------------ receiving
    def _on_receive(self, chunk: bytes, t_done: float) -> None:
        try:
            self._receive(chunk, t_done)
        finally:
            self.bytes_handled += len(chunk)

    def _receive(self, chunk: bytes, t_done: float) -> None:
        endpoint = self.endpoint
        firmware = self.firmware
        with self._lock:
            self._advance()
            client = endpoint.client_baud()
            if client is not None and client != endpoint.baud:
                endpoint.baud = client  # pace replies at the host's rate
            begin = t_done - len(chunk) * endpoint.byte_time_s if endpoint.wire_timing else t_done
            if begin - self._last_rx_end > INTER_BYTE_TIMEOUT_S and firmware.partial:
                firmware.drop_partial()  # inter-byte timeout: the partial packet is dropped
            self._last_rx_end = t_done
            if self.model_collisions and endpoint.wire_timing and self._collides(begin, t_done):
                # The host transmitted while a servo was answering: on a half-duplex
                # line the servos' receivers see garbage (and are off while sending).
                self.collisions += 1
                log.warning("collision: %d host bytes arrived while a servo was answering "
                            "(%.0f µs before its reply ends); dropped", len(chunk),
                            (self._reply_end - begin) * 1e6)
                firmware.drop_partial()
                return
            replies = firmware.receive(chunk, client)
            if replies:
                self._send(replies, t_done)

    def _collides(self, begin: float, end: float) -> bool:
        """True if [begin, end] overlaps a reply window on the modelled wire."""
        windows = self._tx_windows
        while windows and windows[0][1] <= begin:
            windows.popleft()
        return any(start < end and begin < stop for start, stop in windows)

    def _send(self, replies: list[Reply], t_done: float) -> None:
        """Schedule a request's replies as one transmission (each part at its instant)."""
        endpoint = self.endpoint
        timed = endpoint.wire_timing
        byte_time = endpoint.byte_time_s
        # Several requests in one chunk: a reply never starts before the previous one ends.
        t = max(t_done, self._reply_end) if timed else t_done
        parts: list[tuple[float, bytes]] = []
        for reply in replies:
            delay = reply.servo.return_delay_s
            data, cut = reply.data, reply.cut
            if reply.servo.truncates and not cut:
                # Fault: the status stops mid-packet (a byte lost, a servo browning out);
                # nothing after it reaches the line.
                data, cut = data[:max(1, len(data) // 2)], True
            # The first reply waits the request's turnaround (and any fault latency);
            # each later one its own delay after the previous status.
            start = endpoint.reply_start(t, delay) if not parts else (t + delay if timed else t)
            parts.append((start, data))
            t = start + len(data) * byte_time if timed else start
            if timed and self.model_collisions:
                self._tx_windows.append((start, t))
            if cut:
                break
        self._reply_end = t

        def catch_up() -> None:
            # Half duplex: nothing reaches the servos before these replies have crossed
            # the wire, so the physics can run up to that instant now, while the bytes
            # wait for their wire time, instead of when the next request arrives (where
            # it would delay the answer); so can the Present* items a host keeps polling.
            if timed and self.clock.realtime:
                self._advance(until=t)
                for servo in self.firmware.all:
                    servo.prepare_present()

        # From the reader thread, with the line idle: pace the replies right here (no
        # hand-over to the writer thread; see PtySerialEndpoint.transmit_here), the
        # catch-up in the wait. Modelled collisions need the reader free to hear the
        # host while a reply is out.
        inline = (INLINE_REPLIES and not self.model_collisions
                  and endpoint.transmit_here(parts, catch_up))
        if not inline:
            endpoint.send_chain(parts)
        for reply in replies:
            for action in reply.after:
                action()
        if not inline:
            catch_up()


__all__ = ["FAULT_KEYS", "ServoWorld", "SimulatedDynamixelBus", "parse_faults"]
