"""The 3-RRS rotation cycle's finger tracking: goals that make the fingers follow a plan.

A compliant rotation plan (:func:`.srrs_plan.compliant_goals`) gives motor-angle
increments from the cycle's start; the servos' position loop is P only (current-based
position mode), so under the R2 springs' load a goal alone leaves the finger short.
:class:`CycleTracker` starts bumpless — goals that ask for the torque the fingers press
with (measured position + present current / position gain; the holding goals saturate
the Goal Current) — then adds the planned increment and an integral of the tracking
error, bounded by what ``rotate_current_a`` can use. Angles in rad, currents in A.
"""

from __future__ import annotations

import numpy as np

from handctl.supervisor.srrs_chart import SrrsParams


class CycleTracker:
    """State of one tracked rotation cycle (see the module docstring)."""

    def __init__(self) -> None:
        self.lead = np.zeros(3)     # goal minus finger at the start (the holding torque)
        self.theta0 = np.zeros(3)   # the fingers' angles at the start
        self.bias = np.zeros(3)     # the tracking integral
        self.error = np.zeros(3)    # the last tracking error
        self.t_s = 0.0

    def start(self, t_s: float, theta: np.ndarray, current_a: np.ndarray,
              amps_per_rad: float) -> None:
        """Begin a cycle at the fingers' angles ``theta`` pressing with ``current_a``."""
        self.theta0 = np.asarray(theta, dtype=float).copy()
        self.lead = np.asarray(current_a, dtype=float) / amps_per_rad
        self.bias = np.zeros(3)
        self.error = np.zeros(3)
        self.t_s = t_s

    def goals(self, t_s: float, increment: np.ndarray, here: np.ndarray,
              amps_per_rad: float, params: SrrsParams) -> np.ndarray:
        """θ1 goals for the plan's ``increment`` with the fingers measured at ``here``."""
        target = self.theta0 + increment
        self.error = np.where(np.isfinite(here), target - here, 0.0)
        dt = min(max(t_s - self.t_s, 0.0), 0.05)   # a late cycle does not wind it up
        self.t_s = t_s
        room = params.rotate_current_a / amps_per_rad
        self.bias = np.clip(self.bias + params.rotate_track_gain_per_s * self.error * dt,
                            -room, room)
        return np.asarray(target + self.lead + self.bias)
