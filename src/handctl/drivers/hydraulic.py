"""HydraulicDrive: one TUM drive node on CAN (seeds/004 Fig. 6.6), host side.

Each drive node sends DriveStatus (rack odometer x_A, station pressure p, state,
motor direction, rolling counter) and takes DriveCommand (rack velocity); the
layout is the DBC in ``protocols/hydraulic`` (decoded with cantools there).

* :class:`DriveNetwork` owns the bus's single reader (python-can allows one
  active Notifier per bus, reference note §4) and hands each decoded frame to
  the drive of its node.
* :class:`HydraulicDrive` checks every status frame's rolling counter: the same
  counter again is a **stale** frame (the node re-sent old data) and is not fed
  to the estimators; a jump of k counts means k - 1 **dropped** frames. Sample
  time is counter-based (``counts × sample_period_s``): the node samples at its
  own fixed rate, so bus jitter and a simulator running faster than real time
  do not distort the rates. Each fresh sample goes through the drive's Kalman
  filter (x_A, p and their rates) and its oil-model estimator (eq. 6.4 with the
  stiction play, characteristics 1-4) giving x_F and F_K; the pressure fed to
  the oil model is corrected for the hose loss, p − h·ẋ_A (h fitted by the
  calibration, see :mod:`handctl.calibration.oil_fit`).
* A node's firmware that **hangs** (its counter frozen for ``hung_after_frames``:
  :attr:`HydraulicDrive.hung`) or **restarts** (it reports ``disabled`` while the
  host had it enabled) is told apart from a glitch: :attr:`HydraulicDrive.lost`
  says why the node may have lost what the host set (a hung firmware comes back
  through a restart, whose ``disabled`` a command already in flight may hide), kept
  until :meth:`HydraulicDrive.restore` puts back the watchdog. The actuator
  adapter reports both as recoverable hardware faults, which the supervisor's
  recovery clears.
* Typed errors: :class:`DriveTimeout` (no fresh sample in time),
  :class:`StaleDataError` (only repeated counters), :class:`DriveValueError`
  (x_A or p outside the sensor's plausible range), and the transport's
  :class:`~handctl.transports.can_bus.BusOffError`.
"""

from __future__ import annotations

import contextlib
import math
import queue
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import NoReturn

from handctl.drivers.hydraulic_config import COUNTER_MODULO, DriveConfigPart
from handctl.drivers.hydraulic_network import DriveNetwork
from handctl.drivers.hydraulic_types import (
    CommandGuard,
    DriveError,
    DriveHealth,
    DriveReading,
    DriveSettings,
    DriveTimeout,
    DriveValueError,
    StaleDataError,
)
from handctl.drivers.kalman import DriveKalmanFilter, KalmanTuning
from handctl.errors import LimitError
from handctl.transports.can_bus import BusOffError, CanSendError
from protocols.hydraulic.frames import (
    CommandFrame,
    ConfigAckFrame,
    DriveMode,
    FrameError,
    ReferenceFrame,
    StatusFrame,
    encode_command,
)

__all__ = ["CommandGuard", "DriveError", "DriveHealth", "DriveNetwork", "DriveReading",
           "DriveSettings", "DriveTimeout", "DriveValueError", "HydraulicDrive",
           "StaleDataError"]
from protocols.hydraulic.oil_model import (
    Characteristic,
    OilCoefficients,
    OilEstimate,
    OilModelEstimator,
)


class HydraulicDrive(DriveConfigPart):
    """Host driver of one drive node: estimates on receipt, commands with limits."""

    def __init__(self, network: DriveNetwork, node: int, coefficients: OilCoefficients,
                 *, hose_bar_s_per_m: float = 0.0, settings: DriveSettings | None = None,
                 tuning: KalmanTuning | None = None, guard: CommandGuard | None = None) -> None:
        self.network = network
        self.node = node
        #: Limits every push is judged against (e.g. DriveLimits); None: velocity and
        #: feedback freshness only (the calibration limits on measured values itself).
        self.guard = guard
        self.settings = settings or DriveSettings()
        self.coefficients = coefficients
        self.hose_bar_s_per_m = hose_bar_s_per_m
        self.health = DriveHealth()
        self._kalman = DriveKalmanFilter(tuning)
        self._oil = OilModelEstimator(coefficients)
        #: x_A where the present stick began (None while the piston slides), m
        self._stick_x_a_m: float | None = None
        self._cond = threading.Condition()
        self._last_counter: int | None = None
        self._counts = 0
        self._latest: DriveReading | None = None
        self._latest_wall_s = 0.0
        self._seq = 0
        self._consumed_seq = 0
        self._reference_m: float | None = None
        self._references: OrderedDict[int, float] = OrderedDict()
        self._value_error: str | None = None
        self._cmd_counter = 0
        self._config_counter = 0
        self._config_ack: ConfigAckFrame | None = None
        self._send_lock = threading.Lock()  # laws and callers send from different threads
        #: the enable flag of the last command sent (False before any)
        self._host_enabled = False
        #: the node has reported a state other than disabled since it last was disabled
        self._node_enabled_seen = False
        #: why the node may have lost the host's settings ('' if not; see :meth:`restore`)
        self.lost = ""
        #: the command watchdog the node last acknowledged, s (None: off or never set)
        self.watchdog_s: float | None = None
        self.listeners: list[Callable[[DriveReading], None]] = []
        network.attach(self)

    # -- receive side (network reader thread) -------------------------------------------
    def on_reference(self, frame: ReferenceFrame) -> None:
        """Keep the latest external x_F reference (calibration only)."""
        with self._cond:
            self._reference_m = frame.x_f_m
            self._references[frame.counter] = frame.x_f_m
            self._references.move_to_end(frame.counter)
            while len(self._references) > 32:  # recent samples only: counters wrap at 256
                self._references.popitem(last=False)
            self._cond.notify_all()

    def reference(self, counter: int, timeout_s: float = 0.02) -> float | None:
        """The external x_F reference (m) sampled with status ``counter``, or None.

        The node sends ReferencePosition right after the status frame of the same
        sample (same counter); this waits briefly for it so the pair is aligned.
        """
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while counter not in self._references:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    return None
                self._cond.wait(remaining)
            return self._references[counter]

    def on_status(self, frame: StatusFrame) -> None:
        """Counter check, plausibility check, Kalman and oil-model update."""
        s = self.settings
        with self._cond:
            h = self.health
            if self._last_counter is not None:
                delta = (frame.counter - self._last_counter) % COUNTER_MODULO
                if delta == 0:
                    h.stale_frames += 1
                    h.stale_run += 1
                    if h.stale_run == s.hung_after_frames:
                        self.lost = (f"hung (rolling counter frozen at {frame.counter} for "
                                     f"{h.stale_run} frames)")
                    self._cond.notify_all()
                    return
                h.dropped_frames += delta - 1
            else:
                delta = 1
            h.stale_run = 0
            self._last_counter = frame.counter
            self._counts += delta
            lo_x, hi_x = s.x_a_range_m
            lo_p, hi_p = s.pressure_range_bar
            if not (lo_x <= frame.x_a_m <= hi_x and lo_p <= frame.pressure_bar <= hi_p):
                self._value_error = (f"x_A = {frame.x_a_m * 1e3:.4f} mm (allowed "
                                     f"{lo_x * 1e3:g}..{hi_x * 1e3:g}), p = "
                                     f"{frame.pressure_bar:.2f} bar (allowed {lo_p:g}..{hi_p:g})")
                h.bad_frames += 1
                self._cond.notify_all()
                return
            self._value_error = None
            self._note_state(frame.state)
            restore = self._take_restore()
            t_s = self._counts * s.sample_period_s
            if delta > 1:
                # A gap leaves the play operator's branch uncertain; the Kalman filter
                # bridges it by prediction (or restarts after a long gap).
                h.last_error = f"{delta - 1} frame(s) dropped before counter {frame.counter}"
            est = self._kalman.update(t_s, frame.x_a_m, frame.pressure_bar)
            # Finger-side pressure: the station reading minus the hose's laminar loss.
            p_finger = est.pressure_bar - self.hose_bar_s_per_m * est.x_a_rate_m_s
            oil = self._slide_check(self._oil.step(est.x_a_m, p_finger, frame.motor_direction),
                                    est.x_a_m, p_finger, frame.motor_direction)
            reading = DriveReading(
                node=self.node, t_s=t_s, counter=frame.counter, x_a_raw_m=frame.x_a_m,
                pressure_raw_bar=frame.pressure_bar, motor_direction=frame.motor_direction,
                state=frame.state, filtered=est, x_f_m=oil.x_f_m, f_k_n=oil.f_k_n,
                characteristic=int(oil.characteristic), x_f_reference_m=self._reference_m,
                t_host_s=time.monotonic())
            h.fresh_frames += 1
            self._latest = reading
            self._latest_wall_s = time.monotonic()
            self._seq += 1
            self._cond.notify_all()
        if restore is not None:
            self._send_restore(restore)
        for listener in self.listeners:
            listener(reading)

    def _slide_check(self, oil: OilEstimate, x_a_m: float, p_bar: float,
                     motor_direction: int) -> OilEstimate:
        """End a stick the oil volume contradicts (called with the lock held).

        While the piston sticks, the rack's oil can only compress: advancing the rack by
        ``2 F_R / (k1 − k2·k3/k4)`` (the stuck line's slope, ~0.035 mm here) raises the
        estimate across the whole friction band, and the play operator moves on to its
        moving branch. If the rack has driven twice that far in one direction and the
        estimate still sticks, the pressure did not rise: the piston slides (free motion
        after a retraction, whose held value stays above the sliding branch). The
        estimator is then restarted on the motor's branch. Without this, x_F stayed
        frozen while the piston moved 2 mm, the position law overshot, and the retraction
        that followed put 4-5 N transients into F_K (lock-step, docs/hand_sequences.md)."""
        if oil.characteristic not in (Characteristic.STUCK_AFTER_RISE,
                                      Characteristic.STUCK_AFTER_FALL) or motor_direction == 0:
            self._stick_x_a_m = None
            return oil
        if self._stick_x_a_m is None:
            self._stick_x_a_m = x_a_m
            return oil
        k = self._oil.coeffs
        slope = abs(k.k1_n_per_m - k.k2_n_per_bar * k.k3 / k.k4_m_per_bar) \
            if k.k4_m_per_bar != 0.0 else math.inf
        band_m = 2.0 * max(0.0, k.friction_n(p_bar)) / slope
        if (x_a_m - self._stick_x_a_m) * motor_direction < 2.0 * band_m:
            return oil
        self._stick_x_a_m = None
        self.health.slides_detected += 1
        self._oil.reset()
        return self._oil.step(x_a_m, p_bar, motor_direction)

    # -- host API ---------------------------------------------------------------------------
    @property
    def latest(self) -> DriveReading | None:
        """The newest fresh reading (no wait), or None before the first."""
        with self._cond:
            return self._latest

    @property
    def stale(self) -> bool:
        """True while the node repeats its counter."""
        return self.health.stale_run >= self.settings.stale_after_frames

    def read(self, timeout_s: float = 0.1) -> DriveReading:
        """Wait for a sample newer than the last one returned; typed errors on trouble.

        Returns the *newest* sample (a slow caller skips samples; every sample is
        still estimated, and :meth:`subscribe` delivers each one).
        """
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                self._check_locked()
                if self._seq > self._consumed_seq and self._latest is not None:
                    self._consumed_seq = self._seq
                    return self._latest
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    self.raise_no_sample(timeout_s)
                self._cond.wait(remaining)

    def _check_locked(self) -> None:
        self.network.check()
        if self._value_error is not None:
            raise DriveValueError(self.node, f"implausible status: {self._value_error}")

    def raise_no_sample(self, waited_s: float) -> NoReturn:
        """Raise the typed error explaining why no fresh sample came within ``waited_s``."""
        self._check_locked()
        if self.stale:
            raise StaleDataError(self.node, f"rolling counter frozen at {self._last_counter} "
                                            f"for {self.health.stale_run} frames")
        raise DriveTimeout(self.node, f"no fresh status frame within {waited_s * 1e3:.0f} ms "
                                      f"({self.health.fresh_frames} received so far)")

    def subscribe(self) -> queue.SimpleQueue[DriveReading]:
        """A queue that receives every fresh reading from now on (see :meth:`unsubscribe`)."""
        q: queue.SimpleQueue[DriveReading] = queue.SimpleQueue()
        self.listeners.append(q.put)
        return q

    def unsubscribe(self, q: queue.SimpleQueue[DriveReading]) -> None:
        """Stop feeding a queue made by :meth:`subscribe`."""
        with contextlib.suppress(ValueError):
            self.listeners.remove(q.put)

    def reset_estimator(self) -> None:
        """Restart the Kalman filter and oil model (e.g. after re-homing the rack)."""
        with self._cond:
            self._kalman.reset()
            self._oil.reset()

    def set_coefficients(self, coefficients: OilCoefficients,
                         hose_bar_s_per_m: float | None = None) -> None:
        """Swap in new oil-model coefficients (restarts the oil model)."""
        with self._cond:
            self.coefficients = coefficients
            if hose_bar_s_per_m is not None:
                self.hose_bar_s_per_m = hose_bar_s_per_m
            self._oil = OilModelEstimator(coefficients)
            self._stick_x_a_m = None

    def _send(self, mode: DriveMode, setpoint: float, enable: bool) -> None:
        with self._send_lock:
            if enable and not self._host_enabled:
                # a restart is a disabled report after the node was seen enabled *since
                # this enable*: a disable and an enable close together must not look like one
                self._node_enabled_seen = False
            self._host_enabled = enable
            self._cmd_counter = (self._cmd_counter + 1) % COUNTER_MODULO
            try:
                arb, data = encode_command(CommandFrame(self.node, mode, setpoint, enable,
                                                        self._cmd_counter))
            except FrameError as exc:
                raise LimitError(f"hydraulic drive node {self.node}: {exc}") from exc
            try:
                self.network.bus.send(arb, data)
            except BusOffError:
                raise
            except CanSendError as exc:
                # One transient failure (adapter buffer full on a loaded host) is retried;
                # a second one goes to the caller, and three in a row mean bus-off.
                self.health.send_retries += 1
                self.health.last_error = str(exc)
                self.network.bus.send(arb, data)

    def feedback_problem(self, now_s: float | None = None) -> str:
        """Why the newest reading cannot judge a limit now ('' when it is fresh).

        Fresh means: a reading exists, its counter still advances (not
        :attr:`stale`), the last frame was plausible and it arrived within
        ``max_feedback_age_s`` (host time) of ``now_s``.
        """
        now = time.monotonic() if now_s is None else now_s
        with self._cond:
            latest = self._latest
            if latest is None:
                return "no status sample yet"
            if self.stale:
                return (f"status frozen (rolling counter {self._last_counter} repeated "
                        f"{self.health.stale_run} times)")
            if self._value_error is not None:
                return f"last status implausible ({self._value_error})"
            age = now - latest.t_host_s
            if age > self.settings.max_feedback_age_s:
                return (f"newest status is {age * 1e3:.0f} ms old (limit "
                        f"{self.settings.max_feedback_age_s * 1e3:.0f} ms)")
            return ""

    def command_velocity(self, velocity_m_s: float) -> float:
        """Rack velocity command (m/s, + = pushing oil); returns the velocity sent.

        Refused with :class:`~handctl.errors.LimitError` before sending:

        * beyond ``±max_velocity_m_s`` (or NaN);
        * a push (v > 0: pressure, force and stroke all grow) while the
          feedback is stale, missing or implausible (:meth:`feedback_problem`):
          no limit can be judged;
        * a push while the newest reading sits at a limit of :attr:`guard`.

        A refused push is **replaced by the safe command** (motor stop, drive
        kept enabled): the node would otherwise go on executing the previous
        push until its watchdog fires. Retreating (v <= 0) is always allowed.
        Clamping is not done here; a control law that wants it clamps
        explicitly (``DriveLimits.clamp``) and reports it.
        """
        vmax = self.settings.max_velocity_m_s
        if not abs(velocity_m_s) <= vmax:  # also catches NaN
            raise LimitError(f"hydraulic drive node {self.node}: rack velocity "
                             f"{velocity_m_s:.4f} m/s outside ±{vmax:g} m/s; not sent",
                             device="hydraulic drive", unit=f"node {self.node}")
        if velocity_m_s > 0.0:
            why = self.feedback_problem()
            if why:
                why = f"feedback {why}: cannot judge the limits"
            elif self.guard is not None:
                latest = self.latest
                assert latest is not None  # feedback_problem checked it
                why = self.guard.refusal(latest, velocity_m_s)
            if why:
                self._refuse(velocity_m_s, why)
        self._send(DriveMode.VELOCITY, velocity_m_s, True)
        return velocity_m_s

    def _refuse(self, velocity_m_s: float, why: str) -> NoReturn:
        self.health.refused_commands += 1
        text = (f"hydraulic drive node {self.node}: push {velocity_m_s * 1e3:+.2f} mm/s "
                f"refused, {why}; motor stopped instead")
        self.health.last_error = text
        self._send(DriveMode.STOP, 0.0, True)
        raise LimitError(why, device="hydraulic drive", unit=f"node {self.node}",
                         message=text)

    def stop(self, *, disable: bool = False) -> None:
        """Stop the motor (mode stop), optionally disabling the drive."""
        self._send(DriveMode.STOP, 0.0, not disable)
