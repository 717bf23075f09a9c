"""The RUTH gripper's grasp sequence (seed 003): grasp by tendon current, move on the map.

Open (pre-shape the palm, tendon to open) → close the tendon in
current-based position mode until the current reaches the contact
threshold with the tendon at a standstill (grasp detected) → check the
grasp (Edwards's stability test and finite-friction closure on the contact
model of :class:`~handctl.hands.ruth_model.RuthModel`, one test per cycle)
→ hold → on ``move_to``, move the object along the equal-step joint path
planned on the manipulation map (k-d tree, Algorithm 2) → release.

Setpoints: the tendon always as ``Setpoint(position, effort=current_A)``
(mode 5: the position goal with the Goal Current as its limit); the palm
cranks as positions. While holding, the tendon's goal lies ``squeeze_rad``
beyond the contact so the servo presses at the grasp current; a slipping or
lost object lets the tendon wind on or its current drop, which is the slip
test.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from statemachine import StateChart

from handctl.actuator import Setpoint
from handctl.errors import LimitError
from handctl.hands.ruth_model import RuthModel
from handctl.supervisor.params import FaultParams
from handctl.supervisor.phases import HandSpec, guard
from handctl.supervisor.requests import RequestError
from handctl.supervisor.ruth_chart import (
    PALM,
    TENDON,
    RuthChart,
    RuthGrasp,
    RuthMove,
    RuthParams,
    grasp_check,
    plan_move,
)
from handctl.supervisor.sequence import SequenceSupervisor
from handctl.supervisor.signals import Debounce, StallDetector


class RuthSupervisor(SequenceSupervisor[RuthParams]):
    """Supervisor of the RUTH gripper (joints ``palm_left``, ``palm_right``, ``tendon``)."""

    hand_name: ClassVar[str] = "ruth"
    chart_class: ClassVar[type[StateChart]] = RuthChart
    required_joints: ClassVar[tuple[str, ...]] = (*PALM, TENDON)

    def __init__(self, hand: HandSpec, params: RuthParams | None = None,
                 faults: FaultParams | None = None) -> None:
        super().__init__(hand, params or RuthParams(), faults)
        model = hand.model if isinstance(hand.model, RuthModel) else RuthModel()
        self.model = model
        t = self.joint[TENDON]
        for name in ("tendon_open_rad", "tendon_closed_rad"):
            value = getattr(model, name)
            if not t.lower <= value <= t.upper:
                raise ValueError(f"RuthModel.{name} = {value:g} rad lies outside the tendon "
                                 f"joint's limits {t.lower:g}..{t.upper:g} rad")
        for name in ("close_current_a", "grasp_current_a"):
            value = getattr(self.params, name)
            if t.effort_limit is None or value > t.effort_limit:
                raise ValueError(f"RuthParams.{name} = {value:g} A exceeds the tendon's "
                                 f"effort limit {t.effort_limit} A")
        self.stall = StallDetector()
        self.slip_watch = Debounce()
        self.grasp: RuthGrasp | None = None
        self.palm_target: tuple[float, float] | None = None
        self.radius_hint_mm: float | None = None
        self.current_a = self.params.grasp_current_a
        self.move: RuthMove | None = None
        self.path_index = 0
        _ = model.manipulation_map  # build the map now, not in a control cycle

    # -- requests -----------------------------------------------------------------------------
    def plan_grasp(self, values: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        """Check the pre-shape angles and the grasp current; test the expected grasp."""
        palm = None
        if "palm_deg" in values:
            palm = tuple(math.radians(v) for v in values["palm_deg"])
            try:
                self.hand.check({PALM[0]: Setpoint(position=palm[0]),
                                 PALM[1]: Setpoint(position=palm[1])})
                self.model.pose(*palm)
            except (LimitError, ValueError) as exc:
                raise RequestError("grasp", "palm_deg", str(exc)) from None
        current = float(values.get("grasp_current_a", self.params.grasp_current_a))
        limit = self.joint[TENDON].effort_limit or 0.0
        if not self.params.contact_current_a < current <= limit:
            raise RequestError("grasp", "grasp_current_a", f"{current:g} A must exceed the "
                               f"contact threshold {self.params.contact_current_a:g} A and "
                               f"not the tendon limit {limit:g} A")
        reply: dict[str, Any] = {}
        radius = values.get("object_radius_mm")
        if palm is not None and radius is not None:
            check = grasp_check(self.model, palm[0], palm[1], float(radius),
                                self.params.min_closure_margin).run_all()
            if not check.passed:
                raise RequestError("grasp", "palm_deg", f"the expected grasp fails the "
                                   f"check: {check.summary()}")
            reply["expected_grasp"] = check.as_dict()
        return (palm, radius, current), reply

    def accept_grasp(self, plan: Any) -> None:
        """Store the validated pre-shape, radius hint and current for this grasp."""
        self.palm_target, self.radius_hint_mm, self.current_a = plan
        self.grasp = None
        self.move = None
        self.outcome = ""

    def _request_move_to(self, values: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        if self.resting_state != "holding" or self.grasp is None or self.obs is None:
            raise RequestError("move_to", None, f"no object is held (state {self.state})")
        if "pose" not in values:
            raise RequestError("move_to", "pose", "required parameter missing")
        x, y, phi_deg = values["pose"]
        move = plan_move(self.model, self.hand, self.params, self.grasp.radius_mm,
                         self._palm_now(), (x, y, phi_deg))
        plan, steps = move.plan, len(move.plan.path_rad) - 1

        def apply() -> None:
            if self.state != "holding":
                self._drop("move_to")
                return
            self.move = move
            self.fire("move", {"pose": [x, y, phi_deg], "steps": steps}, "move_to requested")
        reply = {"planned_pose": [float(plan.planned_pose[0]), float(plan.planned_pose[1]),
                                  math.degrees(float(plan.planned_pose[2]))],
                 "pose_error": [float(plan.pose_error[0]), float(plan.pose_error[1]),
                                math.degrees(float(plan.pose_error[2]))],
                 "steps": steps, "duration_s": move.duration_s,
                 "final_deg": [math.degrees(float(v)) for v in plan.final_rad]}
        return apply, reply

    # -- setpoints --------------------------------------------------------------------------
    def _tendon(self, position: float, current_a: float) -> Setpoint:
        return Setpoint(position=position, effort=current_a)

    def _palm_hold(self) -> dict[str, Setpoint]:
        return {j: Setpoint(position=self.setpoint[j]) for j in PALM if j in self.setpoint}

    def _squeeze(self) -> dict[str, Setpoint]:
        assert self.grasp is not None
        return {TENDON: self._tendon(self.grasp.goal_rad, self.current_a)}

    # -- phases ---------------------------------------------------------------------------
    def enter_idle(self) -> None:
        self.anchor(*PALM, TENDON)

    def act_idle(self) -> dict[str, Setpoint]:
        return {}

    def enter_preshape(self) -> None:
        self.anchor(*PALM, TENDON)

    def act_preshape(self) -> dict[str, Setpoint]:
        p = self.params
        out = {TENDON: self._tendon(self.ramp(TENDON, self.model.tendon_open_rad,
                                              p.tendon_open_speed_rad_s), p.close_current_a)}
        if self.palm_target is not None:
            for j, target in zip(PALM, self.palm_target, strict=True):
                out[j] = Setpoint(position=self.ramp(j, target, p.palm_preshape_speed_rad_s))
        return out

    @guard
    def preshape_reached(self) -> tuple[bool, dict[str, Any]]:
        targets = {TENDON: self.model.tendon_open_rad}
        if self.palm_target is not None:
            targets.update(zip(PALM, self.palm_target, strict=True))
        errors = {j: abs(self.value(j, "position") - t) for j, t in targets.items()}
        ok = all(e <= self.params.reach_tolerance_rad for e in errors.values())
        return ok, {"error_rad": errors, "tolerance_rad": self.params.reach_tolerance_rad}

    resume_preshape = enter_preshape

    def enter_closing(self) -> None:
        self.anchor(*PALM, TENDON)
        self.stall.reset()

    def resume_closing(self) -> None:
        self.anchor(*PALM, TENDON)
        self.carry(self.stall)

    def act_closing(self) -> dict[str, Setpoint]:
        p = self.params
        goal = self.ramp(TENDON, self.model.tendon_closed_rad, p.tendon_close_speed_rad_s)
        return {TENDON: self._tendon(goal, p.close_current_a), **self._palm_hold()}

    @guard
    def contact_detected(self) -> tuple[bool, dict[str, Any]]:
        p = self.params
        pos, cur = self.value(TENDON, "position"), self.value(TENDON, "effort")
        ok = self.stall.update(self.t_s, pos, cur, p.contact_current_a, p.stall_tolerance_rad,
                               p.contact_dwell_s)
        return ok, {"tendon_rad": pos, "current_a": cur, "threshold_a": p.contact_current_a,
                    "still_s": self.stall.held_s(self.t_s), "dwell_s": p.contact_dwell_s}

    @guard
    def closed_empty(self) -> tuple[bool, dict[str, Any]]:
        pos = self.value(TENDON, "position")
        end = self.model.tendon_closed_rad
        ok = abs(pos - end) <= self.params.reach_tolerance_rad and not self.contact_detected()
        if ok:
            self.outcome = "no object: the tendon closed fully without a contact"
        return ok, {"tendon_rad": pos, "closed_rad": end}

    def _palm_now(self) -> tuple[float, float]:
        """The palm cranks (θ1, θ2), rad: measured, or where they are held when this
        cycle's read did not reach them (a sync read stops at the first silent servo
        and leaves NaN); the kinematics must never see NaN."""
        out = []
        for j in PALM:
            v = self.value(j, "position")
            out.append(v if math.isfinite(v) else self.setpoint.get(j, math.nan))
        return out[0], out[1]

    def enter_checking(self) -> None:
        t1, t2 = self._palm_now()
        contact = self.value(TENDON, "position")
        if not math.isfinite(contact):  # this cycle's read missed the tendon
            contact = self.stall.reference
        radius = (self.radius_hint_mm if self.radius_hint_mm is not None
                  else self.model.object_radius_mm(t1, t2, contact))
        joint = self.joint[TENDON]
        goal = contact + self.model.closing_sign * self.params.squeeze_rad
        self.grasp = RuthGrasp(contact, min(max(goal, joint.lower), joint.upper), radius,
                               grasp_check(self.model, t1, t2, radius,
                                           self.params.min_closure_margin))

    def resume_checking(self) -> None:
        """After a hold: the contact was found before it; keep that grasp and its check
        (recomputing it from a read that missed the tendon gave a NaN holding goal)."""
        if self.grasp is None:
            self.enter_checking()

    def act_checking(self) -> dict[str, Setpoint]:
        assert self.grasp is not None
        if self.in_phase_s() > 0.0:  # one test per cycle, none in the entry cycle
            self.grasp.check.advance(self.worker)
        return {**self._squeeze(), **self._palm_hold()}

    @guard
    def grasp_ok(self) -> tuple[bool, dict[str, Any]]:
        check = self.grasp.check if self.grasp is not None else None
        ok = check is not None and check.done and check.passed
        return ok, check.as_dict() if check is not None else {}

    @guard
    def grasp_rejected(self) -> tuple[bool, dict[str, Any]]:
        check = self.grasp.check if self.grasp is not None else None
        bad = check is not None and check.done and not check.passed
        if bad and check is not None:
            self.outcome = f"grasp rejected: {check.summary()}"
        return bad, check.as_dict() if check is not None else {}

    def enter_holding(self) -> None:
        self.slip_watch.reset()
        self.anchor(*PALM)

    def resume_holding(self) -> None:
        self.anchor(*PALM)
        self.carry(self.slip_watch)

    def act_holding(self) -> dict[str, Setpoint]:
        return {**self._squeeze(), **self._palm_hold()}

    @guard
    def contact_lost(self) -> tuple[bool, dict[str, Any]]:
        p = self.params
        g = self.grasp
        pos, cur = self.value(TENDON, "position"), self.value(TENDON, "effort")
        past = math.nan if g is None else (pos - g.contact_rad) * self.model.closing_sign
        lost = abs(cur) < p.contact_lost_current_a or past > p.slip_tolerance_rad
        ok = self.slip_watch.update(self.t_s, bool(lost), p.slip_dwell_s)
        if ok:
            self.reason = self.outcome = (f"slip: tendon current {cur:.3f} A, "
                                          f"{past:.3f} rad past the contact")
        return ok, {"current_a": cur, "lost_below_a": p.contact_lost_current_a,
                    "past_contact_rad": past, "slip_tolerance_rad": p.slip_tolerance_rad}

    def enter_manipulating(self) -> None:
        self.slip_watch.reset()
        self.path_index = 0

    def resume_manipulating(self) -> None:
        self.carry(self.slip_watch)
        if self.move is None:
            return
        path = self.move.plan.path_rad
        here = np.array([self.value(j, "position") for j in PALM])
        if not np.isfinite(here).all():
            # this cycle's read missed the palm: keep the waypoint (argmin over NaN is 0,
            # which sent the palm back to the path's start on every such resume)
            return
        self.path_index = int(np.argmin(np.max(np.abs(path - here), axis=1)))

    @property
    def manipulate_timeout_s(self) -> float:
        """Planned path duration plus the margin, s."""
        return (self.move.duration_s if self.move else 0.0) + self.params.manipulate_margin_s

    def act_manipulating(self) -> dict[str, Setpoint]:
        if self.move is None:
            return {**self._squeeze(), **self._palm_hold()}
        path = self.move.plan.path_rad
        per_step_s = self.params.path_step_rad / self.params.palm_speed_rad_s
        due = min(len(path) - 1, int(self.in_phase_s() / per_step_s) + 1)
        here = np.array([self.value(j, "position") for j in PALM])
        while self.path_index < due and float(np.max(np.abs(
                path[self.path_index + 1] - here))) <= self.params.max_lead_rad:
            self.path_index += 1
        for j, v in zip(PALM, path[self.path_index], strict=True):
            self.setpoint[j] = float(v)
        return {**self._squeeze(), **self._palm_hold()}

    @guard
    def path_done(self) -> tuple[bool, dict[str, Any]]:
        if self.move is None:
            return True, {"plan": "discarded after a fault"}
        path = self.move.plan.path_rad
        err = float(np.max(np.abs(path[-1] - [self.value(j, "position") for j in PALM])))
        ok = self.path_index == len(path) - 1 and err <= self.params.reach_tolerance_rad
        if ok:
            self.move = None
        return ok, {"index": self.path_index, "steps": len(path) - 1, "error_rad": err}

    def enter_releasing(self) -> None:
        self.anchor(*PALM, TENDON)
        self.move = None

    resume_releasing = enter_releasing

    def act_releasing(self) -> dict[str, Setpoint]:
        p = self.params
        goal = self.ramp(TENDON, self.model.tendon_open_rad, p.tendon_open_speed_rad_s)
        return {TENDON: self._tendon(goal, p.close_current_a), **self._palm_hold()}

    @guard
    def open_reached(self) -> tuple[bool, dict[str, Any]]:
        err = abs(self.value(TENDON, "position") - self.model.tendon_open_rad)
        ok = err <= self.params.reach_tolerance_rad
        if ok:
            self.grasp = None
        return ok, {"error_rad": err}

    def enter_fault_hold(self) -> None:
        self.move = None if self.hold_cause == "sequence" else self.move

    def enter_safe(self) -> None:
        self.move = None  # torque may have gone: never continue a path after the safe state

    # -- resume, status ---------------------------------------------------------------------
    def can_resume(self, phase: str) -> tuple[bool, dict[str, Any]]:
        """Held phases resume only if the tendon still presses (the grasp survived)."""
        if phase not in ("checking", "holding", "manipulating"):
            return True, {"phase": phase}
        cur = self.value(TENDON, "effort")
        ok = abs(cur) >= self.params.contact_current_a and self.grasp is not None
        if not ok:
            self.outcome = f"grasp lost during recovery (tendon current {cur:.3f} A)"
        return ok, {"phase": phase, "current_a": cur}

    def describe_state(self) -> str:
        cur = self.value(TENDON, "effort") if self.obs else math.nan
        g = self.grasp
        if self.state in ("holding", "manipulating", "checking") and g is not None:
            text = f"grasp r~{g.radius_mm:.0f} mm, tendon {cur:.2f} A; {g.check.summary()}"
            if self.state == "manipulating" and self.move is not None:
                text += f"; waypoint {self.path_index}/{len(self.move.plan.path_rad) - 1}"
            return text
        if self.state == "closing":
            return f"tendon current {cur:.2f} A (contact at {self.params.contact_current_a:g} A)"
        return self.outcome

    def progress(self) -> dict[str, Any]:
        out: dict[str, Any] = {"outcome": self.outcome}
        if self.grasp is not None:
            out["grasp"] = {"contact_rad": self.grasp.contact_rad,
                            "radius_mm": self.grasp.radius_mm, **self.grasp.check.as_dict()}
        if self.move is not None:
            out["path"] = {"index": self.path_index,
                           "steps": len(self.move.plan.path_rad) - 1,
                           "planned_pose": self.move.plan.planned_pose.tolist()}
        return out
