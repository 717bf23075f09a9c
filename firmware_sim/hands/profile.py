"""What the simulated hand reads from a hand profile (``configs/<hand>.toml``), and nothing more.

The profile is data shared with handctl; the code is not (``firmware_sim``
never imports ``handctl``), so the file is read here with :mod:`tomllib`. A
profile is the *controller's belief* about its hand; the simulated hand is the
*real hand*, whose physics comes from the world's own data file
(``firmware_sim/world/<hand>.toml``). So only what says how the hand is wired
and set up is read here:

* top level: ``name`` (which hand), ``loop_rate_hz``, ``safe_state``;
* ``[bus.NAME]``: ``kind`` = ``dynamixel`` (``baud``, ``protocol``,
  ``return_delay_us``) | ``maestro`` (``baud``, ``device_number``, ``crc``,
  ``channels``, ``serial_timeout_s``) | ``can`` (``bitrate_bps``, ``rate_hz``) |
  ``modbus`` (``unit``); the bus's ``endpoint`` is the real hardware's and is
  replaced by the simulator's (READY line);
* ``[joint.NAME]``: ``bus``, the unit on it (``id`` of a servo, ``channel`` of a
  Maestro, ``node`` of a drive), ``model`` and, for servos, ``mode`` (the
  Operating Mode the hand was set up in).

Every other key belongs to handctl and is ignored here. A missing or mistyped
key is a :class:`ProfileError` naming the file, the key and what is allowed.

The older heidari and tum profiles (``[maestro]`` + ``[[maestro.servo]]``;
``[can]`` + ``[loadcell]`` + ``[drive.NAME]``) are read by :func:`_legacy`
into the same shape until they are converted (the only place that knows them).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocols.dynamixel.items import OperatingMode

BUS_KINDS = ("dynamixel", "maestro", "can", "modbus")
#: the unit key of a joint on each kind of bus
UNIT_KEYS = {"dynamixel": "id", "maestro": "channel", "can": "node"}
#: profile mode names -> Operating Mode (11)
DYNAMIXEL_MODES = {"position": OperatingMode.POSITION,
                   "current_position": OperatingMode.CURRENT_BASED_POSITION,
                   "current": OperatingMode.CURRENT, "velocity": OperatingMode.VELOCITY,
                   "extended_position": OperatingMode.EXTENDED_POSITION}


class ProfileError(ValueError):
    """A profile the simulator cannot build a hand from (names the file and the key)."""

    def __init__(self, path: str, key: str, why: str) -> None:
        self.path, self.key, self.why = path, key, why
        super().__init__(f"{path}: {key}: {why}" if key else f"{path}: {why}")


@dataclass(frozen=True)
class BusSpec:
    """One bus of the hand: its kind and the settings the devices are set up with."""

    name: str
    kind: str
    settings: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class JointSpec:
    """One joint: the bus it is on, its unit there (servo ID, channel, node), model, mode."""

    name: str
    bus: str
    unit: int
    model: str | None = None
    mode: str | None = None


@dataclass(frozen=True)
class HandProfile:
    """The wiring and set-up of a hand, as read from its profile."""

    path: str
    name: str
    loop_rate_hz: float
    safe_state: str
    buses: dict[str, BusSpec]
    joints: dict[str, JointSpec]

    def bus_of_kind(self, kind: str) -> BusSpec:
        """The one bus of ``kind`` (a hand module needs exactly one)."""
        found = [b for b in self.buses.values() if b.kind == kind]
        if len(found) != 1:
            raise ProfileError(self.path, "bus", f"this hand needs exactly one bus of kind "
                                                 f"{kind!r}; found {len(found)}")
        return found[0]

    def joints_on(self, bus: str) -> list[JointSpec]:
        """The joints on bus ``bus``, in profile order."""
        return [j for j in self.joints.values() if j.bus == bus]

    def joint(self, name: str) -> JointSpec:
        """Joint ``name``; a ProfileError names the joints there are."""
        try:
            return self.joints[name]
        except KeyError:
            raise ProfileError(self.path, f"joint.{name}", "missing; the simulated hand maps "
                                          f"it onto its world (joints: "
                                          f"{', '.join(self.joints) or 'none'})") from None


def read_profile(path: str | Path) -> HandProfile:
    """Read ``path`` (common shape, or the older heidari/tum shapes)."""
    where = str(path)
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ProfileError(where, "", f"cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:  # TOML is UTF-8: name the file, not the codec
        raise ProfileError(where, "", f"not UTF-8 text (byte {exc.object[exc.start]:#04x} at "
                                      f"offset {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(where, "", f"not valid TOML: {exc}") from None
    if "bus" not in data and ("maestro" in data or "drive" in data):
        data = _legacy(where, data)
    t = _Table(where, data, "")
    name = t.string("name")
    rate = t.number("loop_rate_hz", default=200.0, lo=1.0, hi=2000.0)
    safe = t.string("safe_state", default="hold", allowed=("hold", "torque_off"))
    buses = {}
    for bus_name, raw in t.tables("bus").items():
        b = _Table(where, raw, f"bus.{bus_name}.")
        kind = b.string("kind", allowed=BUS_KINDS)
        buses[bus_name] = BusSpec(bus_name, kind, _bus_settings(kind, b))
    if not buses:
        raise ProfileError(where, "bus", "a hand needs at least one [bus.NAME] table")
    joints = {}
    for joint_name, raw in t.tables("joint").items():
        j = _Table(where, raw, f"joint.{joint_name}.")
        bus = j.string("bus", allowed=tuple(buses))
        kind = buses[bus].kind
        if kind not in UNIT_KEYS:
            raise ProfileError(where, f"joint.{joint_name}.bus", f"{bus!r} is a {kind} bus; "
                                      "joints sit on dynamixel, maestro or can buses")
        unit = j.integer(UNIT_KEYS[kind], lo=0, hi=252)
        mode = (j.string("mode", default="position", allowed=tuple(DYNAMIXEL_MODES))
                if kind == "dynamixel" else None)
        joints[joint_name] = JointSpec(joint_name, bus, unit, j.optional_string("model"), mode)
    for bus_name in buses:
        units = [j.unit for j in joints.values() if j.bus == bus_name]
        if len(units) != len(set(units)):
            raise ProfileError(where, f"bus.{bus_name}", f"two joints share a unit: {units}")
    return HandProfile(where, name, rate, safe, buses, joints)


def _bus_settings(kind: str, b: _Table) -> dict[str, Any]:
    if kind == "dynamixel":
        return {"baud": b.integer("baud", default=1_000_000, lo=1),
                "protocol": b.integer("protocol", default=2, lo=1, hi=2),
                # absent: the servos keep their factory Return Delay Time
                "return_delay_us": (b.number("return_delay_us", lo=0.0, hi=508.0)
                                    if "return_delay_us" in b.data else None)}
    if kind == "maestro":
        return {"baud": b.integer("baud", default=9600, lo=1),
                "device_number": b.integer("device_number", default=12, lo=0, hi=127),
                "crc": b.boolean("crc", default=False),
                "channels": b.integer("channels", default=6, lo=6, hi=24),
                "serial_timeout_s": b.number("serial_timeout_s", default=0.0, lo=0.0, hi=655.0)}
    if kind == "can":
        return {"bitrate_bps": b.integer("bitrate_bps", default=1_000_000, lo=1),
                "rate_hz": b.number("rate_hz", default=200.0, lo=1.0, hi=5000.0)}
    return {"unit": b.integer("unit", default=1, lo=0, hi=247)}


class _Table:
    """Typed reads of one TOML table; every error names the file and the key."""

    def __init__(self, where: str, data: Any, prefix: str) -> None:
        if not isinstance(data, dict):
            raise ProfileError(where, prefix.rstrip("."), "must be a table")
        self.where, self.data, self.prefix = where, data, prefix

    def _fail(self, key: str, why: str) -> ProfileError:
        return ProfileError(self.where, self.prefix + key, why)

    def _get(self, key: str, default: Any) -> Any:
        if key in self.data:
            return self.data[key]
        if default is None:
            raise self._fail(key, "missing")
        return default

    def string(self, key: str, default: str | None = None,
               allowed: tuple[str, ...] | None = None) -> str:
        value = self._get(key, default)
        if not isinstance(value, str):
            raise self._fail(key, f"{value!r} must be a string")
        if allowed is not None and value not in allowed:
            raise self._fail(key, f"{value!r}; allowed: {', '.join(allowed)}")
        return value

    def optional_string(self, key: str) -> str | None:
        return self.string(key) if key in self.data else None

    def number(self, key: str, default: float | None = None, lo: float = -math.inf,
               hi: float = math.inf) -> float:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not (math.isfinite(value) and lo <= value <= hi):
            raise self._fail(key, f"{value!r} must be a number in [{lo:g}, {hi:g}]")
        return float(value)

    def integer(self, key: str, default: int | None = None, lo: int = -(2 ** 31),
                hi: int = 2 ** 31) -> int:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise self._fail(key, f"{value!r} must be an integer in [{lo}, {hi}]")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise self._fail(key, f"{value!r} must be true or false")
        return value

    def tables(self, key: str) -> dict[str, dict[str, Any]]:
        value = self.data.get(key, {})
        if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
            raise self._fail(key, "must be a set of [" + self.prefix + key + ".NAME] tables")
        return value


def _legacy(where: str, data: dict[str, Any]) -> dict[str, Any]:
    """The older heidari/tum profile shapes rewritten into the common one (names: ``maestro``;
    ``can`` and ``loadcell``). Delete once both profiles are converted."""
    if data.get("profile") == "heidari":
        m = data.get("maestro", {})
        bus = {"kind": "maestro", **{k: m[k] for k in ("baud", "device_number", "channels",
                                                       "serial_timeout_s") if k in m}}
        joints = {s["name"]: {"bus": "maestro", "channel": s["channel"], "model": "MG995"}
                  for s in m.get("servo", []) if isinstance(s, dict) and "name" in s}
        return {"name": "heidari", "loop_rate_hz": 50.0,
                "safe_state": m.get("safe_state", "torque_off"),
                "bus": {"maestro": bus}, "joint": joints}
    can = data.get("can", {})
    lc = data.get("loadcell", {})
    buses: dict[str, Any] = {"can": {"kind": "can", **{k: can[k] for k in ("bitrate_bps",
                                                                          "rate_hz") if k in can}}}
    if lc:
        buses["loadcell"] = {"kind": "modbus", "unit": lc.get("device_id", 1)}
    drives = data.get("drive", {})
    if not isinstance(drives, dict):
        raise ProfileError(where, "drive", "must be a set of [drive.NAME] tables")
    joints = {n: {"bus": "can", "node": d.get("node")} for n, d in drives.items()
              if isinstance(d, dict)}
    return {"name": data.get("name", "tum"), "loop_rate_hz": float(can.get("rate_hz", 200.0)),
            "safe_state": "hold", "bus": buses, "joint": joints}
