"""Host driver for a Pololu Maestro servo controller (and hobby servos on it).

Speaks the Maestro serial protocol (compact or Pololu framing, optional CRC-7;
protocols/servo_pwm/maestro.py) over :class:`handctl.transports.serial_port.SerialPort`.

What a user of a real Maestro must keep in mind, and this driver says so:

* **no position feedback exists.** :meth:`Maestro.get_position_us` is the
  pulse the Maestro is *outputting* (its speed/acceleration ramp), never the
  servo's shaft; a stalled or unpowered servo reports the same value;
* the Maestro clamps targets to its own channel limits, which cannot be read
  over serial (forum 6486); this driver refuses anything outside the servo's
  calibration with :class:`LimitError` *before* sending it;
* Get Moving State is buggy on the Micro Maestro 6 (can return 0 while
  moving, guide p. 58) and is 0 without speed/acceleration limits;
* Get Errors clears the register as it reads it.

Units: the driver is a pulse controller and works in µs (targets, the ramp
output) and the Maestro's own speed/acceleration units. A channel's
:class:`ServoCalibration` only bounds the pulses it accepts; joint angles
in SI units are the actuator adapter's job
(:class:`handctl.drivers.maestro_actuators.MaestroActuators`), degrees the
CLI's (``handctl servo --deg``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from handctl.drivers.maestro_calibration import MAESTRO_MAX_PULSE_US, ServoCalibration
from handctl.drivers.maestro_errors import (
    CalibrationMissing,
    MaestroChannelError,
    MaestroError,
    MaestroErrors,
    MaestroTimeout,
)
from handctl.drivers.maestro_profile import Framing, load_maestro_config
from handctl.errors import (
    LimitError,
)
from handctl.transports.serial_port import SerialPort
from handctl.transports.transaction import FixedReply, transact
from protocols.endpoint import Endpoint, EndpointError
from protocols.servo_pwm.maestro import (
    ACCELERATION_MAX,
    BAUD_DETECT_BYTE,
    DEFAULT_DEVICE_NUMBER,
    REPLY_LENGTH,
    SPEED_MAX,
    Command,
    ErrorsReply,
    GetErrors,
    GetMovingState,
    GetPosition,
    GoHome,
    MovingStateReply,
    PositionReply,
    Reply,
    ReplyKind,
    SetAcceleration,
    SetMultipleTargets,
    SetSpeed,
    SetTarget,
    encode,
    qus_to_us,
    us_to_qus,
)
from protocols.servo_pwm.maestro_parser import ReplyParser, UnexpectedBytes

#: Channels of the largest Maestro (Mini Maestro 24): 0-23.
MAX_CHANNELS = 24
__all__ = ["MAX_CHANNELS", "CalibrationMissing", "Maestro", "MaestroChannelError",
           "MaestroError", "MaestroErrors", "MaestroTimeout", "acceleration_units",
           "speed_units"]


def _endpoint_baud(port: str) -> int:
    """The endpoint's ``?baud=`` or the Maestro's factory 9600."""
    try:
        return Endpoint.parse(port).int_param("baud", 9600) or 9600
    except EndpointError:
        return 9600  # SerialPort reports the bad endpoint itself


def speed_units(us_per_s: float) -> int:
    """Maestro speed setting for a ramp rate in µs/s ((0.25 µs)/(10 ms) units; 100 µs/s = 4)."""
    return round(us_per_s / 25.0)


def acceleration_units(us_per_s2: float) -> int:
    """Maestro acceleration setting for µs/s² (one unit = 312.5 µs/s²)."""
    return round(us_per_s2 / 312.5)


class Maestro:
    """A Maestro on a serial port.

    ``calibration`` maps channel -> :class:`ServoCalibration`; a calibrated
    channel accepts only pulses inside the calibration's range. ``channels`` (6, 12, 18, 24)
    lets the driver refuse channels the board lacks; ``multi_target`` sends
    Set Multiple Targets (Mini Maestro only) instead of one Set Target per
    channel in a single write. ``detect_baud`` sends the 0xAA baud-detection
    byte on open (for a Maestro in "UART, detect baud rate" mode, once after
    its power-up).
    """

    def __init__(
        self,
        port: str,
        baud: int | None = None,
        device_number: int = DEFAULT_DEVICE_NUMBER,
        protocol: Framing = "pololu",
        crc: bool = False,
        calibration: Mapping[int, ServoCalibration] | None = None,
        *,
        channels: int | None = None,
        multi_target: bool = False,
        detect_baud: bool = False,
        timeout_s: float = 0.25,
    ) -> None:
        if protocol not in ("compact", "pololu"):
            raise ValueError(f"protocol must be 'compact' or 'pololu', got {protocol!r}")
        if not 0 <= device_number <= 127:
            raise ValueError(f"device number must be 0-127, got {device_number}")
        if channels is not None and channels not in (6, 12, 18, 24):
            raise ValueError(f"a Maestro has 6, 12, 18 or 24 channels, got {channels}")
        self.protocol: Framing = protocol
        self.device_number = device_number
        self.crc = crc
        self.channels = channels
        self.multi_target = multi_target
        self.timeout_s = timeout_s
        self.calibration: dict[int, ServoCalibration] = dict(calibration or {})
        for ch in self.calibration:
            self._check_channel(ch)
        # The endpoint's ?baud= is used when none is given; 9600 is the Maestro's default.
        # (On the USB command port the rate is irrelevant; on the TTL line it must match.)
        self._port = SerialPort(port, baud if baud is not None else _endpoint_baud(port))
        self._replies = ReplyParser()
        self._tx_done = 0.0
        if detect_baud:
            self._write(bytes((BAUD_DETECT_BYTE,)))

    @classmethod
    def from_profile(cls, path: str | Path, section: str | None = None, *,
                     port: str | None = None, **options: Any) -> Maestro:
        """Open the Maestro of a hand profile (TOML): its ``[bus.NAME]`` (``section``;
        default: the profile's only Maestro bus) and the calibrations of the joints on
        it (:mod:`handctl.drivers.maestro_profile`), validated strictly; ``port``
        overrides the bus's endpoint, ``options`` the rest.
        """
        cfg = load_maestro_config(path, section)
        kwargs: dict[str, Any] = {"channels": cfg.channels, "multi_target": cfg.multi_target,
                                  "timeout_s": cfg.timeout_s, **options}
        return cls(port or cfg.port, cfg.baud, cfg.device_number, cfg.protocol, cfg.crc,
                   cfg.calibrations, **kwargs)

    # -- lifecycle ------------------------------------------------------------------
    @property
    def port_name(self) -> str:
        """The serial port's name."""
        return self._port.port_name

    def close(self) -> None:
        """Close the port (servos keep their last targets)."""
        self._port.close()

    def __enter__(self) -> Maestro:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- checks ------------------------------------------------------------------------
    def _check_channel(self, channel: int) -> None:
        top = (self.channels or MAX_CHANNELS) - 1
        if isinstance(channel, bool) or not isinstance(channel, int) or not 0 <= channel <= top:
            board = (f"this {self.channels}-channel Maestro" if self.channels
                     else "any Maestro")
            raise LimitError(f"channel {channel!r} does not exist on {board} (0-{top})")

    def check_target_us(self, channel: int, pulse_us: float) -> None:
        """Raise :class:`LimitError` if ``set_target_us(channel, pulse_us)`` would be refused."""
        self._checked_pulse_qus(channel, pulse_us)

    def _checked_pulse_qus(self, channel: int, pulse_us: float) -> int:
        self._check_channel(channel)
        if pulse_us == 0:
            return 0  # pulses off: always allowed, it only lets the servo relax
        cal = self.calibration.get(channel)
        where = self._where(channel)
        if cal is not None:
            cal.check_pulse_us(pulse_us, where)
        elif not (math.isfinite(pulse_us) and 0 < pulse_us <= MAESTRO_MAX_PULSE_US):
            raise LimitError(f"{where}: pulse {pulse_us!r} µs is not a Maestro target "
                             f"(0 = off, or up to {MAESTRO_MAX_PULSE_US} µs)")
        return us_to_qus(pulse_us)

    def _where(self, channel: int) -> str:
        cal = self.calibration.get(channel)
        return f"channel {channel}" + (f" ({cal.name})" if cal is not None and cal.name else "")

    def calibration_for(self, channel: int) -> ServoCalibration:
        """The channel's calibration, or :class:`CalibrationMissing`."""
        self._check_channel(channel)
        try:
            return self.calibration[channel]
        except KeyError:
            raise CalibrationMissing(
                f"channel {channel} has no calibration: load one from the hand profile "
                "(the [joint.NAME] table on that channel)") from None

    # -- commands ----------------------------------------------------------------------
    def _send(self, *cmds: Command) -> None:
        self._write(b"".join(encode(c, self.protocol, self.device_number, self.crc)
                             for c in cmds))

    def _write(self, data: bytes) -> None:
        # Bytes leave at the baud rate: at 9600 bd a burst of commands takes milliseconds
        # on the wire, and a query's reply can only start once they (and it) have gone.
        now = time.monotonic()
        self._tx_done = max(now, self._tx_done) + len(data) * self._port.byte_time_s
        self._port.write(data)

    def set_target_us(self, channel: int, pulse_us: float) -> None:
        """Command ``pulse_us`` (0 = stop pulses); refused with LimitError outside calibration."""
        self._send(SetTarget(channel, self._checked_pulse_qus(channel, pulse_us)))

    def set_targets_us(self, first_channel: int, pulses_us: Sequence[float]) -> None:
        """Targets for consecutive channels from ``first_channel``, all checked first."""
        if not pulses_us:
            return
        targets = [self._checked_pulse_qus(first_channel + i, p) for i, p in enumerate(pulses_us)]
        if self.multi_target:
            self._send(SetMultipleTargets(first_channel, tuple(targets)))
        else:
            self._send(*(SetTarget(first_channel + i, t) for i, t in enumerate(targets)))

    def off(self, channel: int) -> None:
        """Stop the pulses on ``channel`` (most servos then stop holding)."""
        self.set_target_us(channel, 0)

    def set_speed(self, channel: int, units: int) -> None:
        """Speed limit in (0.25 µs)/(10 ms) (4 = 100 µs/s; 0 = unlimited; max 10000)."""
        self._check_channel(channel)
        if not isinstance(units, int) or not 0 <= units <= SPEED_MAX:
            raise LimitError(f"channel {channel}: speed {units!r} outside 0-{SPEED_MAX}")
        self._send(SetSpeed(channel, units))

    def set_acceleration(self, channel: int, units: int) -> None:
        """Acceleration limit in (0.25 µs)/(10 ms)/(80 ms) (1 = 312.5 µs/s²; 0 = unlimited)."""
        self._check_channel(channel)
        if not isinstance(units, int) or not 0 <= units <= ACCELERATION_MAX:
            raise LimitError(f"channel {channel}: acceleration {units!r} outside "
                             f"0-{ACCELERATION_MAX}")
        self._send(SetAcceleration(channel, units))

    def send_raw(self, data: bytes) -> None:
        """Write bytes as they are (diagnostics, Maestro script tools); nothing is checked."""
        self._write(data)

    def go_home(self) -> None:
        """All channels to their home setting (Off channels stop their pulses)."""
        self._send(GoHome())

    # -- queries ------------------------------------------------------------------------
    def _query(self, cmd: Command, kind: ReplyKind, what: str) -> Reply:
        # Replies carry no framing: discard anything stale so bytes are matched to this request.
        self._port.reset_input()
        self._replies.clear()
        self._replies.expect(kind)
        self._send(cmd)
        wire_s = REPLY_LENGTH[kind] * self._port.byte_time_s
        due = max(time.monotonic(), self._tx_done) + wire_s
        reply = FixedReply(REPLY_LENGTH[kind])
        # The one write/wait/feed loop of every serial driver (transports.transaction):
        # the request is already written (paced by _send), so only the reply is awaited.
        transact(self._port, None, reply, deadline=due + self.timeout_s, due=due)
        for event in self._replies.feed(reply.data):
            if not isinstance(event, UnexpectedBytes):
                return event
        self._replies.clear()
        raise MaestroTimeout(self.port_name, what, reply.data, self.timeout_s,
                             f"check the baud rate ({self._port.baud}), the device number "
                             f"({self.device_number}, Pololu protocol), CRC "
                             f"({'on' if self.crc else 'off'}) and the Maestro's serial mode")

    def get_position_us(self, channel: int) -> float:
        """The pulse width the Maestro is now outputting on ``channel``, µs.

        This is the commanded ramp (speed/acceleration limited), *not* the servo
        shaft: hobby servos report nothing. 0 = the channel is off.
        """
        self._check_channel(channel)
        try:
            reply = self._query(GetPosition(channel), PositionReply, f"Get Position ({channel})")
        except MaestroTimeout:
            self._diagnose_channel(channel)
            raise
        assert isinstance(reply, PositionReply)
        return qus_to_us(reply.position_qus)

    def _diagnose_channel(self, channel: int) -> None:
        """After a Get Position timeout: a live Maestro flagging a protocol error lacks the
        channel (raise :class:`MaestroChannelError`); otherwise return (the timeout stands).
        """
        if self.channels is not None:
            return  # the channel is known to exist: the timeout is the link's
        try:
            errors = self.get_errors()
        except MaestroTimeout:
            return  # nothing answers at all: baud, device number, CRC, mode...
        if "serial_protocol" in errors.names:
            raise MaestroChannelError(self.port_name, channel) from None

    def is_moving(self) -> bool:
        """True while a speed/acceleration-limited channel is still ramping (see module doc)."""
        reply = self._query(GetMovingState(), MovingStateReply, "Get Moving State")
        assert isinstance(reply, MovingStateReply)
        return reply.moving

    def get_errors(self) -> MaestroErrors:
        """Read and clear the error register."""
        reply = self._query(GetErrors(), ErrorsReply, "Get Errors")
        assert isinstance(reply, ErrorsReply)
        return MaestroErrors.from_bits(reply.bits)

    def wait_until_stopped(self, channels: Sequence[int], timeout_s: float,
                           poll_s: float = 0.02) -> bool:
        """Poll Get Position until the listed channels stop changing; False on timeout.

        Uses positions rather than Get Moving State, which the Micro Maestro
        can get wrong.
        """
        deadline = time.monotonic() + timeout_s
        last = [self.get_position_us(ch) for ch in channels]
        while time.monotonic() < deadline:
            time.sleep(poll_s)
            now = [self.get_position_us(ch) for ch in channels]
            if now == last:
                return True
            last = now
        return False
