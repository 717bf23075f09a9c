"""The 3-RRS hand's grasp and rotation sequence (seed 002); the chart is in :mod:`.srrs_chart`.

All three servos run in current-based position mode (Operating Mode 5), so
the sequence closes "in current (torque) mode" — the goal position lies
beyond the object and the Goal Current limits the torque — and rotates "by
position IK" without ever switching Operating Mode, an EEPROM item that needs
torque off (and would drop the object).

Closing: each finger's goal ramps towards ``closed_rad`` until that finger
stalls on the object (current at the threshold, position still); it then
presses ``squeeze_rad`` beyond its contact. With all three in contact the
contact triangle is estimated from the motor angles (R2 at β_init) and
checked, one test per cycle: Edwards's stability, finite-friction closure,
and seed 002's friction-cone test with the augmented grasp matrix.

Rotating (``rotate``): the request plans at once — in the caller's thread,
never in a control cycle — the open-loop IK paths (``plan_rotation``, equal
geodesic steps, branch-continuous roots, Type-2 condition bounded), splits
the angle into cycles of at most ``max_cycle_deg`` that stay within the
joint limits, and refuses the request if any step leaves them. With the
grasp's stiffnesses in the profile (``SrrsModel.compliance``) a cycle's motor
angles come from the compliant grasp's statics instead (R2 springs, pads: about
the palm normal the rigid IK reaches a third of the command), a cycle is halved
until the grasp can transmit it (``srrs_plan.compliant_goals``), and the fingers
are made to follow those angles (``srrs_track``). Between cycles the hand
releases, re-opens and re-grasps (something, the bulb's socket, must hold the
object meanwhile). A regrasp does not land on the grasp the request was planned
from (the socket gives, its let-go jolts the object): each one is estimated and
checked like the first grasp, and the next cycle is planned from it for what is
left of the rotation as the hand estimates it (``srrs_regrasp``: the cycles' and
the regrasps' rotations from the motor angles, never the object's measured pose).
The rotation ends when that estimate reaches the request, and stops with the
reason, holding the object, when a regrasp fails its check, no rotation fits the
grasp found, the regrasps turn the object back as far as the cycles turn it, or
after ``max_cycles``.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from statemachine import StateChart

from handctl.actuator import Setpoint
from handctl.hands.srrs_model import SrrsModel
from handctl.supervisor.checks import StagedCheck
from handctl.supervisor.params import FaultParams
from handctl.supervisor.phases import HandSpec, guard
from handctl.supervisor.requests import RequestError
from handctl.supervisor.sequence import SequenceSupervisor
from handctl.supervisor.signals import Debounce, StallDetector
from handctl.supervisor.srrs_chart import FINGERS, SrrsChart, SrrsParams
from handctl.supervisor.srrs_plan import (
    RotationTask,
    SegmentEnd,
    SrrsHeld,
    grasp_check,
)
from handctl.supervisor.srrs_regrasp import RotationProgress
from handctl.supervisor.srrs_rotating import RotatingPhase
from handctl.supervisor.srrs_track import CycleTracker


class SrrsSupervisor(RotatingPhase, SequenceSupervisor[SrrsParams]):
    """Supervisor of the 3-RRS hand (joints ``finger1``..``finger3``)."""

    hand_name: ClassVar[str] = "srrs"
    chart_class: ClassVar[type[StateChart]] = SrrsChart
    required_joints: ClassVar[tuple[str, ...]] = FINGERS

    def __init__(self, hand: HandSpec, params: SrrsParams | None = None,
                 faults: FaultParams | None = None) -> None:
        super().__init__(hand, params or SrrsParams(), faults)
        self.model = hand.model if isinstance(hand.model, SrrsModel) else SrrsModel()
        for f, lo, hi in zip(FINGERS, self.model.positions(self.model.open_rad * np.ones(3)),
                             self.model.positions(self.model.closed_rad * np.ones(3)),
                             strict=True):
            j = self.joint[f]
            if not (j.lower <= lo and hi <= j.upper):
                raise ValueError(f"SrrsModel open/closed travel {lo:g}..{hi:g} rad of {f} "
                                 f"lies outside its limits {j.lower:g}..{j.upper:g} rad")
            if j.effort_limit is None or self.params.grasp_current_a > j.effort_limit:
                raise ValueError(f"SrrsParams.grasp_current_a exceeds {f}'s effort limit")
        self.stalls = [StallDetector() for _ in FINGERS]
        self.in_contact = [False, False, False]
        self.slip_watch = Debounce()
        self.held: SrrsHeld | None = None
        self.mass_hint: float | None = None
        self.current_a = self.params.grasp_current_a
        self.task: RotationTask | None = None
        self.cycle_index = 0
        self.step_index = 0
        self.offset_rad = np.zeros(3)
        self.segment_complete = False
        self.segment_end = SegmentEnd()
        self.rotated_rad = 0.0
        self.orientation = np.eye(3)
        #: a compliant rotation cycle's finger tracking (srrs_track)
        self.tracker = CycleTracker()
        #: a rotate request's progress as the hand estimates it (srrs_regrasp)
        self.progress_: RotationProgress | None = None
        self.rotation_more = False
        self.cycle_theta0 = np.zeros(3)
        self.cycle_orientation = np.eye(3)
        self.next_cycle: StagedCheck | None = None

    # -- requests -----------------------------------------------------------------------------
    def plan_grasp(self, values: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        current = float(values.get("grasp_current_a", self.params.grasp_current_a))
        limit = min(self.joint[f].effort_limit or 0.0 for f in FINGERS)
        if not self.params.contact_current_a < current <= limit:
            raise RequestError("grasp", "grasp_current_a", f"{current:g} A must exceed the "
                               f"contact threshold {self.params.contact_current_a:g} A and "
                               f"not the finger limit {limit:g} A")
        return (values.get("object_mass_kg"), current), {}

    def accept_grasp(self, plan: Any) -> None:
        self.mass_hint, self.current_a = plan
        self.held, self.task, self.outcome = None, None, ""
        self.rotated_rad = 0.0
        self.progress_ = None

    # -- setpoints ---------------------------------------------------------------------------
    def _fingers(self, goals: np.ndarray, current_a: float) -> dict[str, Setpoint]:
        return {f: Setpoint(position=float(g), effort=current_a)
                for f, g in zip(FINGERS, goals, strict=True)}

    def _positions(self) -> np.ndarray:
        return np.array([self.value(f, "position") for f in FINGERS])

    def _ramp_all(self, target: float, rate: float, current_a: float) -> dict[str, Setpoint]:
        goals = self.model.positions(np.full(3, target))
        return {f: Setpoint(position=self.ramp(f, float(g), rate), effort=current_a)
                for f, g in zip(FINGERS, goals, strict=True)}

    def _squeeze(self) -> dict[str, Setpoint]:
        assert self.held is not None
        return self._fingers(self.held.goal_rad, self.held.current_a or self.current_a)

    # -- phases ------------------------------------------------------------------------------
    def enter_idle(self) -> None:
        self.anchor(*FINGERS)

    def act_idle(self) -> dict[str, Setpoint]:
        return {}

    def enter_preshape(self) -> None:
        self.anchor(*FINGERS)

    resume_preshape = enter_preshape

    def act_preshape(self) -> dict[str, Setpoint]:
        return self._ramp_all(self.model.open_rad, self.params.finger_open_speed_rad_s,
                              self.params.close_current_a)

    @guard
    def preshape_reached(self) -> tuple[bool, dict[str, Any]]:
        return self._at(self.model.open_rad)

    def _at(self, theta: float) -> tuple[bool, dict[str, Any]]:
        err = np.abs(self._positions() - self.model.positions(np.full(3, theta)))
        return bool(np.all(err <= self.params.reach_tolerance_rad)), {
            "error_rad": err.tolist(), "tolerance_rad": self.params.reach_tolerance_rad}

    def enter_closing(self) -> None:
        self.anchor(*FINGERS)
        for s in self.stalls:
            s.reset()
        self.in_contact = [False, False, False]

    def resume_closing(self) -> None:
        self.anchor(*FINGERS)
        self.carry(*self.stalls)   # contacts found before the hold stay found

    def act_closing(self) -> dict[str, Setpoint]:
        p = self.params
        end = self.model.positions(np.full(3, self.model.closed_rad))
        out = {}
        for i, f in enumerate(FINGERS):
            if not self.in_contact[i]:
                self.ramp(f, float(end[i]), p.finger_close_speed_rad_s)
            out[f] = Setpoint(position=self.setpoint[f], effort=p.close_current_a)
        return out

    @guard
    def contact_detected(self) -> tuple[bool, dict[str, Any]]:
        p = self.params
        pos = self._positions()
        cur = np.array([self.value(f, "effort") for f in FINGERS])
        measured = np.isfinite(pos) & np.isfinite(cur)
        for i, f in enumerate(FINGERS):
            if measured[i] and not self.in_contact[i] and self.stalls[i].update(
                    self.t_s, pos[i], cur[i], p.contact_current_a, p.stall_tolerance_rad,
                    p.contact_dwell_s):
                self.in_contact[i] = True
                self.setpoint[f] = float(pos[i])  # stop this finger's ramp at its contact
        # a read that missed a finger (a timeout) cannot give the contact angles the check
        # is built from: the closing ends on a cycle that measured all three
        return all(self.in_contact) and bool(measured.all()), {
            "contact": list(self.in_contact), "measured": measured.tolist(),
            "current_a": cur.tolist(), "position_rad": pos.tolist(),
            "threshold_a": p.contact_current_a}

    @guard
    def closed_empty(self) -> tuple[bool, dict[str, Any]]:
        end = self.model.positions(np.full(3, self.model.closed_rad))
        pos = self._positions()
        done = [(not c) and abs(p - e) <= self.params.reach_tolerance_rad
                for c, p, e in zip(self.in_contact, pos, end, strict=True)]
        if any(done):
            self.outcome = (f"no object: finger {done.index(True) + 1} closed fully without "
                            "a contact")
        return any(done), {"closed_without_contact": done}

    def enter_checking(self) -> None:
        contact = self._positions()
        goal = self._squeeze_goal(contact)
        grasp = self.model.grasp(contact)
        mass = self.model.object_mass_kg if self.mass_hint is None else self.mass_hint
        check = grasp_check(self.model, grasp, self.current_a, mass, self.params)
        self.held = SrrsHeld(contact, goal, grasp, mass, check)
        self.orientation = np.eye(3)
        self.next_cycle = None

    def act_checking(self) -> dict[str, Setpoint]:
        assert self.held is not None
        if self.in_phase_s() > 0.0:  # one test per cycle, none in the entry cycle
            self.held.check.advance(self.worker)
            self.regrasp_step()     # after a regrasp: the next cycle from this grasp
        return self._squeeze()

    @guard
    def grasp_ok(self) -> tuple[bool, dict[str, Any]]:
        c = self.held.check if self.held else None
        return (c is not None and c.done and c.passed), (c.as_dict() if c else {})

    @guard
    def grasp_rejected(self) -> tuple[bool, dict[str, Any]]:
        c = self.held.check if self.held else None
        bad = c is not None and c.done and not c.passed
        if bad and c is not None:
            self.outcome = f"grasp rejected: {c.summary()}"
            if self.task is not None:
                self.outcome += (f" (regrasp of cycle {self.cycle_index + 1} of "
                                 f"{self.task.cycles})")
        return bad, (c.as_dict() if c else {})

    @guard
    def rotation_pending(self) -> tuple[bool, dict[str, Any]]:
        settled = self.in_phase_s() >= self.params.regrasp_settle_s
        return (settled and self.next_cycle_ready), {
            "cycle": self.cycle_index, "settled": settled,
            **({"progress": self.progress_.as_dict()} if self.progress_ else {})}

    @guard
    def no_rotation_pending(self) -> tuple[bool, dict[str, Any]]:
        return self.task is None, {"cycle": self.cycle_index}

    def resume_checking(self) -> None:
        """After a hold: keep the grasp found before it (a read that missed a finger in
        the thaw cycle would have made its contact angles NaN)."""
        if self.held is None:
            self.enter_checking()

    def enter_holding(self) -> None:
        self.slip_watch.reset()

    def resume_holding(self) -> None:
        self.carry(self.slip_watch)

    def act_holding(self) -> dict[str, Setpoint]:
        held = self.held
        if held is not None and held.current_a is None and \
                self.in_phase_s() >= self.params.regrasp_settle_s:
            # once the holder has let go, hold the object where it is in the position
            # loop: three fingers at one Goal Current do not set its orientation (held so,
            # the first grasp's object rolled 6° about x and -3.7° about z within 0.5 s;
            # held here 0.8° and -0.8°, lock-step)
            self._hold_here(held)
        return self._squeeze()

    @guard
    def contact_lost(self) -> tuple[bool, dict[str, Any]]:
        cur = np.array([self.value(f, "effort") for f in FINGERS])
        lost = bool(np.any(np.abs(cur) < self.params.contact_lost_current_a))
        ok = self.slip_watch.update(self.t_s, lost, self.params.slip_dwell_s)
        if ok:
            self.reason = self.outcome = f"slip: finger currents {np.round(cur, 3).tolist()} A"
        return ok, {"current_a": cur.tolist(), "lost_below_a": self.params.contact_lost_current_a}

    def _squeeze_goal(self, contact: np.ndarray, squeeze_rad: float | None = None
                      ) -> np.ndarray:
        """Goals ``squeeze_rad`` (default the holding squeeze) beyond the contacts, within
        the joint limits."""
        hi = np.array([self.joint[f].upper for f in FINGERS])
        extra = self.params.squeeze_rad if squeeze_rad is None else squeeze_rad
        return np.asarray(np.minimum(contact + extra, hi))

    def enter_regrasp_opening(self) -> None:
        self.anchor(*FINGERS)

    resume_regrasp_opening = enter_regrasp_opening

    def act_regrasp_opening(self) -> dict[str, Setpoint]:
        return self._ramp_all(self.model.open_rad, self.params.finger_open_speed_rad_s,
                              self.params.close_current_a)

    @guard
    def fingers_open(self) -> tuple[bool, dict[str, Any]]:
        return self._at(self.model.open_rad)

    def enter_releasing(self) -> None:
        self.anchor(*FINGERS)
        self.task = None

    resume_releasing = enter_releasing

    def act_releasing(self) -> dict[str, Setpoint]:
        return self._ramp_all(self.model.open_rad, self.params.finger_open_speed_rad_s,
                              self.params.close_current_a)

    @guard
    def open_reached(self) -> tuple[bool, dict[str, Any]]:
        ok, values = self._at(self.model.open_rad)
        if ok:
            self.held = None
        return ok, values

    def enter_safe(self) -> None:
        if self.task is not None:
            self.outcome = (f"rotation abandoned after {math.degrees(self.rotated_rad):.1f}° "
                            "(estimated; safe state)")
        self.task = None

    # -- resume, status ---------------------------------------------------------------------
    def can_resume(self, phase: str) -> tuple[bool, dict[str, Any]]:
        """Held phases resume only if every finger still presses."""
        if phase not in ("checking", "holding", "rotating"):
            return True, {"phase": phase}
        cur = np.array([self.value(f, "effort") for f in FINGERS])
        ok = bool(np.all(np.abs(cur) >= self.params.contact_current_a)) and self.held is not None
        if not ok:
            self.outcome = f"grasp lost during recovery (currents {np.round(cur, 3).tolist()} A)"
        return ok, {"phase": phase, "current_a": cur.tolist()}

    def describe_state(self) -> str:
        if self.state in ("holding", "checking", "rotating") and self.held is not None:
            text = self.held.check.summary()
            if self.task is not None:
                text += (f"; cycle {self.cycle_index + 1} of ~{self.task.cycles}, rotated "
                         f"{math.degrees(self.rotated_rad):.1f}° of "
                         f"{math.degrees(self.task.total_rad):.1f}° (estimated, open loop)")
            return text
        return self.outcome

    def progress(self) -> dict[str, Any]:
        out: dict[str, Any] = {"outcome": self.outcome,
                               "rotated_deg": math.degrees(self.rotated_rad)}
        if self.held is not None:
            out["grasp"] = {"contact_rad": self.held.contact_rad.tolist(),
                            "contacts_mm": np.asarray(self.held.grasp.contacts_mm).tolist(),
                            **self.held.check.as_dict()}
        if self.task is not None:
            out["rotation"] = {"cycle": self.cycle_index, "cycles": self.task.cycles,
                               "step": self.step_index,
                               "target_deg": math.degrees(self.task.total_rad)}
        if self.progress_ is not None:
            out["rotation_estimate"] = self.progress_.as_dict()
        return out
