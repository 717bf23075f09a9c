"""Dynamixel control tables, loaded from the data files in ``tables/``.

``tables/models.toml`` lists each model (number, name, protocol, physical
facts) and names its CSV control table. Each CSV row is one item of the
e-manual control table: address, size, access, EEPROM/RAM area, default,
range and unit. Conversions between raw register values and SI units (rad,
rad/s, rad/s^2, A, V, degC, s, percent) are ``si = (raw - zero) * scale``;
signed items are two's complement; Protocol 1.0 speed/load/torque items are
sign-magnitude with a direction bit (set = clockwise = negative).
"""

from __future__ import annotations

import csv
import difflib
import io
import re
import tomllib
from dataclasses import dataclass, field
from functools import cache, lru_cache
from importlib import resources
from typing import Any, Final

from .errors import ControlTableError, UnknownItemError

ACCESS_VALUES: Final = ("R", "RW", "W")
AREA_VALUES: Final = ("EEPROM", "RAM")


@lru_cache(maxsize=4096)
def _key(name: str) -> str:
    """Lookup key: lower case, runs of non-alphanumerics as one underscore.

    Memoised: a control loop converts and checks the same few item names for every
    servo in every cycle, and the regular expression cost more than the lookup."""
    return re.sub(r"[^0-9a-z]+", "_", name.lower()).strip("_")


@dataclass(frozen=True, slots=True)
class ControlItem:
    """One control-table item. default/minimum/maximum are raw values (None = not given)."""

    name: str
    address: int
    size: int
    access: str
    area: str
    default: int | None
    minimum: int | None
    maximum: int | None
    unit: str
    scale: float
    signed: bool
    zero: int = 0
    sign_bit: int | None = None
    raw_unit: str = ""
    note: str = ""
    allowed: tuple[int, ...] | None = None  # the only valid values, when the range has holes
    aliases: tuple[str, ...] = ()  # other names the e-manual uses for the item

    @property
    def key(self) -> str:
        """snake_case name, e.g. ``present_position``."""
        return _key(self.name)

    @property
    def readable(self) -> bool:
        return "R" in self.access

    @property
    def writable(self) -> bool:
        return "W" in self.access

    @property
    def raw_min(self) -> int:
        """Smallest value the item's bytes can hold."""
        return -(1 << (8 * self.size - 1)) if self.signed else 0

    @property
    def raw_max(self) -> int:
        """Largest value the item's bytes can hold."""
        return (1 << (8 * self.size - 1)) - 1 if self.signed else (1 << (8 * self.size)) - 1

    def in_range(self, raw: int) -> bool:
        """True if ``raw`` lies within minimum..maximum and, if listed, is an allowed value."""
        if self.minimum is not None and raw < self.minimum:
            return False
        if self.maximum is not None and raw > self.maximum:
            return False
        return self.allowed is None or raw in self.allowed


@dataclass(frozen=True, slots=True)
class ModelInfo:
    """Physical facts of a model (figures at ``rated_voltage_v`` unless named otherwise)."""

    model_number: int
    name: str
    protocol: int
    rated_voltage_v: float
    supply_min_v: float
    supply_max_v: float
    stall_torque_nm: float
    stall_current_a: float
    no_load_speed_rpm: float
    gear_ratio: float
    encoder_counts_per_rev: int
    weight_kg: float
    current_unit_a: float
    velocity_unit_rpm: float
    fast_read_supported: bool
    min_baud_bps: int
    max_baud_bps: int
    baud_table: str
    # (voltage_v, stall_torque_nm, stall_current_a or 0 if not given, no_load_speed_rpm)
    curve: tuple[tuple[float, float, float, float], ...] = field(default=())
    #: firmware turnaround before Return Delay Time, µs (an assumption, see models.toml)
    turnaround_us: float = 0.0
    #: where Present Current / Goal Current are measured: "phase" (the motor) or
    #: "input" (the supply side of the H-bridge: XC330, e-manual note)
    current_measured_at: str = "phase"

    @property
    def no_load_speed_rad_s(self) -> float:
        return self.no_load_speed_rpm * 2.0 * 3.141592653589793 / 60.0

    @property
    def turnaround_s(self) -> float:
        """Instruction end to first status byte with Return Delay Time 0, s (assumed)."""
        return self.turnaround_us * 1e-6


def _read_text(name: str) -> str:
    return resources.files(__package__).joinpath("tables", name).read_text("utf-8")


def _opt_int(text: str, where: str) -> int | None:
    text = text.strip()
    if not text:
        return None
    try:
        return int(text)
    except ValueError:
        raise ControlTableError(f"{where}: {text!r} is not an integer") from None


def _parse_items(file_name: str) -> list[ControlItem]:
    lines = [ln for ln in _read_text(file_name).splitlines() if not ln.startswith("#")]
    items = []
    for row_no, row in enumerate(csv.DictReader(io.StringIO("\n".join(lines))), start=2):
        where = f"tables/{file_name} row {row_no} ({row.get('name', '?')})"
        try:
            item = ControlItem(
                name=row["name"].strip(),
                address=int(row["address"]),
                size=int(row["size"]),
                access=row["access"].strip(),
                area=row["area"].strip(),
                default=_opt_int(row["default"], where),
                minimum=_opt_int(row["minimum"], where),
                maximum=_opt_int(row["maximum"], where),
                unit=row["unit"].strip(),
                scale=float(row["scale"]),
                signed=row["signed"].strip() == "1",
                zero=_opt_int(row["zero"], where) or 0,
                sign_bit=_opt_int(row["sign_bit"], where),
                raw_unit=row["raw_unit"].strip(),
                note=row["note"].strip(),
                allowed=tuple(int(v) for v in row["allowed"].split()) or None,
                aliases=tuple(a.strip() for a in row["aliases"].split(";") if a.strip()),
            )
        except (KeyError, ValueError, TypeError) as exc:
            raise ControlTableError(f"{where}: {exc}") from exc
        if item.access not in ACCESS_VALUES or item.area not in AREA_VALUES:
            raise ControlTableError(f"{where}: access {item.access!r} / area {item.area!r} invalid")
        if item.size not in (1, 2, 4):
            raise ControlTableError(f"{where}: size {item.size} is not 1, 2 or 4")
        items.append(item)
    return items


class ControlTable:
    """The control table of one model: items by name and address, raw <-> SI conversion."""

    def __init__(self, info: ModelInfo, items: list[ControlItem]) -> None:
        self.model_info = info
        self.model_number = info.model_number
        self.model_name = info.name
        self.protocol = info.protocol
        self._items = sorted(items, key=lambda i: i.address)
        self._by_key: dict[str, ControlItem] = {}
        self._by_address: dict[int, ControlItem] = {}
        for item in self._items:
            for key in (item.key, *(_key(a) for a in item.aliases)):
                if key in self._by_key:
                    raise ControlTableError(f"{info.name}: duplicate item name {key!r}")
                self._by_key[key] = item
            for addr in range(item.address, item.address + item.size):
                if addr in self._by_address:
                    other = self._by_address[addr].name
                    raise ControlTableError(
                        f"{info.name}: {item.name!r} overlaps {other!r} at {addr}"
                    )
                self._by_address[addr] = item
        self.size = max(i.address + i.size for i in self._items)

    def __repr__(self) -> str:
        return (
            f"ControlTable({self.model_name!r}, model {self.model_number}, "
            f"protocol {self.protocol}.0)"
        )

    @classmethod
    def for_model(cls, model_number: int) -> ControlTable:
        """Table of a model number (1020 XM430-W350, 1030 XM430-W210, 1200 XL330-M288-T,
        1240 XC330-M288-T, 311 MX-64(2.0), 310 MX-64(1.0))."""
        return _table_for(model_number)

    @classmethod
    def by_name(cls, name: str, protocol: int = 2) -> ControlTable:
        """Table by model name, e.g. ``by_name("MX-64", protocol=1)``."""
        for info in _model_infos().values():
            if _key(info.name) == _key(name) and info.protocol == protocol:
                return _table_for(info.model_number)
        known = sorted(f"{i.name} (protocol {i.protocol})" for i in _model_infos().values())
        raise ControlTableError(
            f"no control table for {name!r} on protocol {protocol}; known: {known}"
        )

    @staticmethod
    def known_models() -> dict[int, str]:
        """Model number -> name of every model with a table."""
        return {n: i.name for n, i in _model_infos().items()}

    def item(self, name: str) -> ControlItem:
        """Item by e-manual name ("Present Position"), alias, or key ("present_position")."""
        found = self._by_key.get(_key(name))
        if found is None:
            close = difflib.get_close_matches(name, [i.name for i in self._items], n=4, cutoff=0.5)
            raise UnknownItemError(self.model_name, name, close)
        return found

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and _key(name) in self._by_key

    def items(self) -> list[ControlItem]:
        return list(self._items)

    def item_at(self, address: int) -> ControlItem | None:
        """The item occupying ``address`` (its first or a later byte), or None."""
        return self._by_address.get(address)

    def items_in(self, address: int, length: int) -> list[ControlItem]:
        """Items overlapping ``address .. address + length - 1``, in address order."""
        seen: dict[str, ControlItem] = {}
        for addr in range(address, address + length):
            item = self._by_address.get(addr)
            if item is not None:
                seen.setdefault(item.name, item)
        return list(seen.values())

    def default_image(self) -> bytearray:
        """Bytes 0..size-1 with every item's default (0 where none is given)."""
        image = bytearray(self.size)
        for item in self._items:
            if item.default is not None:
                image[item.address : item.address + item.size] = self.encode(
                    item.name, item.default
                )
        return image

    # ------------------------------------------------------------ conversion

    def to_raw(self, name: str, value_si: float) -> int:
        """SI value → raw register value (rounded); ControlTableError if it does not fit."""
        item = self.item(name)
        try:
            counts = round(value_si / item.scale)
        except (ValueError, OverflowError, TypeError):  # NaN, infinite, 1e308 / 0.088°
            raise ControlTableError(f"{self.model_name} {item.name}: {value_si!r} {item.unit} "
                                    "is not a finite value in range") from None
        if item.sign_bit is not None:
            magnitude = abs(counts)
            if magnitude >= 1 << item.sign_bit:
                raise ControlTableError(
                    f"{self.model_name} {item.name}: {value_si} {item.unit} needs {magnitude} "
                    f"counts, more than the {item.sign_bit}-bit magnitude holds"
                )
            return magnitude | ((1 << item.sign_bit) if counts < 0 else 0)
        raw = counts + item.zero
        if not item.raw_min <= raw <= item.raw_max:
            raise ControlTableError(
                f"{self.model_name} {item.name}: {value_si} {item.unit} is raw {raw}, outside the "
                f"{item.size}-byte range {item.raw_min}..{item.raw_max}"
            )
        return raw

    def from_raw(self, name: str, raw: int) -> float:
        """Raw register value → SI value."""
        item = self.item(name)
        if item.sign_bit is not None:
            magnitude = raw & ((1 << item.sign_bit) - 1)
            return -magnitude * item.scale if raw & (1 << item.sign_bit) else magnitude * item.scale
        return (raw - item.zero) * item.scale

    def encode(self, name: str, raw: int) -> bytes:
        """Raw value → the item's little-endian bytes (two's complement if signed)."""
        item = self.item(name)
        if not item.raw_min <= raw <= item.raw_max:
            raise ControlTableError(
                f"{self.model_name} {item.name}: raw {raw} outside {item.raw_min}..{item.raw_max}"
            )
        return raw.to_bytes(item.size, "little", signed=item.signed)

    def decode(self, name: str, data: bytes) -> int:
        """The item's little-endian bytes → raw value (signed aware)."""
        item = self.item(name)
        if len(data) != item.size:
            raise ControlTableError(
                f"{self.model_name} {item.name}: {len(data)} bytes given, the item has {item.size}"
            )
        return int.from_bytes(data, "little", signed=item.signed)

    def encode_si(self, name: str, value_si: float) -> bytes:
        """SI value → the item's bytes (:meth:`to_raw` then :meth:`encode`)."""
        return self.encode(name, self.to_raw(name, value_si))

    def decode_si(self, name: str, data: bytes) -> float:
        """The item's bytes → SI value (:meth:`decode` then :meth:`from_raw`)."""
        return self.from_raw(name, self.decode(name, data))

    def decode_block(self, address: int, data: bytes) -> dict[str, int]:
        """Raw values of every item lying wholly inside a block read at ``address``."""
        out = {}
        for item in self.items_in(address, len(data)):
            start = item.address - address
            if start >= 0 and start + item.size <= len(data):
                out[item.name] = int.from_bytes(
                    data[start : start + item.size], "little", signed=item.signed
                )
        return out


@cache
def _model_infos() -> dict[int, ModelInfo]:
    data: dict[str, Any] = tomllib.loads(_read_text("models.toml"))
    infos = {}
    for entry in data["model"]:
        entry = dict(entry)
        entry.pop("table")
        entry["curve"] = tuple(tuple(float(x) for x in point) for point in entry.get("curve", ()))
        try:
            info = ModelInfo(**entry)
        except TypeError as exc:
            raise ControlTableError(f"tables/models.toml model {entry.get('name')}: {exc}") from exc
        infos[info.model_number] = info
    return infos


@cache
def _table_files() -> dict[int, str]:
    data: dict[str, Any] = tomllib.loads(_read_text("models.toml"))
    return {int(m["model_number"]): str(m["table"]) for m in data["model"]}


@cache
def _table_for(model_number: int) -> ControlTable:
    infos = _model_infos()
    if model_number not in infos:
        known = ", ".join(
            f"{n} ({i.name}, protocol {i.protocol})" for n, i in sorted(infos.items())
        )
        raise ControlTableError(f"no control table for model number {model_number}; known: {known}")
    return ControlTable(infos[model_number], _parse_items(_table_files()[model_number]))
