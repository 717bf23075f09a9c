"""Modbus register map of the load-cell transmitter (data in ``loadcell_map.toml``).

The transmitter under the bending bar gives the reference force for the oil
model calibration (seeds/004 Fig. 6.8: "force by strain gauge measurement").
The map (addresses, types, status bits, command codes) is data; this module
loads and validates it and packs/unpacks the 32-bit values that span two
16-bit registers. Devices differ in word order, so it is a parameter:
``"big"`` = high word in the lower address (Modbus convention), ``"little"`` =
low word first. Bytes within a register are always big-endian (Modbus).
"""

from __future__ import annotations

import math
import struct
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

#: The default register map shipped with handctl.
LOADCELL_MAP_PATH: Path = Path(__file__).with_name("loadcell_map.toml")

WordOrder = Literal["big", "little"]
_TYPES = {"uint16": 1, "int16": 1, "float32": 2, "int32": 2, "uint32": 2}


class RegisterMapError(ValueError):
    """A register map file or value that cannot be used; names the file/key and why."""

    def __init__(self, where: str, why: str) -> None:
        self.where = where
        self.why = why
        super().__init__(f"{where}: {why}")


def _check_order(word_order: str) -> None:
    if word_order not in ("big", "little"):
        raise RegisterMapError("word_order", f"must be 'big' or 'little', got {word_order!r}")


def pack_float32(value: float, word_order: WordOrder = "big") -> tuple[int, int]:
    """IEEE-754 float32 -> two 16-bit register values in the given word order."""
    _check_order(word_order)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise RegisterMapError("float32", f"value {value!r} is not a number")
    try:
        raw = struct.pack(">f", value)
    except (OverflowError, struct.error):
        raise RegisterMapError("float32", f"value {value!r} is outside the float32 range "
                               f"(|x| <= 3.4028235e38)") from None
    hi, lo = struct.unpack(">HH", raw)
    return (hi, lo) if word_order == "big" else (lo, hi)


def unpack_float32(regs: Sequence[int], word_order: WordOrder = "big") -> float:
    """Two 16-bit register values -> float (inverse of pack_float32)."""
    hi, lo = _two_words(regs, word_order)
    return float(struct.unpack(">f", struct.pack(">HH", hi, lo))[0])


def pack_int32(value: int, word_order: WordOrder = "big") -> tuple[int, int]:
    """Signed 32-bit integer -> two registers."""
    _check_order(word_order)
    if isinstance(value, bool) or not isinstance(value, int):
        raise RegisterMapError("int32", f"value {value!r} is not an integer")
    if not -(1 << 31) <= value < 1 << 31:
        raise RegisterMapError("int32", f"value {value} does not fit in 32 bits")
    hi, lo = struct.unpack(">HH", struct.pack(">i", value))
    return (hi, lo) if word_order == "big" else (lo, hi)


def unpack_int32(regs: Sequence[int], word_order: WordOrder = "big") -> int:
    """Two registers -> signed 32-bit integer."""
    hi, lo = _two_words(regs, word_order)
    return int(struct.unpack(">i", struct.pack(">HH", hi, lo))[0])


def _two_words(regs: Sequence[int], word_order: str) -> tuple[int, int]:
    _check_order(word_order)
    if len(regs) != 2:
        raise RegisterMapError("registers", f"a 32-bit value needs 2 registers, got {len(regs)}")
    for r in regs:
        if isinstance(r, bool) or not isinstance(r, int) or not 0 <= r <= 0xFFFF:
            raise RegisterMapError("registers", f"register value {r} outside 0..65535")
    first, second = regs
    return (first, second) if word_order == "big" else (second, first)


def _finite(value: float) -> float:
    """``value`` as a float; an integer too large for one becomes inf (refused by the caller)."""
    try:
        return float(value)
    except OverflowError:
        return math.inf


@dataclass(frozen=True)
class RegisterSpec:
    """One named value: table ('input'/'holding'), 0-based address, type, register count."""

    name: str
    table: str
    address: int
    type: str
    unit: str = ""
    doc: str = ""

    @property
    def count(self) -> int:
        """Number of 16-bit registers the value spans."""
        return _TYPES[self.type]


@dataclass(frozen=True)
class LoadCellMap:
    """The validated register map of one transmitter model."""

    device_id: int
    word_order: WordOrder
    capacity_n: float
    sample_rate_hz: float
    input_registers: Mapping[str, RegisterSpec]
    holding_registers: Mapping[str, RegisterSpec]
    status_bits: Mapping[str, int]
    commands: Mapping[str, int]

    @classmethod
    def load(cls, path: Path | str = LOADCELL_MAP_PATH) -> LoadCellMap:
        """Read and validate a map file; errors name the file and key."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:  # ValueError: not UTF-8, not TOML, a huge integer
            raise RegisterMapError(str(path), f"cannot read register map: {exc}") from exc
        return cls.from_mapping(data, where=str(path))

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], where: str = "<map>") -> LoadCellMap:
        """Build from parsed TOML; see loadcell_map.toml for the layout."""
        def need(table: Any, key: str, kind: type | tuple[type, ...], ctx: str) -> Any:
            if not isinstance(table, Mapping):
                raise RegisterMapError(f"{where} [{ctx}]",
                                       f"must be a table (key = value lines), got {table!r}")
            if key not in table:
                raise RegisterMapError(f"{where} [{ctx}]", f"missing key {key!r}")
            value = table[key]
            if isinstance(value, bool) or not isinstance(value, kind):
                raise RegisterMapError(f"{where} [{ctx}] {key}", f"wrong type: {value!r}")
            return value

        if not isinstance(data, Mapping):
            raise RegisterMapError(where, f"a register map is a table, got {data!r}")
        device = need(data, "device", dict, "")
        device_id = need(device, "device_id", int, "device")
        if not 1 <= device_id <= 247:
            raise RegisterMapError(f"{where} [device] device_id", f"{device_id} outside 1..247")
        word_order = need(device, "word_order", str, "device")
        if word_order not in ("big", "little"):
            raise RegisterMapError(f"{where} [device] word_order",
                                   f"must be 'big' or 'little', got {word_order!r}")
        capacity = _finite(need(device, "capacity_n", (int, float), "device"))
        rate = _finite(need(device, "sample_rate_hz", (int, float), "device"))
        if not (capacity > 0 and math.isfinite(capacity) and rate > 0 and math.isfinite(rate)):
            raise RegisterMapError(f"{where} [device]", "capacity_n and sample_rate_hz must be > 0")

        def registers(table_name: str, table: str) -> dict[str, RegisterSpec]:
            raw = need(data, table_name, dict, "")
            out: dict[str, RegisterSpec] = {}
            used: dict[int, str] = {}
            for name, spec in raw.items():
                ctx = f"{table_name}.{name}"
                address = need(spec, "address", int, ctx)
                kind = need(spec, "type", str, ctx)
                if kind not in _TYPES:
                    raise RegisterMapError(f"{where} [{ctx}] type",
                                           f"{kind!r}; allowed: {', '.join(_TYPES)}")
                reg = RegisterSpec(name, table, address, kind, str(spec.get("unit", "")),
                                   str(spec.get("doc", "")))
                for a in range(address, address + reg.count):
                    if not 0 <= a <= 0xFFFF:
                        raise RegisterMapError(f"{where} [{ctx}] address", f"{a} outside 0..65535")
                    if a in used:
                        raise RegisterMapError(f"{where} [{ctx}] address",
                                               f"register {a} also used by {used[a]!r}")
                    used[a] = name
                out[name] = reg
            return out

        def codes(table_name: str, low: int, high: int) -> dict[str, int]:
            raw = need(data, table_name, dict, "")
            out: dict[str, int] = {}
            for name, value in raw.items():
                bad = isinstance(value, bool) or not isinstance(value, int)
                if bad or not low <= value <= high:
                    raise RegisterMapError(f"{where} [{table_name}] {name}",
                                           f"must be an integer {low}..{high}, got {value!r}")
                if value in out.values():
                    raise RegisterMapError(f"{where} [{table_name}] {name}",
                                           f"value {value} used twice")
                out[name] = value
            return out

        result = cls(
            device_id=device_id, word_order=word_order, capacity_n=capacity, sample_rate_hz=rate,
            input_registers=registers("input_registers", "input"),
            holding_registers=registers("holding_registers", "holding"),
            status_bits=codes("status_bits", 0, 15),
            commands=codes("commands", 1, 0xFFFF),
        )
        for name in ("net_force_n", "gross_force_n", "status", "sample_counter"):
            if name not in result.input_registers:
                raise RegisterMapError(f"{where} [input_registers]", f"missing {name!r}")
        if "command" not in result.holding_registers:
            raise RegisterMapError(f"{where} [holding_registers]", "missing 'command'")
        for name in ("zero", "tare"):
            if name not in result.commands:
                raise RegisterMapError(f"{where} [commands]", f"missing {name!r}")
        return result

    # -- status word ----------------------------------------------------------
    def encode_status(self, names: Iterable[str]) -> int:
        """Set of status bit names -> status register value."""
        word = 0
        for name in names:
            if name not in self.status_bits:
                raise RegisterMapError("status", f"unknown bit {name!r}; known: "
                                       f"{', '.join(self.status_bits)}")
            word |= 1 << self.status_bits[name]
        return word

    def decode_status(self, word: int) -> frozenset[str]:
        """Status register value -> set of bit names that are set (unknown bits ignored)."""
        if isinstance(word, bool) or not isinstance(word, int) or not 0 <= word <= 0xFFFF:
            raise RegisterMapError("status", f"register value {word} outside 0..65535")
        return frozenset(n for n, bit in self.status_bits.items() if word >> bit & 1)

    def span(self, table: str) -> tuple[int, int]:
        """(first address, register count) covering every register of 'input' or 'holding'."""
        regs = self.input_registers if table == "input" else self.holding_registers
        first = min(r.address for r in regs.values())
        last = max(r.address + r.count for r in regs.values())
        return first, last - first


#: The shipped map, its status bit names and command codes.
DEFAULT_MAP: LoadCellMap = LoadCellMap.load()
STATUS_BIT_NAMES: tuple[str, ...] = tuple(DEFAULT_MAP.status_bits)
ZERO: int = DEFAULT_MAP.commands["zero"]
TARE: int = DEFAULT_MAP.commands["tare"]
PRESET_TARE: int = DEFAULT_MAP.commands.get("preset_tare", 3)
CLEAR_TARE: int = DEFAULT_MAP.commands.get("clear_tare", 4)
