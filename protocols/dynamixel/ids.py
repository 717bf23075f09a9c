"""Servo ID lists as people write them: ``"1,2,3"``, ``"1-3"``, ``"1-3,7"``.

Shared by the simulator's ``--ids`` and the host tools' ``--ids`` so both accept
and refuse exactly the same text.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Final

MAX_SERVO_ID: Final = 252  # 0xFC: highest Protocol 2.0 servo ID; 0xFD is reserved
BROADCAST_ID: Final = 0xFE  # every servo listens (both protocols)


def parse_ids(text: str | Iterable[int]) -> list[int]:
    """``"1,2,3"`` or ``"1-3"`` (or a mix, ``"1-3,7"``) -> [1, 2, 3].

    Raises ValueError naming the bad part: a non-number, an empty range, an ID
    outside 0..252, a duplicate, or no ID at all.
    """
    if not isinstance(text, str):
        ids = [int(i) for i in text]
    else:
        ids = []
        for part in text.split(","):
            part = part.strip()
            if not part:
                continue
            lo, sep, hi = part.partition("-")
            try:
                first = int(lo)
                last = int(hi) if sep else first
            except ValueError:
                raise ValueError(f"bad servo ID {part!r} in {text!r}: use 1,2,3 or 1-3") from None
            if last < first:
                raise ValueError(f"empty ID range {part!r} in {text!r}")
            # Checked before expanding: "1-99999999999" must not build a huge list.
            for i in (first, last):
                if not 0 <= i <= MAX_SERVO_ID:
                    raise ValueError(f"servo ID {i} outside 0..{MAX_SERVO_ID} in {part!r}")
            ids.extend(range(first, last + 1))
    if not ids:
        raise ValueError("at least one servo ID is needed")
    for i in ids:
        if not 0 <= i <= MAX_SERVO_ID:
            raise ValueError(f"servo ID {i} outside 0..{MAX_SERVO_ID}")
    if len(set(ids)) != len(ids):
        raise ValueError(f"duplicate servo IDs in {ids}")
    return ids
