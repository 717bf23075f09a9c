"""The TUM hand's force-controlled hold with a dead band: a drive at its force stops.

Hold is force control on the oil-model estimates (seed 004 eq. 6.4,
:class:`~handctl.drivers.hydraulic_control.ForceController`, v = kp·(F_set − F_K)).
Left running at rest, that law hunts: once the finger piston sticks, the oil
model *holds* F_K (its stiction play, characteristics 2 and 4) while the rack
goes on moving, so a residual error of 0.05-0.2 N is never seen to shrink and
the law creeps the rack at kp·e (0.01-0.04 mm/s) until the true seal force
passes breakaway and the piston slips (1.3-1.9 mm/s for a few ms), then creeps
again: a stick-slip limit cycle (traced in lock-step, 21/22 Dec; the world's
operator, which lets go once every piston has been still for 0.3 s, then waited
0.5-7.9 s). A real hydraulic hand needs the same cure: inside a stated band the
force is "reached" and the drive is told to stand still.

:class:`ForceHold` is that relay with hysteresis, per drive: force control
until ``|F_set − F_K| <= rest_band_n``, then rack velocity 0 (``Setpoint(velocity=0)``:
the drive holds its oil column, enabled) until the error leaves
``resume_band_n``, then force control again. A drive whose estimate is missing
this cycle keeps its mode (velocity 0 is always safe; the force law runs only on
fresh samples in the adapter). The band is on the *estimate*: at rest the
estimate itself is uncertain by the seal friction (±F_R, 1.5-2 N at the hold's
pressures), which no controller on these sensors removes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from handctl.actuator import Setpoint


@dataclass
class ForceHold:
    """Per-drive dead band with hysteresis on the force error (N); see the module."""

    drives: Sequence[str]
    rest_band_n: float
    resume_band_n: float
    #: per drive: standing still (True) or under force control (False)
    resting: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        if not 0.0 <= self.rest_band_n < self.resume_band_n:
            raise ValueError(f"the hold's bands need 0 <= rest ({self.rest_band_n} N) < "
                             f"resume ({self.resume_band_n} N)")
        self.resting = np.zeros(len(self.drives), dtype=bool)

    def reset(self) -> None:
        """Every drive under force control again (a new hold, a move's end)."""
        self.resting[:] = False

    def setpoints(self, set_n: np.ndarray, estimate_n: np.ndarray) -> dict[str, Setpoint]:
        """This cycle's setpoints for the set forces ``set_n`` and the estimates."""
        err = np.abs(np.asarray(estimate_n, dtype=float) - np.asarray(set_n, dtype=float))
        known = np.isfinite(err)
        self.resting[known & (err <= self.rest_band_n)] = True
        self.resting[known & (err > self.resume_band_n)] = False
        return {d: Setpoint(velocity=0.0) if rest else Setpoint(effort=float(f))
                for d, f, rest in zip(self.drives, set_n, self.resting, strict=True)}

    def as_dict(self) -> dict[str, object]:
        """For the status: which drives stand still, and the bands."""
        return {"resting": [str(d) for d, r in zip(self.drives, self.resting, strict=True) if r],
                "rest_band_n": self.rest_band_n, "resume_band_n": self.resume_band_n}
