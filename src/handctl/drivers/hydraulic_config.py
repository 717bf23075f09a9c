"""The part of :class:`~handctl.drivers.hydraulic.HydraulicDrive` that keeps what the host
set on the node: its command watchdog (DriveConfig, acknowledged by DriveConfigAck),
and whether the node may have lost it (a hung firmware, a restart) until
:meth:`DriveConfigPart.restore` puts it back. A mixin (split out to keep one job per
module); the attributes it uses are the drive's."""

from __future__ import annotations

import math
import threading
import time

from handctl.drivers.hydraulic_network import DriveNetwork
from handctl.drivers.hydraulic_types import DriveHealth, DriveSettings, DriveTimeout
from handctl.drivers.kalman import DriveKalmanFilter
from handctl.errors import LimitError
from protocols.hydraulic.frames import (
    WATCHDOG_MAX_MS,
    ConfigAckFrame,
    ConfigFrame,
    DriveState,
    encode_config,
)

COUNTER_MODULO = 256


class DriveConfigPart:
    """Watchdog configuration and restart bookkeeping of one drive (see the module)."""

    # provided by HydraulicDrive
    node: int
    network: DriveNetwork
    settings: DriveSettings
    health: DriveHealth
    _cond: threading.Condition
    _send_lock: threading.Lock
    _kalman: DriveKalmanFilter
    _config_counter: int
    _config_ack: ConfigAckFrame | None
    _host_enabled: bool
    _node_enabled_seen: bool
    lost: str
    watchdog_s: float | None
    #: a restore asked for while the node was not answering: done when it counts again
    _restore_pending: bool = False
    #: the DriveConfig counter of that restore, until its ack arrives
    _restore_counter: int | None = None

    def on_config_ack(self, frame: ConfigAckFrame) -> None:
        """Keep the node's acknowledgement of a DriveConfig (see :meth:`set_watchdog`)."""
        with self._cond:
            self._config_ack = frame
            if frame.counter == self._restore_counter:
                self._restore_counter = None
                self.lost = ""
                self.watchdog_s = frame.watchdog_ms / 1000.0 if frame.watchdog_ms else None
            self._cond.notify_all()

    def set_watchdog(self, timeout_s: float | None, *, wait_s: float = 0.5) -> float | None:
        """Set the node's command watchdog over CAN (DriveConfig); returns what it accepted.

        ``timeout_s`` None or 0 switches it off. The node answers with DriveConfigAck;
        no answer within ``wait_s`` is a :class:`DriveTimeout`.
        """
        ms = 0 if not timeout_s else math.ceil(timeout_s * 1000.0)
        if not 0 <= ms <= WATCHDOG_MAX_MS:
            raise LimitError(f"hydraulic drive node {self.node}: watchdog {timeout_s} s "
                             f"outside 0..{WATCHDOG_MAX_MS / 1000:g} s; not sent",
                             device="hydraulic drive", unit=f"node {self.node}")
        with self._cond:
            self._config_counter = (self._config_counter + 1) % COUNTER_MODULO
            counter = self._config_counter
            self._config_ack = None
        arb, data = encode_config(ConfigFrame(self.node, ms, counter))
        with self._send_lock:
            self.network.bus.send(arb, data)
        deadline = time.monotonic() + wait_s
        with self._cond:
            while self._config_ack is None or self._config_ack.counter != counter:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    raise DriveTimeout(self.node, f"no DriveConfigAck within "
                                                  f"{wait_s * 1e3:.0f} ms (old firmware?)")
                self._cond.wait(remaining)
            accepted = self._config_ack.watchdog_ms
            self.watchdog_s = accepted / 1000.0 if accepted else None
        return self.watchdog_s

    def _note_state(self, state: DriveState) -> None:
        """Notice a firmware restart (called with the lock held): the node reports
        ``disabled`` after it had been enabled, and the host never disabled it. A node
        at power-on and one the host disabled are not restarts; the first frames after
        the host's enable may still read disabled (the command in flight), which is why
        the node must have been seen enabled first."""
        if state is not DriveState.DISABLED:
            self._node_enabled_seen = True
            return
        if self._node_enabled_seen and self._host_enabled:
            self.lost = "restarted (reports disabled while enabled)"
            self.health.restarts += 1
            self.health.last_error = f"node {self.lost}"
        self._node_enabled_seen = False

    @property
    def hung(self) -> bool:
        """True while the counter has been frozen for ``hung_after_frames`` or more: the
        node's firmware stopped sampling (its last frame is sent again and again)."""
        return self.health.stale_run >= self.settings.hung_after_frames

    def restore(self) -> str:
        """Put back what a restarted node lost; returns what was done (one line).

        The command watchdog the host had set is sent again (DriveConfig, acknowledged);
        the Kalman filter restarts, because the counter-based sample time does not
        span a hang or a restart (a frozen stretch counts no samples; a restart jumps
        the counter), so its rates would read the gap as one sample. The oil model
        keeps its state: its play operator puts the held force back into the friction
        band of the first new sample, the same band a restart would pick a value
        from, without forgetting which side of it the finger was on. The enable and
        a setpoint where the drive is are the caller's next command (a hold).
        """
        done = []
        with self._cond:
            self._restore_pending = False
        if self.watchdog_s is not None:
            accepted = self.set_watchdog(self.watchdog_s)
            done.append(f"watchdog {accepted} s restored")
        with self._cond:
            self._kalman.reset()
            self.lost = ""
        done.append("rate filter restarted")
        return ", ".join(done)

    def restore_when_back(self) -> None:
        """Ask for :meth:`restore` as soon as the node sends fresh frames again (it is
        hung or silent now). The reader thread then restarts the rate filter and sends
        the watchdog without waiting; :attr:`lost` clears when the node acknowledges."""
        with self._cond:
            self._restore_pending = True

    def _take_restore(self) -> tuple[int, bytes] | None:
        """On a fresh frame (called with the lock held): a pending restore's rate filter
        restart, and its DriveConfig to send once the lock is released (None: none)."""
        if not self._restore_pending:
            return None
        self._restore_pending = False
        self._kalman.reset()
        if self.watchdog_s is None:
            self.lost = ""
            return None
        self._config_counter = (self._config_counter + 1) % COUNTER_MODULO
        self._restore_counter = self._config_counter
        ms = math.ceil(self.watchdog_s * 1000.0)
        return encode_config(ConfigFrame(self.node, ms, self._config_counter))

    def _send_restore(self, frame: tuple[int, bytes]) -> None:
        with self._send_lock:
            self.network.bus.send(*frame)
