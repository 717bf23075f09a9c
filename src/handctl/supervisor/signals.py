"""Small pure detectors the sequences share: stall (contact) and debounced conditions.

Both are fed one observation at a time with its time stamp; neither reads a
clock. Values are in the joint's own units (rad or m for positions, A or N
for efforts).
"""

from __future__ import annotations

import math


class StallDetector:
    """Contact in current-based position mode: effort at a threshold and motion stopped.

    ``update`` reports True once ``|effort| ≥ threshold`` has held for
    ``dwell_s`` while the position stayed within ``tolerance`` of where it was
    when the effort first reached the threshold — the servo pushes on
    something and cannot move it (seed 003: grasp by tendon current; seed 002:
    closing in torque mode until contact). NaN readings restart the dwell.
    """

    def __init__(self) -> None:
        self.since_s: float | None = None
        self.reference = math.nan

    def reset(self) -> None:
        """Forget the dwell in progress."""
        self.since_s = None
        self.reference = math.nan

    def update(self, t_s: float, position: float, effort: float, threshold: float,
               tolerance: float, dwell_s: float) -> bool:
        """Feed one reading; True when the stall has lasted ``dwell_s``."""
        if math.isnan(position) or math.isnan(effort) or abs(effort) < threshold:
            self.reset()
            return False
        if self.since_s is None or abs(position - self.reference) > tolerance:
            self.since_s = t_s
            self.reference = position
            return dwell_s <= 0.0
        return t_s - self.since_s >= dwell_s

    def held_s(self, t_s: float) -> float:
        """How long the present stall has lasted, s (0 if none)."""
        return 0.0 if self.since_s is None else t_s - self.since_s

    def carry(self, paused_s: float) -> None:
        """Keep the dwell in progress across a pause of ``paused_s`` (not counted)."""
        if self.since_s is not None:
            self.since_s += paused_s


class Debounce:
    """A condition that counts only after it has held continuously for ``dwell_s``."""

    def __init__(self) -> None:
        self.since_s: float | None = None

    def reset(self) -> None:
        """Forget the dwell in progress."""
        self.since_s = None

    def update(self, t_s: float, condition: bool, dwell_s: float) -> bool:
        """Feed the condition's present value; True when it has held ``dwell_s``."""
        if not condition:
            self.since_s = None
            return False
        if self.since_s is None:
            self.since_s = t_s
        return t_s - self.since_s >= dwell_s

    def held_s(self, t_s: float) -> float:
        """How long the condition has held, s (0 if it does not)."""
        return 0.0 if self.since_s is None else t_s - self.since_s

    def carry(self, paused_s: float) -> None:
        """Keep the dwell in progress across a pause of ``paused_s`` (not counted)."""
        if self.since_s is not None:
            self.since_s += paused_s


def step_toward(current: float, target: float, max_step: float) -> float:
    """``current`` moved towards ``target`` by at most ``max_step`` (≥ 0)."""
    delta = target - current
    if abs(delta) <= max_step:
        return target
    return current + math.copysign(max_step, delta)
