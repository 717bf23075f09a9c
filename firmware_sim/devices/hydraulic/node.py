"""The drive-node firmware: CAN frames in and out of one DrivePlant.

Each sample period (1/rate_hz, simulated time) the node reads its sensors
(odometer, pressure), sends DriveStatus (0x180+node) and, if enabled,
ReferencePosition (0x280+node, the true x_F as a lab's external position
sensor would report it). It obeys DriveCommand (0x200+node): enable, mode,
rack-velocity setpoint, and DriveConfig (0x300+node): the command watchdog,
acknowledged with DriveConfigAck (0x380+node). The watchdog stops the motor
(state ``watchdog``) when no command arrived for ``command_timeout_s``; the
next command clears it.

Time comes from the one simulator clock (:mod:`firmware_sim.clock`):

* a :class:`~firmware_sim.clock.SteppedClock`: the node follows every
  ``clock.advance(dt)`` (it registers :meth:`SimulatedDriveNode.sync`), steps
  the plant and sends every frame due in that interval, at once; a whole hand
  steps in lock-step, faster than real time;
* real time (``REAL_TIME``, the default): a :class:`DriveNodeGroup` thread
  reads the bus and brings every node of the bus up to the wall clock.

Faults (``FAULT_KEYS``, a spec string or a parsed mapping, and attributes
changeable while running): ``drop_status`` (no status frames), ``stale``
(status keeps coming with frozen data and frozen rolling counter),
``drop_reference``. :meth:`SimulatedDriveNode.restart` is the firmware starting
again (what a hung node's own hardware watchdog does): disabled, motor stopped,
the command watchdog back at its power-on setting, the rolling counter from 0.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Mapping
from typing import Any

import can

from firmware_sim.clock import Clock, SteppedClock, resolve_clock
from firmware_sim.devices.hydraulic.plant import DrivePlant
from firmware_sim.faults import parse_fault_spec
from protocols.hydraulic.frames import (
    COMMAND_BASE_ID,
    CONFIG_BASE_ID,
    CommandFrame,
    ConfigAckFrame,
    ConfigFrame,
    DriveMode,
    DriveState,
    FrameError,
    ReferenceFrame,
    StatusFrame,
    decode_frame,
    encode_config_ack,
    encode_reference,
    encode_status,
)

log = logging.getLogger(__name__)


class SimulatedDriveNode:
    """One hydraulic drive node on a python-can bus (node id 1..127)."""

    #: Fault keys of one node (``--faults``-style spec or a parsed mapping).
    FAULT_KEYS: Mapping[str, type] = {"drop_status": bool, "stale": bool,
                                      "drop_reference": bool}

    def __init__(
        self,
        bus: can.BusABC,
        node_id: int,
        plant: DrivePlant,
        rate_hz: float = 200.0,
        *,
        clock: Clock | None = None,
        command_timeout_s: float | None = 0.5,
        send_reference: bool = True,
        faults: str | Mapping[str, Any] | None = None,
    ) -> None:
        if not 1 <= node_id <= 127:
            raise ValueError(f"node id must be 1..127, got {node_id}")
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.bus = bus
        self.node_id = node_id
        self.plant = plant
        self.rate_hz = rate_hz
        self.period_s = 1.0 / rate_hz
        self.command_timeout_s = command_timeout_s
        #: the watchdog setting the firmware starts with (a DriveConfig changes it until
        #: the next restart)
        self.power_on_timeout_s = command_timeout_s
        self.send_reference = send_reference
        # Faults.
        spec = (parse_fault_spec(faults, self.FAULT_KEYS) if isinstance(faults, str) or faults
                is None else dict(faults))
        unknown = sorted(set(spec) - set(self.FAULT_KEYS))
        if unknown:
            raise ValueError(f"drive node {node_id}: unknown fault(s) {unknown}; allowed: "
                             f"{', '.join(sorted(self.FAULT_KEYS))}")
        self.drop_status = bool(spec.get("drop_status", False))
        self.stale = bool(spec.get("stale", False))
        self.drop_reference = bool(spec.get("drop_reference", False))
        # Firmware state.
        self.enabled = False
        self.mode = DriveMode.STOP
        self.setpoint_m_s = 0.0
        self._last_command_t: float | None = None
        self._watchdog = False
        self._sim_t = 0.0
        self._next_sample_t = 0.0
        self._counter = 0
        self._last_status: StatusFrame | None = None
        self._lock = threading.RLock()
        self._group: DriveNodeGroup | None = None
        # Diagnostics.
        self.status_sent = 0
        self.commands_received = 0
        self.bad_frames = 0
        self.configs_received = 0
        self.restarts = 0
        self.clock = resolve_clock(clock)
        self._t0 = self.clock.now()
        if isinstance(self.clock, SteppedClock):
            self.clock.on_advance(self.sync)

    # -- state --------------------------------------------------------------------------------
    @property
    def sim_time_s(self) -> float:
        """Simulated time of this node, s."""
        return self._sim_t

    @property
    def state(self) -> DriveState:
        """The drive state the next status frame reports."""
        if not self.enabled:
            return DriveState.DISABLED
        if self._watchdog:
            return DriveState.WATCHDOG
        if self.plant.overpressure:
            return DriveState.OVERPRESSURE
        p = self.plant
        v = p.motor_setpoint_m_s
        if (v > 0 and p.x_a_m >= p.params.rack_stroke_m) or (v < 0 and p.x_a_m <= 0.0):
            return DriveState.END_STOP
        return DriveState.ENABLED

    # -- commands -----------------------------------------------------------------------------
    def handle_message(self, msg: can.Message) -> None:
        """Act on a frame from the bus if it is this node's DriveCommand."""
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            return
        if msg.arbitration_id not in (COMMAND_BASE_ID + self.node_id,
                                      CONFIG_BASE_ID + self.node_id):
            return
        try:
            frame = decode_frame(msg.arbitration_id, bytes(msg.data))
        except FrameError as exc:
            self.bad_frames += 1
            log.warning("drive node %d: %s", self.node_id, exc)
            return
        if isinstance(frame, CommandFrame):
            self.apply_command(frame)
        elif isinstance(frame, ConfigFrame):
            self.apply_config(frame)

    def apply_config(self, frame: ConfigFrame) -> None:
        """Set the command watchdog (0 = off) and acknowledge what is now in force."""
        with self._lock:
            self.configs_received += 1
            self.command_timeout_s = frame.watchdog_ms / 1000.0 if frame.watchdog_ms else None
            ms = 0 if self.command_timeout_s is None else round(self.command_timeout_s * 1000)
            self._send(*encode_config_ack(ConfigAckFrame(self.node_id, ms, frame.counter)))

    def apply_command(self, frame: CommandFrame) -> None:
        """Take a decoded command: enable, mode and setpoint (rack velocity)."""
        with self._lock:
            self.commands_received += 1
            self._last_command_t = self._sim_t
            self._watchdog = False
            self.enabled = frame.enable
            self.mode = frame.mode
            self.setpoint_m_s = frame.setpoint
            self._apply_motor()

    def restart(self) -> None:
        """The firmware starts again (a reset): what it kept in RAM is gone.

        Disabled, mode stop, no setpoint (the motor stops, the rack and the oil stay
        where they are: the plant is not touched), the command watchdog at its power-on
        setting, the rolling counter from 0, a hang (``stale``) over. The host has to
        notice (the node reports ``disabled`` although it was enabled) and restore what
        it had set: the watchdog, the enable, a setpoint where the drive is."""
        with self._lock:
            self.restarts += 1
            self.stale = False
            self.enabled = False
            self.mode = DriveMode.STOP
            self.setpoint_m_s = 0.0
            self._last_command_t = None
            self._watchdog = False
            self.command_timeout_s = self.power_on_timeout_s
            self._counter = 0
            self._last_status = None
            self._apply_motor()

    def _apply_motor(self) -> None:
        drive = self.enabled and not self._watchdog and self.mode is DriveMode.VELOCITY
        self.plant.set_motor(self.setpoint_m_s if drive else 0.0)

    def _check_watchdog(self) -> None:
        if (self.enabled and self.command_timeout_s is not None and not self._watchdog
                and self._last_command_t is not None
                and self._sim_t - self._last_command_t > self.command_timeout_s):
            self._watchdog = True
            self._apply_motor()

    def _poll_bus(self) -> None:
        group = self._group
        if group is not None:
            if not self.clock.realtime:
                group.poll()  # stepped: whichever node polls first dispatches to all
            return  # real time: the group's thread dispatches frames
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            self.handle_message(msg)

    # -- time ---------------------------------------------------------------------------------
    def sync(self, now_s: float) -> None:
        """Bring the node up to clock time ``now_s``: step the plant, send the frames due.

        Called by the stepped clock on every advance, or by the real-time group.
        """
        self._advance(max(0.0, now_s - self._t0 - self._sim_t))

    def _advance(self, dt_s: float) -> None:
        if not dt_s >= 0:
            raise ValueError(f"dt_s must be >= 0, got {dt_s}")
        with self._lock:
            end = self._sim_t + dt_s
            while self._next_sample_t <= end + 1e-12:
                self._poll_bus()
                self.plant.step(max(0.0, self._next_sample_t - self._sim_t))
                self._sim_t = self._next_sample_t
                self._check_watchdog()
                self._sample()
                self._next_sample_t += self.period_s
            self._poll_bus()
            self.plant.step(max(0.0, end - self._sim_t))
            self._sim_t = end

    def _sample(self) -> None:
        if not self.stale or self._last_status is None:
            m = self.plant.measure()
            self._last_status = StatusFrame(
                node=self.node_id,
                x_a_m=m.x_a_m,
                pressure_bar=max(-327.68, min(327.67, m.pressure_bar)),
                state=self.state,
                counter=self._counter,
                motor_direction=self.plant.motor_direction,
            )
            self._counter = (self._counter + 1) % 256
        if not self.drop_status:
            self._send(*encode_status(self._last_status))
            self.status_sent += 1
        if self.send_reference and self.enabled and not self.drop_reference and not self.stale:
            self._send(*encode_reference(ReferenceFrame(
                self.node_id, self.plant.x_f_m, self._last_status.counter)))

    def _send(self, arbitration_id: int, data: bytes) -> None:
        msg = can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False,
                          timestamp=self._sim_t)
        try:
            self.bus.send(msg)
        except can.CanError as exc:
            log.warning("drive node %d: send failed: %s", self.node_id, exc)

    def close(self) -> None:
        """Stop the real-time group this node runs in, if any."""
        group = self._group
        if group is not None:
            group.close()


class DriveNodeGroup:
    """The nodes sharing one bus: one reader dispatches frames to them by id.

    Real time: :meth:`start` runs a thread that reads the bus and brings every
    node up to the clock. With a stepped clock the clock drives the nodes and
    :meth:`start` does nothing; the first node to look for commands reads the
    bus for all of them (:meth:`poll`): nodes sharing a bus object must not
    read it each on their own, or one would swallow the others' frames.
    """

    def __init__(self, bus: can.BusABC, nodes: list[SimulatedDriveNode]) -> None:
        if not nodes:
            raise ValueError("a drive node group needs at least one node")
        if len({n.clock for n in nodes}) != 1:
            raise ValueError("the nodes of a group share one clock")
        self.clock = nodes[0].clock
        self.bus = bus
        self.nodes = list(nodes)
        self.period_s = min(n.period_s for n in nodes)
        self._by_id = {COMMAND_BASE_ID + n.node_id: n for n in nodes}
        if len(self._by_id) != len(nodes):
            raise ValueError("two drive nodes share a node id")
        self._by_id.update({CONFIG_BASE_ID + n.node_id: n for n in nodes})
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        for n in nodes:
            if n._group is not None:
                raise RuntimeError(f"drive node {n.node_id} already runs in a group")
            n._group = self
        self.overruns = 0
        self._polled_at: float | None = None

    def poll(self) -> None:
        """Dispatch every frame waiting on the bus to its node (stepped clock).

        Once per clock instant: every node looks for commands before each plant
        step, and with a dozen nodes on one clock all but the first look would
        find the bus already read (a frame arriving meanwhile waits one step).
        """
        now = self.clock.now()
        if now == self._polled_at:
            return
        self._polled_at = now
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            node = self._by_id.get(msg.arbitration_id)
            if node is not None:
                node.handle_message(msg)

    def start(self) -> None:
        """Start the thread (real time only)."""
        if not self.clock.realtime:
            return
        self._thread = threading.Thread(target=self._run, name="drive-nodes", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_tick = time.monotonic() + self.period_s
        while not self._stop.is_set():
            timeout = next_tick - time.monotonic()
            if timeout > 0:
                try:
                    msg = self.bus.recv(timeout=timeout)
                except (can.CanError, OSError, ValueError):
                    if self._stop.is_set():
                        return
                    raise
                if msg is not None:
                    node = self._by_id.get(msg.arbitration_id)
                    if node is not None:
                        node.handle_message(msg)
                continue
            now = time.monotonic()
            t_sim = self.clock.now()
            for node in self.nodes:
                node.sync(t_sim)
            next_tick += self.period_s
            if next_tick < now:  # fell behind (loaded machine): skip, do not burst
                self.overruns += 1
                next_tick = now + self.period_s

    def close(self) -> None:
        """Stop the thread (nodes keep their state)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        for n in self.nodes:
            with contextlib.suppress(AttributeError):
                n._group = None
