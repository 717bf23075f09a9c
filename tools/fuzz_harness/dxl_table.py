"""Dynamixel control-table conversions (``protocols/dynamixel/control_table.py``): SI value
to raw and bytes and back, for every item of every model; what the driver's ``write_value``
and ``read_value`` (and ``handctl dxl write/read``) go through."""

from __future__ import annotations

import contextlib
import math
import random
from dataclasses import dataclass

from fuzz_harness.common import Report, exception_text
from protocols.dynamixel.control_table import ControlTable
from protocols.dynamixel.errors import ControlTableError

TABLES = [ControlTable.for_model(n) for n in sorted(ControlTable.known_models())]
_SPECIAL = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.0, -0.0, 1e19, 2.0 ** 63)


@dataclass(frozen=True)
class TableCase:
    model: int  # index into TABLES
    item: str
    value_si: float
    data: bytes  # bytes as read back (maybe the wrong length)
    block_address: int


def generate_table(rng: random.Random) -> TableCase:
    """A random item, an SI value (in range, huge, tiny, not finite) and bytes."""
    model = rng.randrange(len(TABLES))
    table = TABLES[model]
    item = rng.choice(table.items())
    if rng.random() < 0.3:
        value = rng.choice(_SPECIAL)
    else:
        raw = rng.randint(item.raw_min, item.raw_max)
        value = table.from_raw(item.name, raw) * rng.choice((1.0, 1.0, 1.5, -1.0, 1e3))
    size = item.size if rng.random() < 0.8 else rng.randint(0, 8)
    return TableCase(model, item.name, value, rng.randbytes(size),
                     rng.randint(-2, table.size + 2))


def check_table(case: TableCase) -> Report:
    """Only ControlTableError; a value that converts comes back within half a count."""
    report = Report()
    table = TABLES[case.model]
    item = table.item(case.item)
    try:
        try:
            raw = table.to_raw(case.item, case.value_si)
        except ControlTableError:
            raw = None
        if raw is not None:
            back = table.from_raw(case.item, raw)
            data = table.encode(case.item, raw)
            if table.decode(case.item, data) != raw:
                report.problems.append(f"{item.name}: raw {raw} -> {data.hex()} -> other raw")
            # half a count, and float rounding at that boundary
            if abs(back - case.value_si) > 0.5 * item.scale * (1 + 1e-6) + 1e-12 * abs(back):
                report.problems.append(f"{item.name}: {case.value_si!r} -> raw {raw} -> {back!r}")
        with contextlib.suppress(ControlTableError):
            table.decode_si(case.item, case.data)
        table.decode_block(case.block_address, case.data)
    except Exception as exc:
        report.exception = exception_text(exc)
    return report
