"""What a sequence's phases use: measured values, bumpless ramps, phase time, timeouts.

A mixin of :class:`~handctl.supervisor.sequence.SequenceSupervisor`. Ramps
move a joint's position goal towards a target at a bounded rate per cycle
(the cycle's dt is capped at two periods, so a late or skipped cycle never
makes a jump), starting from the measured position (:meth:`anchor`) so that
every start and every resume is bumpless.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

from handctl.actuator import Joint
from handctl.supervisor.api import Observation
from handctl.supervisor.params import FaultParams
from handctl.supervisor.signals import Debounce, StallDetector, step_toward


class PhaseHelpers:
    """Helpers for the phases (see the module docstring)."""

    # provided by SequenceSupervisor
    obs: Observation | None
    index: dict[str, int]
    joint: dict[str, Joint]
    setpoint: dict[str, float]
    dt_s: float
    t_s: float
    entered_s: dict[str, float]
    params: Any
    faults: FaultParams
    hand_name: ClassVar[str]
    _leaf: str
    _top: str
    resumed_by: str
    paused_for_s: float

    # -- helpers for the sequences ------------------------------------------------------------
    def value(self, joint: str, what: Literal["position", "velocity", "effort"]) -> float:
        """This cycle's measured value of one joint (NaN if not measured)."""
        assert self.obs is not None
        return float(getattr(self.obs.state.sample, what)[self.index[joint]])

    def anchor(self, *joints: str) -> None:
        """Start ramps at the measured positions (bumpless after a pause)."""
        for j in joints:
            p = self.value(j, "position") if self.obs is not None else math.nan
            if math.isfinite(p):
                self.setpoint[j] = min(max(p, self.joint[j].lower), self.joint[j].upper)

    def ramp(self, joint: str, target: float, rate_per_s: float) -> float:
        """The joint's position setpoint moved towards ``target`` at ``rate_per_s``."""
        current = self.setpoint.get(joint)
        if current is None:
            self.anchor(joint)
            current = self.setpoint.get(joint, target)
        out = step_toward(current, target, rate_per_s * self.dt_s)
        self.setpoint[joint] = out
        return out

    def carry(self, *detectors: StallDetector | Debounce) -> None:
        """In a ``resume_<phase>`` hook: keep the detectors' dwells across a transient hold.

        A thaw (the monitor's hold cleared) continues the dwell that was in
        progress, without counting the paused time: a reset here let holds that
        repeat faster than the dwell keep a contact or a slip from ever being
        detected. After a reboot (``recovered``) the servo's state is new, so the
        dwells start again.
        """
        for d in detectors:
            if self.resumed_by == "thaw":
                d.carry(self.paused_for_s)
            else:
                d.reset()

    def in_phase_s(self, phase: str | None = None) -> float:
        """How long the present (or named) phase has lasted, s."""
        return self.t_s - self.entered_s.get(phase or self._leaf, self.t_s)

    def timeout_value(self, name: str) -> float:
        """Seconds of a named timeout: a property, a sequence parameter or a fault parameter."""
        for owner in (type(self), self.params, self.faults):
            if owner is type(self) and isinstance(getattr(owner, name, None), property):
                return float(getattr(self, name))
            if owner is not type(self) and hasattr(owner, name):
                return float(getattr(owner, name))
        raise AttributeError(f"{self.hand_name}: no timeout parameter {name!r}")

    def timeout_text(self, name: str) -> str:
        """A timeout for the graphs: ``close_timeout_s = 6 s``, or what a computed one is."""
        prop = getattr(type(self), name, None)
        if isinstance(prop, property):
            doc = (prop.__doc__ or "").strip().splitlines()[0].rstrip(".")
            doc = doc.removesuffix(", s")
            return f"{name} = {doc[:1].lower()}{doc[1:]}" if doc else name
        return f"{name} = {self.timeout_value(name):g} s"

    @property
    def state(self) -> str:
        """The present leaf state."""
        return self._leaf

    @property
    def top(self) -> str:
        """The present top-level state (``disabled``, ``active`` or a fault state)."""
        return self._top
