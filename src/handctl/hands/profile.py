"""The sections every hand profile shares (``configs/<hand>.toml``).

A profile is data, validated on load: an unknown key, a wrong type or an
inconsistent value is a :class:`~handctl.errors.ConfigError` naming the file,
the key, the value and what is allowed (:func:`decode_profile` adds the value
and the allowed keys or values to what msgspec reports). Every profile has:

* top level: ``name`` (the hand: ruth, srrs, heidari, tum), ``seed`` (the
  source paper), ``loop_rate_hz`` (the daemon's control rate),
  ``safe_state`` (``"hold"``: keep position, torque on; ``"torque_off"``:
  motors unpowered / pulses off / drives disabled), ``max_feedback_age_s``
  (older feedback is stale: the safe command);
* ``[bus.<name>]``: one table per bus, ``kind`` = ``dynamixel`` | ``maestro`` |
  ``can`` | ``modbus`` with the bus's ``endpoint`` (``protocols.endpoint``
  syntax) and settings. A simulator's READY line (``python -m firmware_sim hand``)
  prints an endpoint per bus name, which replaces the profile's;
* ``[joint.<name>]``: one table per joint with ``bus`` and the unit on it
  (``id`` of a servo, ``channel`` of a Maestro, ``node`` of a drive), its
  ``model``, limits with their units in the key names (``lower_deg``/
  ``upper_deg``, ``max_velocity_deg_s``, ``max_current_a``; ``lower_mm``/
  ``upper_mm``, ``max_force_n``, ``max_pressure_bar``) and the joint's
  calibration (a servo's zero and sign, a hobby servo's pulse/angle points, a
  drive's oil-model coefficients). The joint sections, one per kind of bus,
  are in :mod:`handctl.hands.profile_joints`.

Then each hand adds its mechanism and sequence sections (``[palm]``,
``[design]``, ``[gripper]`` ...), validated by its own module. The simulator
reads the same files itself (data is shared, code is not); ``docs/hands.md``
lists the keys it may rely on.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from typing import Any, Literal, TypeVar

import msgspec
import msgspec.inspect as mi

from handctl.config import decode
from handctl.errors import ConfigError
from protocols.endpoint import Endpoint, EndpointError

SafeStatePolicy = Literal["hold", "torque_off"]
T = TypeVar("T")


class DynamixelBusSection(msgspec.Struct, tag="dynamixel", tag_field="kind",
                          forbid_unknown_fields=True):
    """A half-duplex Dynamixel bus."""

    endpoint: str
    baud: int = 1_000_000
    protocol: Literal[1, 2] = 2
    #: Return Delay Time the servos are set to (and the timeouts assume), µs
    return_delay_us: float = 0.0
    #: USB adapter latency added to every timeout (FTDI latency timer set to 1 ms), ms
    host_latency_ms: float = 2.0
    retries: int = 1


class MaestroBusSection(msgspec.Struct, tag="maestro", tag_field="kind",
                        forbid_unknown_fields=True):
    """A Pololu Maestro's command port."""

    endpoint: str
    #: the TTL line's rate; irrelevant on the USB command port (None: the endpoint's or 9600)
    baud: int | None = None
    device_number: int = 12
    protocol: Literal["compact", "pololu"] = "pololu"
    crc: bool = False
    #: 6 = Micro Maestro; channels beyond the board's are refused before sending
    channels: Literal[6, 12, 18, 24] = 6
    #: Set Multiple Targets (Mini Maestros only)
    multi_target: bool = False
    #: the Maestro's serial timeout AS SET IN ITS CONTROL CENTER (0 = off), s: a
    #: declaration, no serial command reads or writes it (MaestroActuators.arm_watchdog)
    serial_timeout_s: float = 0.0
    #: reply timeout of a query, s
    timeout_s: float = 0.25


class CanBusSection(msgspec.Struct, tag="can", tag_field="kind", forbid_unknown_fields=True):
    """A CAN bus of hydraulic drive nodes."""

    endpoint: str
    bitrate_bps: int = 1_000_000
    #: status frame rate of each node, Hz (the bus-load sum is in protocols/hydraulic)
    rate_hz: float = 200.0


class ModbusBusSection(msgspec.Struct, tag="modbus", tag_field="kind",
                       forbid_unknown_fields=True):
    """A Modbus device (the load-cell transmitter)."""

    endpoint: str
    unit: int = 1
    timeout_s: float = 0.5
    word_order: Literal["big", "little"] = "big"


BusSection = DynamixelBusSection | MaestroBusSection | CanBusSection | ModbusBusSection
BUS_KINDS = {"dynamixel": DynamixelBusSection, "maestro": MaestroBusSection,
             "can": CanBusSection, "modbus": ModbusBusSection}
#: the Maestro's serial timeout setting: 16 bits of 10 ms (Maestro guide §4.e)
SERIAL_TIMEOUT_MAX_S = 0xFFFF * 0.01


class CommonProfile(msgspec.Struct, forbid_unknown_fields=False):
    """The shared top-level keys and ``[bus.*]`` tables (hand sections are the hand's)."""

    name: str
    bus: dict[str, BusSection]
    seed: str = ""
    loop_rate_hz: float = 200.0
    safe_state: SafeStatePolicy = "hold"
    max_feedback_age_s: float | None = None
    #: ``[supervisor]``: the hand's sequence parameters (RuthParams ...) and
    #: ``[supervisor.faults]`` (FaultParams), checked by the supervisor
    #: (``handctl.supervisor.params.profile_overrides``: unknown keys and bad values
    #: are refused by name)
    supervisor: dict[str, Any] = msgspec.field(default_factory=dict)


# -- decoding with the value and what is allowed ----------------------------------------
def decode_profile(path: str, data: Mapping[str, Any], schema: type[T]) -> T:
    """:func:`handctl.config.decode`, with the error completed for a user.

    msgspec says ``Expected `float`, got `str``` or ``unknown field `speed```;
    this adds the offending value and what is allowed there (the keys of the
    table, the values of a choice), and puts an unknown or missing key into
    the key path.
    """
    try:
        return decode(path, data, schema)
    except ConfigError as exc:
        raise _explained(path, data, schema, exc) from None


def decode_table(path: str, prefix: str, table: Any, schema: type[T]) -> T:
    """One table of a profile (``prefix`` = its key, ``bus.maestro``) decoded alone,
    errors keyed as in the whole file. A tagged section's tag may be in ``table``."""
    if isinstance(table, Mapping):
        config = getattr(schema, "__struct_config__", None)
        tag_field = getattr(config, "tag_field", None)
        if tag_field and table.get(tag_field) == config.tag:  # type: ignore[union-attr]
            table = {k: v for k, v in table.items() if k != tag_field}
    try:
        return decode_profile(path, table, schema)
    except ConfigError as exc:
        key = f"{prefix}.{exc.key}" if exc.key else prefix
        raise ConfigError(path, key, exc.why) from None


def _explained(path: str, data: Mapping[str, Any], schema: type[Any],
               exc: ConfigError) -> ConfigError:
    parts: list[str | int] = [int(i) if i else n for n, i in
                              re.findall(r"([^.\[\]]+)|\[(\d+)\]", exc.key)] if exc.key else []
    why = exc.why.strip()
    info = _type_at(schema, data, parts)
    match = re.match(r"Object (contains unknown|missing required) field `([^`]+)`", why)
    if match:
        key = f"{exc.key}.{match.group(2)}" if exc.key else match.group(2)
        allowed = _allowed(info, _value_at(data, parts))
        if match.group(1) == "contains unknown":
            return ConfigError(path, key, f"unknown key {match.group(2)!r}; allowed: {allowed}")
        return ConfigError(path, key, f"required key missing (this table takes: {allowed})")
    value = _value_at(data, parts)
    allowed = _allowed(info, value)
    text = f"{why} (value {value!r}"
    text += f"; allowed: {allowed})" if allowed else ")"
    return ConfigError(path, exc.key, text)


def _unwrap(info: Any, value: Any) -> Any:
    """The member of a union that ``value`` selects (by tag, or the non-None one)."""
    if isinstance(info, mi.UnionType):
        members = [t for t in info.types if not isinstance(t, mi.NoneType)]
        tagged = [t for t in members if isinstance(t, mi.StructType) and t.tag_field]
        if tagged and isinstance(value, Mapping):
            for t in tagged:
                if value.get(t.tag_field) == t.tag:
                    return t
            return info
        if len(members) == 1:
            return members[0]
    return info


def _type_at(schema: type[Any], data: Any, parts: list[str | int]) -> Any:
    info: Any = mi.type_info(schema)
    node = data
    for part in parts:
        info = _unwrap(info, node)
        if isinstance(part, int):
            if isinstance(info, mi.ListType | mi.VarTupleType):
                info = info.item_type
            elif isinstance(info, mi.TupleType) and part < len(info.item_types):
                info = info.item_types[part]
            else:
                return None
            node = node[part] if isinstance(node, list) and part < len(node) else None
            continue
        if isinstance(info, mi.StructType):
            fields = {f.encode_name: f for f in info.fields}
            if part not in fields:
                return None
            info = fields[part].type
        elif isinstance(info, mi.DictType):
            info = info.value_type
        else:
            return None
        node = node.get(part) if isinstance(node, Mapping) else None
    return _unwrap(info, node)


def _value_at(data: Any, parts: list[str | int]) -> Any:
    node = data
    for part in parts:
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                return None
        elif not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def _allowed(info: Any, value: Any) -> str:
    """What may stand where ``info`` is (keys of a table, values of a choice)."""
    if isinstance(info, mi.StructType):
        return ", ".join(f.encode_name for f in info.fields)
    if isinstance(info, mi.LiteralType):
        return " | ".join(repr(v) for v in info.values)
    if isinstance(info, mi.UnionType):
        tags = [t.tag for t in info.types if isinstance(t, mi.StructType) and t.tag]
        field = next((t.tag_field for t in info.types if isinstance(t, mi.StructType)
                      and t.tag_field), None)
        if tags:
            return f"{field} = " + " | ".join(repr(t) for t in tags)
        return " or ".join(_allowed(t, value) or type(t).__name__ for t in info.types)
    names: dict[type, str] = {mi.FloatType: "a number", mi.IntType: "an integer",
                              mi.StrType: "a string", mi.BoolType: "true or false",
                              mi.ListType: "an array", mi.DictType: "a table"}
    return names.get(type(info), "")


def refuse_old_layout(path: str, data: Mapping[str, Any], moved: Mapping[str, str]) -> None:
    """A key of an older profile layout gets an error saying where it went."""
    for key, where in moved.items():
        if key in data:
            raise ConfigError(path, key, f"this is the older profile layout: {where} "
                                         "(docs/hands.md shows the shape every profile has)")


# -- checks of the shared sections ---------------------------------------------------------
def finite(path: str, key: str, value: float, *, low: float | None = None,
           high: float | None = None, positive: bool = False) -> float:
    """``value`` if finite (and > 0, and inside low..high); else ConfigError naming it."""
    ok = math.isfinite(value) and (not positive or value > 0)
    ok = ok and (low is None or value >= low) and (high is None or value <= high)
    if not ok:
        rule = "a finite number" + (" > 0" if positive else "")
        if low is not None or high is not None:
            rule += f" in {'-inf' if low is None else f'{low:g}'}.." \
                    f"{'inf' if high is None else f'{high:g}'}"
        raise ConfigError(path, key, f"{value!r} must be {rule}")
    return value


def check_common(path: str, common: CommonProfile, expected_name: str) -> None:
    """Consistency checks of the shared sections; ConfigError names key, value and rule."""
    if common.name != expected_name:
        raise ConfigError(path, "name", f"is {common.name!r}; this loader reads "
                                        f"{expected_name!r}")
    if not (math.isfinite(common.loop_rate_hz) and 1.0 <= common.loop_rate_hz <= 2000.0):
        raise ConfigError(path, "loop_rate_hz", f"{common.loop_rate_hz!r} outside 1..2000 Hz")
    age = common.max_feedback_age_s
    if age is not None and not (math.isfinite(age) and 0.0 < age <= 1.0):
        raise ConfigError(path, "max_feedback_age_s", f"{age!r} outside (0, 1] s")
    if not common.bus:
        raise ConfigError(path, "bus", "a hand needs at least one [bus.NAME] table")
    for name, bus in common.bus.items():
        check_bus(path, name, bus)


def check_bus(path: str, name: str, bus: BusSection) -> None:
    """The checks of one ``[bus.NAME]`` table: endpoint syntax and scheme, settings in range."""
    key = f"bus.{name}"
    try:
        endpoint = Endpoint.parse(bus.endpoint)
    except EndpointError as exc:
        raise ConfigError(path, f"{key}.endpoint", exc.why) from None
    schemes = {DynamixelBusSection: ("serial",), MaestroBusSection: ("serial",),
               CanBusSection: ("slcan", "socketcan", "virtual"), ModbusBusSection: ("tcp", "rtu")}
    allowed = schemes[type(bus)]
    if endpoint.scheme not in allowed:
        raise ConfigError(path, f"{key}.endpoint", f"{bus.endpoint!r} is a {endpoint.scheme} "
                          f"endpoint; a {type(bus).__struct_config__.tag} bus takes "
                          f"{' | '.join(s + ':' for s in allowed)}")
    if isinstance(bus, DynamixelBusSection | MaestroBusSection) and bus.baud is not None \
            and bus.baud <= 0:
        raise ConfigError(path, f"{key}.baud", f"{bus.baud} must be > 0")
    if isinstance(bus, DynamixelBusSection):
        finite(path, f"{key}.return_delay_us", bus.return_delay_us, low=0.0, high=508.0)
        finite(path, f"{key}.host_latency_ms", bus.host_latency_ms, low=0.0, high=100.0)
        if bus.retries < 0:
            raise ConfigError(path, f"{key}.retries", f"{bus.retries} must be >= 0")
    elif isinstance(bus, MaestroBusSection):
        if not 0 <= bus.device_number <= 127:
            raise ConfigError(path, f"{key}.device_number", f"{bus.device_number} outside "
                                                            "0..127")
        t = bus.serial_timeout_s
        if not (math.isfinite(t) and 0 <= t <= SERIAL_TIMEOUT_MAX_S
                and abs(t * 100 - round(t * 100)) < 1e-6):
            raise ConfigError(path, f"{key}.serial_timeout_s", f"{t!r} must be 0 (off) to "
                              f"{SERIAL_TIMEOUT_MAX_S:g} s in 10 ms steps")
        if bus.multi_target and bus.channels == 6:
            raise ConfigError(path, f"{key}.multi_target", "true, but the Micro Maestro 6 has "
                                                           "no Set Multiple Targets command")
        finite(path, f"{key}.timeout_s", bus.timeout_s, positive=True, high=10.0)
    elif isinstance(bus, CanBusSection):
        finite(path, f"{key}.rate_hz", bus.rate_hz, positive=True, high=10_000.0)
        if not 10_000 <= bus.bitrate_bps <= 1_000_000:
            raise ConfigError(path, f"{key}.bitrate_bps", f"{bus.bitrate_bps} outside "
                                                          "10000..1000000 bit/s (CAN 2.0)")
    else:
        if not 0 <= bus.unit <= 247:
            raise ConfigError(path, f"{key}.unit", f"{bus.unit} outside 0..247 (Modbus)")
        finite(path, f"{key}.timeout_s", bus.timeout_s, positive=True, high=10.0)


def feedback_age_s(common: CommonProfile) -> float:
    """Oldest feedback the controller acts on: the profile's value, or three loop periods."""
    if common.max_feedback_age_s is not None:
        return common.max_feedback_age_s
    return 3.0 / common.loop_rate_hz


def bus_of_kind(path: str, common: CommonProfile, joint: str, bus: str,
                kind: type[msgspec.Struct]) -> BusSection:
    """The bus a joint names, checked to exist and to be of ``kind``."""
    section = common.bus.get(bus)
    if section is None:
        raise ConfigError(path, f"joint.{joint}.bus", f"{bus!r} is not a [bus.NAME] table; "
                                                      f"buses: {', '.join(common.bus)}")
    if not isinstance(section, kind):
        want = next(k for k, v in BUS_KINDS.items() if v is kind)
        raise ConfigError(path, f"joint.{joint}.bus", f"bus {bus!r} is not a {want} bus")
    return section


def check_joint_names(path: str, joints: Iterable[str], expected: tuple[str, ...],
                      hand: str) -> None:
    """The hand's joints are exactly ``expected`` (the names its supervisor uses)."""
    names = list(joints)
    for name in names:
        if name not in expected:
            raise ConfigError(path, f"joint.{name}", f"unknown joint {name!r}; the {hand} "
                              f"hand's joints are {', '.join(expected)}")
    missing = [n for n in expected if n not in names]
    if missing:
        raise ConfigError(path, f"joint.{missing[0]}", f"missing: the {hand} hand needs "
                          f"[joint.X] tables for {', '.join(expected)}")


__all__ = [
    "BUS_KINDS", "BusSection", "CanBusSection", "CommonProfile", "DynamixelBusSection",
    "MaestroBusSection", "ModbusBusSection", "SafeStatePolicy", "bus_of_kind", "check_bus",
    "check_common", "check_joint_names", "decode_profile", "decode_table", "feedback_age_s",
    "finite", "refuse_old_layout",
]
