"""``handctl servo``: hobby servos on a Pololu Maestro from the shell.

    handctl servo set       --port P CH VALUE [--deg] [--speed U] [--accel U] [--wait]
    handctl servo get       --port P CH [CH ...] [--json]
    handctl servo off       --port P CH [CH ...]
    handctl servo errors    --port P [--json]
    handctl servo sweep     --port P CH --from A --to B [--step S] [--dwell-s D] [--cycles N]
                            [--speed U] [--accel U] [--deg]
    handctl servo calibrate --port P CH --points 1000:-45,1500:0,2000:45 --out FILE
    handctl servo calibrate --port P CH --angles=-45,0,45 --out FILE     (interactive jog)

Common options: ``--baud`` (the endpoint's, else 9600), ``--device-number``
(12), ``--protocol pololu|compact``, ``--crc``, ``--channels 6|12|18|24`` (the
board's channel count: channels beyond it are refused before anything is
sent), ``--calibration FILE [--section KEY]``. Values are pulse widths in µs
unless ``--deg`` (needs a calibration). ``get`` prints the pulse the Maestro is
outputting: a hobby servo cannot report its shaft.

``calibrate --out`` edits only that channel's calibration: its ``[[servo]]``
table in a calibration file, or the calibration keys (``points``,
``min_pulse_us``, ``max_pulse_us``) of the joint on that channel in a hand
profile (``[joint.thumb]`` of ``configs/heidari.toml``), and validates the
result with the profile's loader before replacing the file atomically.

Exit status: 0 success, 1 a device error (no answer, the Maestro reports an
error), 2 a usage error (bad option, a value outside the calibration, a bad file).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from handctl import cli_support as cs
from handctl.cli_support import UsageError
from handctl.drivers.maestro import MAX_CHANNELS, Maestro, MaestroErrors
from handctl.drivers.maestro_calibration import CalibrationError, ServoCalibration, parse_points
from handctl.drivers.maestro_profile import file_calibrations, write_calibration
from handctl.errors import LimitError
from protocols.servo_pwm.maestro import ACCELERATION_MAX, SPEED_MAX

Ask = Callable[[str], str]
#: The Maestro's serial baud without an endpoint saying otherwise (the driver's default).
DEFAULT_BAUD = 9600
#: Time at each sweep step or calibration point, s (an hour at most: time.sleep refuses 1e308).
DWELL = cs.float_range(0, 3600, unit="s")
#: Steps a sweep may take (``--step 1e-9`` over 200 µs would be 2·10¹¹ targets).
MAX_SWEEP_STEPS = 10_000
NO_SHAFT = "hobby servos report no shaft position: this is the commanded output pulse"


# -- option types -----------------------------------------------------------------------
def channel_type(text: str) -> int:
    """A Maestro channel, 0-23 (the largest board, the Mini Maestro 24)."""
    try:
        value = int(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a channel number, got {text!r}") from None
    if not 0 <= value < MAX_CHANNELS:
        raise argparse.ArgumentTypeError(
            f"channel {value} does not exist on any Maestro (0-{MAX_CHANNELS - 1}; a Micro "
            "Maestro has 0-5)")
    return value


def points_type(text: str) -> list[tuple[float, float]]:
    """``PULSE_US:ANGLE_DEG,...`` with at least two finite points."""
    try:
        points = parse_points(text)
    except CalibrationError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if len(points) < 2 or any(v != v or abs(v) == float("inf") for p in points for v in p):
        raise argparse.ArgumentTypeError(f"need at least 2 finite PULSE_US:ANGLE_DEG points, "
                                         f"got {text!r}")
    return points


def out_file_type(text: str) -> Path:
    """A file we may write: its directory writable, and the file itself if it exists."""
    path = cs.output_file(text)
    if path.exists() and not os.access(path, os.W_OK):
        raise argparse.ArgumentTypeError(f"file {text!r} is read-only")
    return path


# -- parser -----------------------------------------------------------------------------
def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", type=cs.serial_port, required=True,
                   help="Maestro command port: /dev/ttyACM0 or serial:/dev/pts/N?baud=9600")
    p.add_argument("--baud", type=cs.positive_int, default=None,
                   help="baud rate (default: the endpoint's, else 9600)")
    p.add_argument("--device-number", type=cs.int_range(0, 127), default=12,
                   help="Pololu-protocol device number (default 12)")
    p.add_argument("--protocol", choices=("pololu", "compact"), default="pololu")
    p.add_argument("--crc", action="store_true", help="the Maestro has CRC enabled")
    p.add_argument("--channels", type=int, choices=(6, 12, 18, 24), default=None,
                   help="the board's channel count (6 = Micro Maestro); default: unknown")
    p.add_argument("--timeout-s", type=cs.float_range(0, 3600, include_low=False, unit="s"),
                   default=0.5, help="reply timeout, s (0.5)")
    p.add_argument("--calibration", type=cs.input_file, default=None,
                   help="calibration file ([[servo]] tables) or hand profile (its Maestro "
                        "joints' calibrations)")
    p.add_argument("--section", default=None,
                   help="dotted key of the [[servo]] tables of a calibration file (default: "
                        "the top level), or the Maestro bus of a hand profile (default: its "
                        "only one)")


def build_parser(prog: str) -> argparse.ArgumentParser:
    """The argument parser of ``handctl servo``."""
    parser = cs.ArgumentParser(
        prog=prog, description="Hobby servos on a Pololu Maestro: set, get, off, errors, sweep, "
        "calibrate. Values are pulse widths in µs unless --deg (needs --calibration).")
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True,
                                parser_class=cs.ArgumentParser)
    speed = cs.int_range(0, SPEED_MAX)
    accel = cs.int_range(0, ACCELERATION_MAX)
    p = sub.add_parser("set", help="set a target (µs, or degrees with --deg)")
    _common(p)
    p.add_argument("channel", type=channel_type)
    p.add_argument("value", type=cs.finite_float,
                   help="pulse width µs (0 = off), or angle with --deg")
    p.add_argument("--deg", action="store_true", help="VALUE is a calibrated angle, degrees")
    p.add_argument("--speed", type=speed, default=None, help="speed limit, (0.25 µs)/(10 ms)")
    p.add_argument("--accel", type=accel, default=None,
                   help="acceleration limit, (0.25 µs)/(10 ms)/(80 ms)")
    p.add_argument("--wait", action="store_true", help="wait until the output stops ramping")
    p.add_argument("--wait-timeout-s", type=cs.float_range(0, 86400, include_low=False, unit="s"),
                   default=30.0, help="--wait: give up after this long, s (30)")
    p = sub.add_parser("get", help="print the output pulse of channels (not the shaft)")
    _common(p)
    p.add_argument("channels_read", metavar="channel", type=channel_type, nargs="+")
    cs.add_json_flag(p)
    p = sub.add_parser("off", help="stop the pulses on channels (servos relax)")
    _common(p)
    p.add_argument("channels_read", metavar="channel", type=channel_type, nargs="+")
    p = sub.add_parser("errors", help="read and clear the error register")
    _common(p)
    cs.add_json_flag(p)
    p = sub.add_parser("sweep", help="step a channel between two values")
    _common(p)
    p.add_argument("channel", type=channel_type)
    p.add_argument("--from", dest="start", type=cs.finite_float, required=True)
    p.add_argument("--to", dest="stop", type=cs.finite_float, required=True)
    p.add_argument("--step", type=cs.positive_float, default=50.0,
                   help="step, µs (or ° with --deg)")
    p.add_argument("--dwell-s", type=DWELL, default=0.5, help="time at each step, s")
    p.add_argument("--cycles", type=cs.positive_int, default=1, help="there-and-back cycles")
    p.add_argument("--deg", action="store_true", help="values are calibrated angles")
    p.add_argument("--speed", type=speed, default=None, help="speed limit during the sweep")
    p.add_argument("--accel", type=accel, default=None,
                   help="acceleration limit during the sweep")
    p = sub.add_parser("calibrate", help="record pulse widths for known angles")
    _common(p)
    p.add_argument("channel", type=channel_type)
    how = p.add_mutually_exclusive_group(required=True)
    how.add_argument("--points", type=points_type,
                     help="measured PULSE_US:ANGLE_DEG pairs, comma-separated")
    how.add_argument("--angles", type=cs.float_list,
                     help="angles to find interactively by jogging, degrees "
                          "(write --angles=-45,0,45 when the first is negative)")
    p.add_argument("--out", type=out_file_type, required=True,
                   help="calibration file or hand profile to update (that channel only)")
    p.add_argument("--name", default="", help="servo name for the table")
    p.add_argument("--min-us", type=cs.positive_float, default=None,
                   help="pulse limit (default: points)")
    p.add_argument("--max-us", type=cs.positive_float, default=None,
                   help="pulse limit (default: points)")
    p.add_argument("--dwell-s", type=DWELL, default=0.5,
                   help="--points: time at each point so it can be checked, s")
    p.add_argument("--start-us", type=cs.positive_float, default=1500.0,
                   help="--angles: first pulse, µs")
    return parser


# -- running ----------------------------------------------------------------------------
def _open(args: argparse.Namespace) -> Maestro:
    calibration = None
    if args.calibration is not None:
        calibration = file_calibrations(args.calibration, args.section)
    # a --baud that contradicts the endpoint's ?baud= is the user's to fix: exit 2
    baud = cs.endpoint_setting(args.port, "baud", args.baud, DEFAULT_BAUD, "--baud")
    return Maestro(args.port, baud, args.device_number, args.protocol, args.crc,
                   calibration, channels=args.channels, timeout_s=args.timeout_s)


def main(argv: Sequence[str], prog: str = "handctl servo", ask: Ask = input) -> int:
    """Run ``handctl servo``; ``ask`` reads the interactive answers (tests pass their own)."""
    args = build_parser(prog).parse_args(list(argv))

    def body() -> int:
        if args.action == "sweep" and abs(args.stop - args.start) / args.step > MAX_SWEEP_STEPS:
            raise UsageError(f"argument --step: {args.step:g} from {args.start:g} to "
                             f"{args.stop:g} is {abs(args.stop - args.start) / args.step:.3g} "
                             f"steps; at most {MAX_SWEEP_STEPS}")
        try:
            with _open(args) as maestro:
                return ACTIONS[args.action](maestro, args, ask)
        except (LimitError, CalibrationError) as exc:
            # the user's value lies outside a limit: nothing was sent
            raise UsageError(str(exc)) from None
        except EOFError:
            raise UsageError("no answer (end of input); nothing was written") from None

    return cs.run(prog, body)


def _pulse_for(maestro: Maestro, channel: int, value: float, deg: bool) -> float:
    """The pulse to command: ``value`` µs, or a calibrated angle (degrees) converted."""
    if not deg:
        maestro.check_target_us(channel, value)
        return value
    cal = maestro.calibration.get(channel)
    if cal is None:
        raise UsageError(f"channel {channel} has no calibration: --deg needs --calibration "
                         "FILE with a [[servo]] table (or a hand profile's joint) for it")
    return cal.angle_to_pulse_us(value, f"channel {channel}" + (f" ({cal.name})"
                                                              if cal.name else ""))


def _after_command(maestro: Maestro, channel: int, what: str) -> int:
    """Read the error register after a command; explain a refused channel."""
    errors = maestro.get_errors()
    if not errors:
        return 0
    if "serial_protocol" in errors.names and maestro.channels is None:
        print(f"Maestro errors {errors}: after {what} on channel {channel}; a Maestro flags "
              "this for a channel it does not have (a Micro Maestro has 0-5: give "
              "--channels). The error sent the channels home.", file=sys.stderr)
    else:
        print(f"Maestro errors {errors}", file=sys.stderr)
    return 1


def _set(maestro: Maestro, args: argparse.Namespace, ask: Ask) -> int:
    pulse = _pulse_for(maestro, args.channel, args.value, args.deg)  # checked before sending
    if args.speed is not None:
        maestro.set_speed(args.channel, args.speed)
    if args.accel is not None:
        maestro.set_acceleration(args.channel, args.accel)
    maestro.set_target_us(args.channel, pulse)
    status = _after_command(maestro, args.channel, "Set Target")
    if status:
        return status
    if args.wait and not maestro.wait_until_stopped([args.channel], args.wait_timeout_s):
        print(f"channel {args.channel} still ramping after {args.wait_timeout_s:g} s",
              file=sys.stderr)
        return 1
    print(_position_text(_position(maestro, args.channel)))
    return 0


def _position(maestro: Maestro, channel: int) -> dict[str, Any]:
    pulse_us = maestro.get_position_us(channel)
    cal = maestro.calibration.get(channel)
    angle = None if cal is None or pulse_us == 0 else cal.pulse_to_angle_deg(pulse_us)
    return {"channel": channel, "off": pulse_us == 0, "output_pulse_us": pulse_us,
            "angle_deg_by_calibration": angle, "name": cal.name if cal else None}


def _position_text(pos: dict[str, Any]) -> str:
    if pos["off"]:
        return f"channel {pos['channel']}: off (no pulses)"
    text = f"channel {pos['channel']}: {pos['output_pulse_us']:.2f} µs output pulse"
    if pos["angle_deg_by_calibration"] is not None:
        text += f" = {pos['angle_deg_by_calibration']:.2f}° by calibration"
    return text + " (commanded; hobby servos report no shaft position)"


def _errors_json(errors: MaestroErrors) -> dict[str, Any]:
    return {"bits": errors.bits, "names": errors.names, "messages": errors.messages}


def _get(maestro: Maestro, args: argparse.Namespace, ask: Ask) -> int:
    positions = [_position(maestro, ch) for ch in args.channels_read]
    moving = maestro.is_moving()
    errors = maestro.get_errors()
    if args.json:
        cs.print_json({"port": maestro.port_name, "channels": positions, "moving": moving,
                       "moving_note": "speed/acceleration-limited ramps only",
                       "errors": _errors_json(errors), "note": NO_SHAFT})
    else:
        for pos in positions:
            print(_position_text(pos))
        print(f"moving: {'yes' if moving else 'no'} (speed/acceleration-limited ramps only)")
        if errors:
            print(f"Maestro errors {errors}", file=sys.stderr)
    return 1 if errors else 0


def _off(maestro: Maestro, args: argparse.Namespace, ask: Ask) -> int:
    for channel in args.channels_read:
        maestro.off(channel)
    status = _after_command(maestro, args.channels_read[-1], "Set Target 0")
    if not status:
        print(f"pulses stopped on channel(s) {', '.join(map(str, args.channels_read))}")
    return status


def _errors(maestro: Maestro, args: argparse.Namespace, ask: Ask) -> int:
    errors = maestro.get_errors()
    if args.json:
        cs.print_json({"port": maestro.port_name, **_errors_json(errors)})
    else:
        print(f"error register {errors}" if errors else "error register 0x0000: no errors")
    return 1 if errors else 0


def _sweep(maestro: Maestro, args: argparse.Namespace, ask: Ask) -> int:
    span = args.stop - args.start
    count = int(abs(span) // args.step)
    direction = 1.0 if span >= 0 else -1.0
    values = [args.start + direction * i * args.step for i in range(count + 1)]
    if values[-1] != args.stop:
        values.append(args.stop)
    # Check every value before moving at all: a sweep never stops half-way on a limit.
    pulses = {v: _pulse_for(maestro, args.channel, v, args.deg) for v in values}
    path = (values + values[-2::-1]) * args.cycles
    if args.speed is not None:
        maestro.set_speed(args.channel, args.speed)
    if args.accel is not None:
        maestro.set_acceleration(args.channel, args.accel)
    unit = "°" if args.deg else " µs"
    for value in path:
        maestro.set_target_us(args.channel, pulses[value])
        print(f"channel {args.channel}: {value:.2f}{unit} -> output "
              f"{maestro.get_position_us(args.channel):.2f} µs", flush=True)
        time.sleep(args.dwell_s)
    return _after_command(maestro, args.channel, "the sweep")


def _calibrate(maestro: Maestro, args: argparse.Namespace, ask: Ask) -> int:
    if args.points:
        points = args.points
        for pulse_us, angle_deg in points:  # show each point so it can be checked by eye
            maestro.set_target_us(args.channel, pulse_us)
            print(f"channel {args.channel}: {pulse_us:.2f} µs  <->  {angle_deg:g}°", flush=True)
            time.sleep(args.dwell_s)
    else:
        points = _jog(maestro, args, ask)
    cal = ServoCalibration.from_points(points, min_pulse_us=args.min_us, max_pulse_us=args.max_us,
                                       name=args.name)
    # The Maestro must have taken the pulses (no error, an answer at all) before the file
    # records them: a calibration it never showed is not written.
    status = _after_command(maestro, args.channel, "calibration (nothing written)")
    if status:
        return status
    where = write_calibration(args.out, args.channel, cal, section=args.section,
                              header=_HEADER)
    print(f"wrote channel {args.channel} ({len(points)} points, {cal.min_angle_deg:.1f}° to "
          f"{cal.max_angle_deg:.1f}°, {cal.min_pulse_us:.0f}-{cal.max_pulse_us:.0f} µs) "
          f"to {where} of {args.out}")
    return 0


_HEADER = ("servo calibration written by handctl servo calibrate\n"
           "[pulse_us, angle_deg] points; limits in µs")


def _jog(maestro: Maestro, args: argparse.Namespace, ask: Ask) -> list[tuple[float, float]]:
    """For each angle, let the user jog the servo until it sits there; record the pulse."""
    pulse_us = args.start_us
    points: list[tuple[float, float]] = []
    last_ok: float | None = None
    print("for each angle: type a pulse in µs, +N / -N to jog by N µs, Enter to accept")
    for angle in args.angles:
        while True:
            try:
                maestro.set_target_us(args.channel, pulse_us)
                last_ok = pulse_us
            except LimitError as exc:
                if last_ok is None:
                    raise  # even the start pulse is outside the limits
                print(f"refused: {exc}")
                pulse_us = last_ok
                continue
            answer = ask(f"{angle:g}° — now {pulse_us:.2f} µs > ").strip()
            if not answer:
                points.append((pulse_us, angle))
                break
            try:
                value = float(answer)
            except ValueError:
                print(f"not a number: {answer!r}")
                continue
            if value != value or abs(value) == float("inf"):
                print(f"not a finite number: {answer!r}")
                continue
            pulse_us = pulse_us + value if answer[0] in "+-" else value
    return points


ACTIONS: dict[str, Callable[[Maestro, argparse.Namespace, Ask], int]] = {
    "set": _set, "get": _get, "off": _off, "errors": _errors, "sweep": _sweep,
    "calibrate": _calibrate,
}
