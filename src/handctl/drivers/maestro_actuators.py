"""The actuator contract (:class:`handctl.actuator.Actuators`) over a Pololu Maestro.

One joint per calibrated channel: the joint is the **servo shaft angle in
rad**, mapped to a pulse width by the channel's :class:`ServoCalibration`.
What a Maestro can and cannot do, and what this adapter does about it:

* **No feedback** (``Joint.feedback = False``). Get Position is the pulse the
  Maestro outputs (its ramp), never the shaft; a stalled, dead or unpowered
  servo reports the same. :meth:`MaestroActuators.read` therefore returns NaN
  positions, velocities and efforts, always; the commanded ramp output is in
  ``Sample.extra`` (``ramp_output_rad``, ``ramp_output_us``), named as what it is.
  What ``read`` can report: a silent controller (``timeout``), the error
  register (``status``, read and cleared), and a channel without pulses
  although a target was commanded (``status``: the Maestro went home or was reset).
* **Commands** are ``Setpoint(position=rad, velocity=ramp speed rad/s)``: all
  checked first (:func:`check_setpoints`, then the conversions), then Set
  Speed for each joint given a velocity, then the targets. A velocity is the
  ramp speed of that move (Maestro units of 25 µs/s, exact on average over a
  move through a piecewise calibration); without one the channel keeps its
  speed. A channel with no position history (off since power-up or an error)
  jumps to its first target at the servo's own speed: the Maestro ignores
  speed limits there (guide p. 58).
* **hold()** stops every ramp where its output is (target := ramp output) and
  keeps the pulses; **safe_stop()** follows the policy: ``"hold"`` does the
  same, ``"torque_off"`` sends target 0 (no pulses: the servos stop holding;
  reference §1.3 notes some servos hold the last pulse anyway).
* **enable()** sends nothing: a hobby servo has no torque switch and no
  position to hold from; the first command starts its pulses.
* **arm_watchdog()**: the Maestro's serial timeout is a stored setting that
  no serial command reads or writes (guide §5.e lists none; the Control
  Center or UscCmd sets it over native USB). So over serial the timeout can
  be neither set nor checked. The profile *declares* what it was set to
  (``serial_timeout_s``); :meth:`arm_watchdog` returns that value when it is
  no longer than asked, refuses (LimitError) when it is longer, and returns
  None (no device-side deadman) when none is declared. Every valid command
  or query restarts the device's timer; when it fires, error bit 5 sends the
  channels home (Off: pulses stop), and the next :meth:`read` reports it.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import time
from collections.abc import Iterator, Mapping

import numpy as np

from handctl.actuator import Fault, FaultKind, Joint, Sample, Setpoint, check_setpoints
from handctl.drivers.maestro import Maestro
from handctl.drivers.maestro_calibration import ServoCalibration
from handctl.drivers.maestro_profile import SafeState, load_maestro_config
from handctl.errors import (
    CorruptDataError,
    DeviceError,
    DeviceStatusError,
    DeviceTimeout,
    HardwareFault,
    LimitError,
)
from protocols.servo_pwm.maestro import SPEED_MAX, speed_to_us_per_s

log = logging.getLogger(__name__)

_US_PER_SPEED_UNIT = speed_to_us_per_s(1)  # 25 µs/s


def maestro_joint(name: str, channel: int, cal: ServoCalibration, bus: str = "") -> Joint:
    """The contract's :class:`Joint` of a calibrated channel: the shaft angle (rad) over
    the calibrated range, no feedback, ramp speeds up to the Maestro's fastest."""
    return Joint(name, "rad", math.radians(cal.min_angle_deg), math.radians(cal.max_angle_deg),
                 feedback=False, bus=bus,
                 velocity_limit=SPEED_MAX * _US_PER_SPEED_UNIT / _steepest_us_per_rad(cal),
                 unit_name=f"channel {channel}")


class MaestroActuators:
    """Calibrated Maestro channels as joints (servo shaft angle, rad; no feedback)."""

    def __init__(self, maestro: Maestro, *, name: str = "maestro",
                 safe_state: SafeState = "hold", serial_timeout_s: float = 0.0) -> None:
        if safe_state not in ("hold", "torque_off"):
            raise ValueError(f"safe_state must be 'hold' or 'torque_off', got {safe_state!r}")
        if not maestro.calibration:
            raise ValueError("no calibrated channels: a joint needs a [[servo]] calibration")
        self.maestro = maestro
        self.name = name
        self.safe_state: SafeState = safe_state
        self.serial_timeout_s = serial_timeout_s
        self._channel: dict[str, int] = {}
        joints = []
        for ch, cal in sorted(maestro.calibration.items()):
            joint_name = cal.name or f"channel {ch}"
            if joint_name in self._channel:
                raise ValueError(f"two calibrated channels are named {joint_name!r}")
            self._channel[joint_name] = ch
            joints.append(maestro_joint(joint_name, ch, cal, maestro.port_name))
        self.joints: tuple[Joint, ...] = tuple(joints)
        self._by_name = {j.name: j for j in joints}
        #: last pulse commanded per channel, µs (0 = off; absent = unknown)
        self._commanded_us: dict[int, float] = {}

    @classmethod
    def from_profile(cls, path: str, section: str | None = None, *, port: str | None = None,
                     **maestro_options: object) -> MaestroActuators:
        """Open the Maestro bus of a hand profile and wrap it (safe state, declared timeout)."""
        cfg = load_maestro_config(path, section)
        maestro = Maestro.from_profile(path, section, port=port, **maestro_options)
        return cls(maestro, name=f"maestro {maestro.port_name}", safe_state=cfg.safe_state,
                   serial_timeout_s=cfg.serial_timeout_s)

    @property
    def device(self) -> str:
        """The device as a user knows it (for errors)."""
        return f"Maestro {self.maestro.port_name}"

    # -- the contract -------------------------------------------------------------------
    def verify(self) -> list[str]:
        """Check that the Maestro answers and has every joint's channel; problems found."""
        problems = []
        try:
            errors = self.maestro.get_errors()
        except DeviceError as exc:
            return [str(exc)]
        if errors:
            problems.append(f"{self.device}: error register {errors} (now cleared)")
        for joint, ch in self._channel.items():
            try:
                self.maestro.get_position_us(ch)
            except DeviceError as exc:
                problems.append(f"joint {joint}: {exc}")
        return problems

    def read(self, deadline: float) -> Sample:
        """NaN positions (no feedback exists), the ramp output in ``extra``, device faults."""
        names = [j.name for j in self.joints]
        ramp_us = np.full(len(names), np.nan)
        faults: list[Fault] = []
        for i, joint in enumerate(names):
            ch = self._channel[joint]
            try:
                with self._deadline(deadline):
                    ramp_us[i] = self.maestro.get_position_us(ch)
            except DeviceError as exc:
                faults.append(Fault(joint, _kind(exc), str(exc)))
                if isinstance(exc, DeviceTimeout):
                    break  # a silent controller: do not spend the deadline on the rest
        if not faults:
            try:
                with self._deadline(deadline):
                    errors = self.maestro.get_errors()  # reading clears the register
            except DeviceError as exc:
                faults.append(Fault(None, _kind(exc), str(exc)))
            else:
                if errors:
                    faults.append(Fault(None, "status", f"{self.device}: error register "
                                        f"{errors}; the error sent the channels home"))
        for joint, output in zip(names, ramp_us, strict=True):
            if output == 0 and self._commanded_us.get(self._channel[joint]):
                # Pulses off although we command some: the Maestro went home (an error
                # sent it there) or was reset. One of the few faults a host can see.
                faults.append(Fault(joint, "status", f"{self.device} channel "
                                    f"{self._channel[joint]}: no pulses although "
                                    f"{self._commanded_us[self._channel[joint]]:.2f} µs was "
                                    "commanded (the Maestro went home after an error, or "
                                    "was reset); the servo is not holding"))
        ramp_rad = np.array([self._pulse_to_rad(self._channel[j], u)
                             for j, u in zip(names, ramp_us, strict=True)])
        sample = Sample.empty(time.monotonic(), names, faults)
        sample.extra["ramp_output_us"] = ramp_us
        sample.extra["ramp_output_rad"] = ramp_rad
        return sample

    def enable(self) -> None:
        """Nothing to send: hobby servos have no torque enable (see the module doc)."""
        log.info("%s: enable() sends nothing; the first command starts the pulses", self.device)

    def command(self, setpoints: Mapping[str, Setpoint]) -> None:
        """Speeds, then targets; everything checked before the first byte is sent."""
        check_setpoints(self._by_name, setpoints, self.device)
        plan: list[tuple[int, float, int | None]] = []
        for joint, sp in setpoints.items():
            ch = self._channel[joint]
            cal = self.maestro.calibration[ch]
            if sp.position is None:
                raise LimitError(f"joint {joint} takes position setpoints (velocity is the "
                                 "ramp speed of a move); not sent", device=self.device,
                                 unit=joint)
            pulse = cal.angle_to_pulse_us(math.degrees(sp.position), f"joint {joint}")
            self.maestro.check_target_us(ch, pulse)
            units = None if sp.velocity is None else self._speed_units(joint, ch, pulse,
                                                                       sp.velocity)
            plan.append((ch, pulse, units))
        for ch, _, units in plan:
            if units is not None:
                self.maestro.set_speed(ch, units)
        for ch, pulse, _ in plan:
            if not self._commanded_us.get(ch):
                log.info("%s channel %d: first target without position history; the "
                         "Maestro ignores the ramp speed for it (guide p. 58)", self.device, ch)
            self.maestro.set_target_us(ch, pulse)
            self._commanded_us[ch] = pulse

    def hold(self) -> None:
        """Stop every ramp at its present output and keep the pulses (target := output)."""
        first: DeviceError | None = None
        for ch in self._channel.values():
            try:
                output = self.maestro.get_position_us(ch)
            except DeviceError as exc:
                first = first or exc  # unknown output: keep this channel's target
                continue
            if output:
                with contextlib.suppress(LimitError):  # outside the calibration: leave it
                    self.maestro.set_target_us(ch, output)
                    self._commanded_us[ch] = output
        if first is not None:
            raise first

    def safe_stop(self) -> None:
        """The configured safe state: ``hold`` (keep pulses) or ``torque_off`` (no pulses)."""
        if self.safe_state == "hold":
            self.hold()
            return
        # A write only: it works even on a controller that no longer answers.
        for ch in self._channel.values():
            self.maestro.off(ch)
            self._commanded_us[ch] = 0.0

    def recover(self, joint: str) -> str:
        """Read and clear the error register; the servos need nothing (they have no state)."""
        if joint not in self._channel:
            raise LimitError(f"unknown joint {joint!r}", device=self.device, unit=joint)
        errors = self.maestro.get_errors()
        if not errors:
            return f"{self.device}: no errors to clear; a hobby servo has nothing to reset"
        return (f"{self.device}: cleared error register {errors}; channels it sent home stay "
                "there until commanded")

    def arm_watchdog(self, timeout_s: float) -> float | None:
        """The Maestro's serial timeout, as declared by the profile (see the module doc)."""
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise LimitError(f"watchdog timeout must be > 0 s, got {timeout_s!r}",
                             device=self.device)
        declared = self.serial_timeout_s
        if not declared:
            log.warning("%s: no device-side watchdog: the Maestro's serial timeout is off "
                        "(serial_timeout_s = 0) and cannot be set over serial", self.device)
            return None
        if declared > timeout_s + 1e-9:
            raise LimitError(f"the Maestro's serial timeout is {declared:g} s (a Control Center "
                             f"setting, not changeable over serial), longer than the "
                             f"{timeout_s:g} s asked; set it there and in the profile",
                             device=self.device)
        return declared

    def close(self) -> None:
        """Close the port (servos keep their last pulses)."""
        self.maestro.close()

    # -- helpers ----------------------------------------------------------------------
    @contextlib.contextmanager
    def _deadline(self, deadline: float) -> Iterator[None]:
        """Shorten the driver's reply timeout so the query ends by ``deadline``."""
        saved = self.maestro.timeout_s
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise _Late(f"{self.device}: read deadline passed before this query",
                        device=self.device)
        self.maestro.timeout_s = min(saved, remaining)
        try:
            yield
        finally:
            self.maestro.timeout_s = saved

    def _pulse_to_rad(self, ch: int, pulse_us: float) -> float:
        if not (pulse_us > 0):  # NaN (not read) or 0 (off): no commanded angle
            return math.nan
        return math.radians(self.maestro.calibration[ch].pulse_to_angle_deg(pulse_us))

    def _speed_units(self, joint: str, ch: int, pulse: float, velocity: float) -> int:
        """Maestro speed for ``velocity`` rad/s over the move to ``pulse``; LimitError if none."""
        cal = self.maestro.calibration[ch]
        if velocity <= 0:
            raise LimitError(f"joint {joint}: ramp speed {velocity:g} rad/s must be > 0 (omit "
                             "it to keep the channel's speed); not sent", device=self.device,
                             unit=joint)
        start = self._commanded_us.get(ch)
        slope = _mean_us_per_rad(cal)
        if start and abs(pulse - start) > 1e-9:
            d_rad = math.radians(abs(cal.pulse_to_angle_deg(pulse)
                                     - cal.pulse_to_angle_deg(start)))
            slope = abs(pulse - start) / d_rad
        units = round(velocity * slope / _US_PER_SPEED_UNIT)
        if units < 1:
            raise LimitError(f"joint {joint}: ramp speed {velocity:g} rad/s is below the "
                             f"Maestro's slowest ramp ({_US_PER_SPEED_UNIT / slope:.3g} rad/s "
                             "here); not sent", device=self.device, unit=joint)
        return min(units, SPEED_MAX)


class _Late(DeviceTimeout):
    """The read's deadline passed before a query could start."""


def _kind(exc: DeviceError) -> FaultKind:
    kinds: tuple[tuple[type[DeviceError], FaultKind], ...] = (
        (DeviceTimeout, "timeout"), (CorruptDataError, "corrupt"),
        (HardwareFault, "hardware"), (DeviceStatusError, "status"), (LimitError, "limit"))
    return next((k for cls, k in kinds if isinstance(exc, cls)), "status")


def _segments(cal: ServoCalibration) -> Iterator[float]:
    """|Δpulse / Δangle| of each calibration segment, µs/rad."""
    for (p0, a0), (p1, a1) in itertools.pairwise(cal.points):
        yield abs(p1 - p0) / math.radians(abs(a1 - a0))


def _steepest_us_per_rad(cal: ServoCalibration) -> float:
    return max(_segments(cal))


def _mean_us_per_rad(cal: ServoCalibration) -> float:
    span = math.radians(cal.max_angle_deg - cal.min_angle_deg)
    return (cal.max_pulse_us - cal.min_pulse_us) / span


