"""A Maestro as a hand profile describes it: its ``[bus.NAME]`` and the joints on it.

``configs/heidari.toml`` layout (the shapes are :mod:`handctl.hands.profile`'s)::

    safe_state = "torque_off"   # top level: what safe_stop() does ("hold" | "torque_off")

    [bus.maestro]
    kind = "maestro"
    endpoint = "serial:/dev/ttyACM0"   # the command port (a bare path is accepted too)
    baud = 9600                # the TTL line's rate; irrelevant on the USB command port
    device_number = 12         # Pololu protocol
    protocol = "pololu"        # or "compact"
    crc = false
    channels = 6               # 6 = Micro Maestro; channels beyond are refused before sending
    multi_target = false       # Set Multiple Targets (Mini Maestros only)
    serial_timeout_s = 0.0     # the Maestro's serial timeout AS SET IN THE CONTROL CENTER

    [joint.thumb]              # one table per servo: its channel and calibration
    bus = "maestro"
    channel = 0
    model = "MG995"
    points = [[1000.5, -45.0], [1500.0, 0.0], [1999.5, 45.0]]   # [pulse_us, shaft_deg]
    min_pulse_us = 992.0
    max_pulse_us = 2000.0

``serial_timeout_s`` is a *declaration*: the Maestro's serial timeout is a
stored setting that no serial command reads or writes (Maestro guide §5.e
lists none; it is set with the Maestro Control Center or UscCmd over native
USB), so the profile says what the device was configured to and the stack
believes it (see :meth:`handctl.drivers.maestro_actuators.MaestroActuators.arm_watchdog`).

:func:`save_joint_calibration` is what ``handctl servo calibrate --out
PROFILE`` does to a hand profile: it rewrites the calibration keys of the
joint on that channel, and nothing else.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import tomlkit
from tomlkit.toml_document import TOMLDocument

from handctl.config import load_toml
from handctl.drivers.maestro_calibration import (
    ServoCalibration,
    calibration_section,
    load_calibrations,
    save_calibration,
)
from handctl.errors import ConfigError
from handctl.fileio import edit_toml

Framing = Literal["compact", "pololu"]
SafeState = Literal["hold", "torque_off"]
#: Channel counts of the Micro (6) and Mini (12, 18, 24) Maestros.
CHANNEL_COUNTS = (6, 12, 18, 24)


@dataclass(frozen=True)
class MaestroConfig:
    """A validated Maestro bus of a hand profile with its joints' calibrations."""

    path: str
    #: the bus's name in the profile (``[bus.NAME]``)
    section: str
    port: str
    baud: int | None
    device_number: int
    protocol: Framing
    crc: bool
    channels: int
    multi_target: bool
    serial_timeout_s: float
    safe_state: SafeState
    #: channel -> calibration (named by its joint)
    calibrations: dict[int, ServoCalibration]
    #: joint name -> channel
    joints: dict[str, int]
    timeout_s: float = 0.25


def is_hand_profile(data: Mapping[str, Any]) -> bool:
    """Whether parsed TOML has the hand-profile shape (``[bus.*]`` and ``[joint.*]``)."""
    return isinstance(data.get("bus"), Mapping) and isinstance(data.get("joint"), Mapping)


def maestro_buses(data: Mapping[str, Any]) -> list[str]:
    """Names of the ``kind = "maestro"`` buses of parsed profile TOML."""
    buses = data.get("bus")
    if not isinstance(buses, Mapping):
        return []
    return [name for name, b in buses.items()
            if isinstance(b, Mapping) and b.get("kind") == "maestro"]


def _bus_name(path: str, data: Mapping[str, Any], bus: str | None) -> str:
    names = maestro_buses(data)
    if bus is not None:
        if bus not in names:
            raise ConfigError(path, f"bus.{bus}", f"no Maestro bus of that name; Maestro "
                              f"buses: {', '.join(names) or 'none'}")
        return bus
    if len(names) != 1:
        raise ConfigError(path, "bus", f"{len(names)} Maestro buses ({', '.join(names)}); "
                          "name the one you mean")
    return names[0]


def maestro_config(path: str | Path, data: dict[str, Any], bus: str | None = None
                   ) -> MaestroConfig:
    """Validate the Maestro bus ``bus`` (default: the profile's only one) and the joints
    on it; :class:`ConfigError` names the file, the key, the value and what is allowed."""
    from handctl.hands.profile import MaestroBusSection, check_bus, decode_table
    from handctl.hands.profile_joints import MaestroJointSection, maestro_calibration

    p = str(path)
    if not is_hand_profile(data):
        raise ConfigError(p, "bus", "not a hand profile ([bus.NAME] and [joint.NAME] tables)")
    name = _bus_name(p, data, bus)
    b = decode_table(p, f"bus.{name}", data["bus"][name], MaestroBusSection)
    check_bus(p, name, b)
    calibrations: dict[int, ServoCalibration] = {}
    joints: dict[str, int] = {}
    for joint, table in data["joint"].items():
        if not (isinstance(table, Mapping) and table.get("bus") == name):
            continue
        entry = decode_table(p, f"joint.{joint}", table, MaestroJointSection)
        if not 0 <= entry.channel < b.channels:
            raise ConfigError(p, f"joint.{joint}.channel", f"{entry.channel} is not a channel "
                              f"of the {b.channels}-channel Maestro (0..{b.channels - 1})")
        if entry.channel in calibrations:
            raise ConfigError(p, f"joint.{joint}.channel", f"channel {entry.channel} is "
                              f"already joint {calibrations[entry.channel].name!r}")
        calibrations[entry.channel] = maestro_calibration(p, joint, entry)
        joints[joint] = entry.channel
    safe = data.get("safe_state", "hold")
    if safe not in ("hold", "torque_off"):
        raise ConfigError(p, "safe_state", f"{safe!r}; allowed: 'hold' | 'torque_off'")
    return MaestroConfig(p, name, b.endpoint, b.baud, b.device_number, b.protocol, b.crc,
                         b.channels, b.multi_target, b.serial_timeout_s, safe, calibrations,
                         joints, b.timeout_s)


def load_maestro_config(path: str | Path, bus: str | None = None) -> MaestroConfig:
    """Read a hand profile and validate its Maestro bus ``bus`` (default: the only one)."""
    return maestro_config(path, load_toml(path), bus)


def joint_on_channel(path: str | Path, data: Mapping[str, Any], channel: int,
                     bus: str | None = None) -> str:
    """The joint on ``channel`` of the Maestro bus ``bus`` (default: the only one)."""
    name = _bus_name(str(path), data, bus)
    joints = data.get("joint", {})
    found = [j for j, t in joints.items()
             if isinstance(t, Mapping) and t.get("bus") == name and t.get("channel") == channel]
    if not found:
        used = sorted(str(t.get("channel")) for t in joints.values()
                      if isinstance(t, Mapping) and t.get("bus") == name)
        raise ConfigError(str(path), "joint", f"no joint on channel {channel} of Maestro bus "
                          f"{name!r} (its joints use channels {used}); add the joint's "
                          "[joint.NAME] table (bus, channel, model) first")
    return str(found[0])


def save_joint_calibration(path: str | Path, channel: int, cal: ServoCalibration, *,
                           bus: str | None = None,
                           check: Callable[[str], Any] | None = None) -> str:
    """Write ``cal`` into the ``[joint.*]`` table on ``channel`` of the Maestro bus of the
    hand profile at ``path``; returns the joint's name.

    Only ``points``, ``min_pulse_us`` and ``max_pulse_us`` of that table change
    (:func:`handctl.fileio.edit_toml`: every other key, table and comment keeps
    its bytes); the new text is validated (this bus and its joints, then
    ``check``, e.g. the whole hand profile's loader) before it atomically
    replaces the file. A channel no joint uses is refused: a hand's joints
    are fixed by its profile, add the joint's table first.
    """
    p = Path(path)
    data = load_toml(p)
    name = _bus_name(str(p), data, bus)
    joint = joint_on_channel(p, data, channel, name)

    def change(doc: TOMLDocument) -> None:
        table = doc["joint"][joint]
        points = tomlkit.array()
        for pulse, angle in cal.points:
            points.append([round(pulse, 2), round(angle, 3)])
        table["points"] = points
        table["min_pulse_us"] = round(cal.min_pulse_us, 2)
        table["max_pulse_us"] = round(cal.max_pulse_us, 2)

    def validate(text: str) -> None:
        try:
            new = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:  # a bug here, never the user's file
            raise ConfigError(str(p), f"joint.{joint}", f"edit produced invalid TOML: "
                                                         f"{exc}") from None
        maestro_config(p, new, name)
        if check is not None:
            check(text)

    edit_toml(p, change, check=validate)
    return joint


def file_calibrations(path: str | Path, section: str | None = None
                      ) -> dict[int, ServoCalibration]:
    """The calibrations in a file: a calibration file's ``[[servo]]`` tables at ``section``
    (default: the top level), or a hand profile's Maestro joints (``section`` = the bus)."""
    data = load_toml(path)
    if is_hand_profile(data):
        return maestro_config(path, data, section).calibrations
    return load_calibrations(path, calibration_section(data) if section is None else section)


def write_calibration(path: Path, channel: int, cal: ServoCalibration, *,
                      section: str | None = None, header: str = "") -> str:
    """Write ``cal`` for ``channel`` into a hand profile's joint (validated by the hand's own
    loader; ``cal.name``, if given, must be that joint's) or a calibration file's
    ``[[servo]]`` table (created with ``header``); returns where, e.g. ``[joint.thumb]``."""
    if path.exists() and is_hand_profile(data := load_toml(path)):
        from handctl.hands.base import check_profile_text

        joint = joint_on_channel(path, data, channel, section)
        if cal.name and cal.name != joint:
            raise ConfigError(str(path), f"joint.{joint}", f"channel {channel} is joint {joint} "
                              f"(a hand profile names its joints), not {cal.name!r}; nothing "
                              "written")
        save_joint_calibration(path, channel, cal, bus=section,
                               check=lambda text: check_profile_text(path, text))
        return f"[joint.{joint}]"
    where = save_calibration(path, channel, cal, section=section, header=header)
    return f"[[{where}.servo]]" if where else "[[servo]]"
