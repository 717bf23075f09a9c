"""Hydraulic drive-node frames (``protocols/hydraulic/frames.py``) and the load-cell
register map (``protocols/hydraulic/loadcell_map.py``).

Frames: any (id, data) either decodes or raises FrameError; whatever decodes encodes
again (a decoder must not accept a value its own format cannot carry) to the same id
and to bytes that decode to the same frame. Register map: any mapping, TOML text or
register value either works or raises RegisterMapError naming the key; float32 and
int32 values round trip through their two registers.
"""

from __future__ import annotations

import contextlib
import copy
import math
import random
import struct
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fuzz_harness.common import Report, exception_text, mutate
from protocols.hydraulic import frames as f
from protocols.hydraulic import loadcell_map as lm

_BASES = (f.STATUS_BASE_ID, f.COMMAND_BASE_ID, f.REFERENCE_BASE_ID, f.CONFIG_BASE_ID,
          f.CONFIG_ACK_BASE_ID)
_ENCODERS: dict[type, Any] = {f.StatusFrame: f.encode_status, f.CommandFrame: f.encode_command,
                              f.ReferenceFrame: f.encode_reference, f.ConfigFrame: f.encode_config,
                              f.ConfigAckFrame: f.encode_config_ack}


@dataclass(frozen=True)
class FrameCase:
    arbitration_id: int
    data: bytes


def _valid_frame(rng: random.Random) -> tuple[int, bytes]:
    node = rng.randint(1, 127)
    kind = rng.randrange(5)
    if kind == 0:
        frame: Any = f.StatusFrame(node, rng.randint(-8388608, 8388607) * 1e-7,
                                   rng.randint(-32768, 32767) * 0.01,
                                   rng.choice(list(f.DriveState)), rng.randrange(256),
                                   rng.choice((-1, 0, 1)))
    elif kind == 1:
        frame = f.CommandFrame(node, rng.choice(list(f.DriveMode)),
                               rng.randint(-32768, 32767) * 1e-5, rng.random() < 0.5,
                               rng.randrange(256))
    elif kind == 2:
        frame = f.ReferenceFrame(node, rng.randint(-8388608, 8388607) * 1e-7, rng.randrange(256))
    elif kind == 3:
        frame = f.ConfigFrame(node, rng.randrange(65536), rng.randrange(256))
    else:
        frame = f.ConfigAckFrame(node, rng.randrange(65536), rng.randrange(256))
    arbitration_id, data = _ENCODERS[type(frame)](frame)
    return arbitration_id, data


def generate_frame(rng: random.Random) -> FrameCase:
    """A valid frame (maybe with its bytes or length damaged), or any id and bytes."""
    kind = rng.random()
    if kind < 0.4:
        arbitration_id, data = _valid_frame(rng)
        if rng.random() < 0.7:
            data = mutate(rng, data, rng.randint(1, 2)) if rng.random() < 0.3 else bytes(
                b ^ (1 << rng.randrange(8)) if rng.random() < 0.3 else b for b in data)
        return FrameCase(arbitration_id, data)
    if kind < 0.8:
        arbitration_id = rng.choice(_BASES) + rng.randint(0, 127)
    else:
        arbitration_id = rng.choice((rng.randrange(0x800), rng.randrange(1 << 29),
                                     -rng.randrange(1, 1000), rng.randrange(1 << 40)))
    return FrameCase(arbitration_id, rng.randbytes(rng.randint(0, 9)))


def check_frame(case: FrameCase) -> Report:
    """See the module docstring."""
    report = Report()
    try:
        frame = f.decode_frame(case.arbitration_id, case.data)
    except f.FrameError:
        return report
    except Exception as exc:
        report.exception = exception_text(exc)
        return report
    report.valid_packets += 1
    try:
        arbitration_id, data = _ENCODERS[type(frame)](frame)
        again = f.decode_frame(arbitration_id, data)
    except Exception as exc:
        report.bad_checksum.append(f"decoded {frame}, which does not encode again: "
                                   f"{exception_text(exc)}")
        return report
    if arbitration_id != case.arbitration_id:
        report.problems.append(f"id {case.arbitration_id:#x} decoded, encodes as "
                               f"{arbitration_id:#x}")
    if again != frame:
        report.problems.append(f"{frame} -> {data.hex()} -> {again}")
    return report


# -- load-cell register map ------------------------------------------------------------------
_DEFAULT_TEXT = lm.LOADCELL_MAP_PATH.read_text(encoding="utf-8")
_DEFAULT_DATA = tomllib.loads(_DEFAULT_TEXT)
_JUNK: tuple[Any, ...] = (0, -1, 1, 2**16, 2**31, 10**400, -10**400, 1e308, float("inf"),
                          float("nan"), -0.0, 0.5, True, False, None, "", "big", "x" * 3,
                          [], [1, 2], {}, {"a": 1}, 247, 248, 65535, 65536)


@dataclass(frozen=True)
class MapCase:
    kind: str  # mapping | text | registers
    value: Any


def _paths(data: Any, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out = [prefix] if prefix else []
    if isinstance(data, dict):
        for key, value in data.items():
            out += _paths(value, (*prefix, key))
    return out


def generate_map(rng: random.Random) -> MapCase:
    """The shipped map with keys changed, removed or added; its text mangled; or
    register values and words for the pack/unpack helpers."""
    kind = rng.random()
    if kind < 0.5:
        data = copy.deepcopy(_DEFAULT_DATA)
        for _ in range(rng.randint(1, 3)):
            path = rng.choice(_paths(data))
            table = data
            for key in path[:-1]:
                table = table[key]
            if not isinstance(table, dict):
                continue
            action = rng.random()
            if action < 0.7:
                table[path[-1]] = rng.choice(_JUNK)
            elif action < 0.85:
                table.pop(path[-1], None)
            else:
                table[rng.choice(("address", "type", "extra", path[-1] + "2"))] = rng.choice(_JUNK)
        return MapCase("mapping", data)
    if kind < 0.6:
        text = _DEFAULT_TEXT.encode("utf-8")
        return MapCase("text", mutate(rng, text, rng.randint(1, 6)))
    regs = [rng.choice((rng.randrange(65536), rng.choice(_JUNK))) for _ in range(rng.choice(
        (2, 2, 2, 1, 3)))]
    value = rng.choice((rng.uniform(-1e39, 1e39), struct.unpack(">f", rng.randbytes(4))[0],
                        rng.choice(_JUNK), rng.randint(-2**33, 2**33)))
    return MapCase("registers", (regs, value, rng.choice(("big", "little", "middle"))))


_TMP = Path(tempfile.mkdtemp(prefix="handctl-fuzz-map-"))


def check_map(case: MapCase) -> Report:
    """See the module docstring."""
    report = Report()
    try:
        if case.kind == "mapping":
            loaded = lm.LoadCellMap.from_mapping(case.value, where="<fuzz>")
            _sane(loaded, report)
        elif case.kind == "text":
            path = _TMP / "map.toml"
            path.write_bytes(case.value)
            _sane(lm.LoadCellMap.load(path), report)
        else:
            _registers(case.value, report)
    except lm.RegisterMapError:
        pass
    except Exception as exc:
        report.exception = exception_text(exc)
    return report


def _sane(loaded: lm.LoadCellMap, report: Report) -> None:
    if not (math.isfinite(loaded.capacity_n) and loaded.capacity_n > 0
            and math.isfinite(loaded.sample_rate_hz) and loaded.sample_rate_hz > 0
            and 1 <= loaded.device_id <= 247):
        report.problems.append(f"accepted device settings {loaded.device_id}, "
                               f"{loaded.capacity_n}, {loaded.sample_rate_hz}")
    for spec in (*loaded.input_registers.values(), *loaded.holding_registers.values()):
        if not 0 <= spec.address <= 0xFFFF - spec.count + 1:
            report.problems.append(f"accepted register {spec}")


def _registers(value: tuple[list[Any], Any, str], report: Report) -> None:
    regs, number, order = value
    for unpack, pack in ((lm.unpack_float32, lm.pack_float32), (lm.unpack_int32, lm.pack_int32)):
        try:
            decoded = unpack(regs, order)  # type: ignore[arg-type]
        except lm.RegisterMapError:
            continue
        if isinstance(decoded, float) and math.isnan(decoded):
            continue  # NaN payloads are not kept by struct's float conversion
        if list(pack(decoded, order)) != list(regs):  # type: ignore[arg-type]
            report.problems.append(f"{unpack.__name__}({regs}) = {decoded!r} does not round trip")
    for pack, unpack in ((lm.pack_float32, lm.unpack_float32), (lm.pack_int32, lm.unpack_int32)):
        try:
            words = pack(number, order)  # type: ignore[arg-type]
        except lm.RegisterMapError:
            continue
        back = unpack(words, order)  # type: ignore[arg-type]
        want = struct.unpack(">f", struct.pack(">f", number))[0] if pack is lm.pack_float32 \
            else number
        if not (back == want or (math.isnan(back) and math.isnan(want))):
            report.problems.append(f"{pack.__name__}({number!r}) -> {words} -> {back!r}")
    with contextlib.suppress(lm.RegisterMapError):
        lm.DEFAULT_MAP.decode_status(regs[0])


# -- oil-model coefficients (a profile's [drive.NAME.coefficients] table) ---------------------
_COEFFICIENTS = {"k1_n_per_m": 1200.0, "k2_n_per_bar": 3.1, "k3": 0.8, "k4_m_per_bar": -1e-5,
                 "f_r0_n": 2.0, "c_n_per_bar": 0.05, "offset_n": 0.5}


def generate_coefficients(rng: random.Random) -> dict[str, Any]:
    """The coefficient table with values changed, keys removed or added."""
    data: dict[str, Any] = dict(_COEFFICIENTS)
    for _ in range(rng.randint(0, 3)):
        key = rng.choice([*data, "k5", ""])
        if rng.random() < 0.8:
            data[key] = rng.choice(_JUNK)
        else:
            data.pop(key, None)
    return data


def check_coefficients(data: dict[str, Any]) -> Report:
    """Only CoefficientError; accepted coefficients are finite and map back to themselves."""
    from protocols.hydraulic.oil_model import CoefficientError, OilCoefficients

    report = Report()
    try:
        coefficients = OilCoefficients.from_mapping(data)
    except CoefficientError:
        return report
    except Exception as exc:
        report.exception = exception_text(exc)
        return report
    values = coefficients.to_mapping()
    if not all(math.isfinite(v) for v in values.values()):
        report.bad_checksum.append(f"accepted {values}")
    elif OilCoefficients.from_mapping(values) != coefficients:
        report.problems.append(f"{values} does not map back")
    return report
