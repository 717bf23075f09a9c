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
object meanwhile); the later cycles' plans assume the re-grasp lands at the same
motor angles, and a re-grasp further off than ``regrasp_tolerance_rad`` ends the
rotation with a report.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from statemachine import StateChart

from handctl.actuator import Setpoint
from handctl.hands.srrs_model import SrrsModel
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
    plan_task,
)
from handctl.supervisor.srrs_track import CycleTracker


class SrrsSupervisor(SequenceSupervisor[SrrsParams]):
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

    def _request_rotate(self, values: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        if self.resting_state != "holding" or self.held is None:
            raise RequestError("rotate", None, f"no object is held (state {self.state})")
        axis = np.asarray(values["axis"], dtype=float)
        norm = float(np.linalg.norm(axis))
        if not norm > 1e-9:
            raise RequestError("rotate", "axis", "must be a nonzero vector")
        axis = axis / norm
        total = math.radians(values["angle_deg"])
        if abs(total) < 1e-9:
            raise RequestError("rotate", "angle_deg", "a zero rotation has nothing to do")
        cycle_max = math.radians(values.get("max_cycle_deg", self.params.max_cycle_deg))
        theta_now = self.model.theta([self.value(f, "position") for f in FINGERS])
        task = plan_task(self.model, self.hand, self.params, self.held.grasp, axis, total,
                         cycle_max, self.orientation.copy(), theta_now, self.current_a,
                         self.held.mass_kg)
        segments, paths = task.segments, task.paths

        def apply() -> None:
            if self.state != "holding":
                self._drop("rotate")
                return
            settle = self.params.regrasp_settle_s
            if self.in_phase_s() < settle:
                # the holder (the operator, the bulb's socket) lets go once the squeeze
                # has built up; turning before fights it and the fingers slip
                self._wait("rotate", f"the grip settles ({settle:g} s in holding)")
                return
            self.task, self.cycle_index, self.rotated_rad = task, 0, 0.0
            self.fire("rotate", {"axis": axis.tolist(), "angle_deg": math.degrees(total),
                                 "cycles": task.cycles}, "rotate requested")
        regrasp = ({"regrasps": f"the hand opens {task.cycles - 1} time(s) between cycles: "
                               "the object must be held meanwhile (a socket)"}
                   if task.cycles > 1 else {})
        return apply, {"cycles": task.cycles, **regrasp,
                       "cycle_deg": [math.degrees(s) for s in segments],
                       "steps": [len(p) - 1 for p in paths],
                       "open_loop": ("motor angles of the compliant grasp's statics, tracked; "
                                     "the object's pose is not measured"
                                     if task.goals else
                                     "rotation by inverse kinematics, not measured")}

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

    def act_checking(self) -> dict[str, Setpoint]:
        assert self.held is not None
        if self.in_phase_s() > 0.0:  # one test per cycle, none in the entry cycle
            self.held.check.advance()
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
        t = self.task
        settled = self.in_phase_s() >= self.params.regrasp_settle_s
        return (t is not None and self.cycle_index < t.cycles and settled), {
            "cycle": self.cycle_index, "settled": settled}

    @guard
    def no_rotation_pending(self) -> tuple[bool, dict[str, Any]]:
        t = self.task
        return (t is None or self.cycle_index >= t.cycles), {"cycle": self.cycle_index}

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
        return self._squeeze()

    @guard
    def contact_lost(self) -> tuple[bool, dict[str, Any]]:
        cur = np.array([self.value(f, "effort") for f in FINGERS])
        lost = bool(np.any(np.abs(cur) < self.params.contact_lost_current_a))
        ok = self.slip_watch.update(self.t_s, lost, self.params.slip_dwell_s)
        if ok:
            self.reason = self.outcome = f"slip: finger currents {np.round(cur, 3).tolist()} A"
        return ok, {"current_a": cur.tolist(), "lost_below_a": self.params.contact_lost_current_a}

    # rotating ------------------------------------------------------------------------------
    def enter_rotating(self) -> None:
        self.slip_watch.reset()
        self.step_index, self.segment_complete = 0, False
        self.segment_end.reset()
        t, held = self.task, self.held
        if t is None or held is None or self.cycle_index >= t.cycles:
            return
        path = t.paths[self.cycle_index]
        here = self.model.theta(held.contact_rad)
        self.offset_rad = here - path[0]
        if self.model.compliance is not None:
            cur = np.array([self.value(f, "effort") for f in FINGERS])
            self.tracker.start(self.t_s, self.model.theta(self._positions()),
                               np.where(np.isfinite(cur), cur, self.current_a),
                               self._amps_per_rad())
        if self.cycle_index > 0 and float(np.max(np.abs(self.offset_rad))) > \
                self.params.regrasp_tolerance_rad:
            self.outcome = (f"rotation stopped after {self.cycle_index} of {t.cycles} cycles "
                            f"({math.degrees(self.rotated_rad):.1f}°): the regrasp landed "
                            f"{float(np.max(np.abs(self.offset_rad))):.3f} rad from the "
                            f"planned grasp; request rotate again")
            self.task = None

    def resume_rotating(self) -> None:
        self.carry(self.slip_watch)
        if self.task is None or self.segment_complete:
            return
        path = self.task.paths[self.cycle_index] + self.offset_rad
        here = self.model.theta(self._positions())
        self.step_index = int(np.argmin(np.max(np.abs(path - here), axis=1)))
        self.segment_end.reset()

    @property
    def rotate_timeout_s(self) -> float:
        """This cycle's planned duration plus the margin, s."""
        p = self.params
        t = self.task
        steps = 0 if t is None else len(t.paths[min(self.cycle_index, t.cycles - 1)]) - 1
        return steps * p.rotation_step_rad / p.rotation_speed_rad_s + p.rotate_margin_s

    def act_rotating(self) -> dict[str, Setpoint]:
        t = self.task
        if t is None or self.segment_complete:
            return self._squeeze()
        p = self.params
        path = t.paths[self.cycle_index] + self.offset_rad
        due = min(len(path) - 1, int(self.in_phase_s() * p.rotation_speed_rad_s
                                     / p.rotation_step_rad) + 1)
        here = self.model.theta(self._positions())
        # the waypoints the fingers are led along: a tracked (compliant) plan's own motor
        # angles, which differ from the rigid IK path by the grasp's compliance (by more
        # than max_lead_rad near the end of a 10° turn: the path then never advanced and
        # the rotation timed out); otherwise the IK path
        ways = (self.tracker.theta0 + np.asarray(t.goals[self.cycle_index])) if t.goals \
            else path
        while self.step_index < due and float(np.max(np.abs(
                ways[self.step_index + 1] - here))) <= p.max_lead_rad:
            self.step_index += 1
        contact = self.model.positions(path[self.step_index])
        at_end = self.segment_end.done(self.t_s, path, here,
                                       self.step_index == len(path) - 1, p)
        if t.goals:
            lo = np.array([self.joint[f].lower for f in FINGERS])
            hi = np.array([self.joint[f].upper for f in FINGERS])
            goal = np.clip(self.model.positions(self.tracker.goals(
                self.t_s, t.goals[self.cycle_index][self.step_index], here,
                self._amps_per_rad(), p)), lo, hi)
            at_end = self.segment_end.tracked(self.t_s, self.tracker.error,
                                              self.step_index == len(path) - 1, p)
        else:
            # the goal presses only rotate_squeeze_rad beyond the IK contact: position
            # control (a saturated squeeze would leave the orientation to the torque balance)
            goal = self._squeeze_goal(contact, p.rotate_squeeze_rad)
        if at_end and self.held is not None:
            self.segment_complete = True
            self.rotated_rad += t.segments[self.cycle_index]
            self.cycle_index += 1
            self.held.contact_rad = contact.copy()
            # the rotated object is held where the IK put it (the torque-mode squeeze
            # would let the three equal torques turn it back)
            self.held.goal_rad = goal
            self.held.current_a = max(self.current_a, p.rotate_current_a)
        return self._fingers(goal, max(self.current_a, p.rotate_current_a))

    def _amps_per_rad(self) -> float:
        """The servos' position gain, A/rad (from the profile's grasp compliance)."""
        comp = self.model.compliance
        assert comp is not None
        return comp.servo_nm_per_rad / self.model.torque_per_amp_nm

    def _squeeze_goal(self, contact: np.ndarray, squeeze_rad: float | None = None
                      ) -> np.ndarray:
        """Goals ``squeeze_rad`` (default the holding squeeze) beyond the contacts, within
        the joint limits."""
        hi = np.array([self.joint[f].upper for f in FINGERS])
        extra = self.params.squeeze_rad if squeeze_rad is None else squeeze_rad
        return np.asarray(np.minimum(contact + extra, hi))

    @guard
    def segment_done_more_left(self) -> tuple[bool, dict[str, Any]]:
        t = self.task
        ok = self.segment_complete and t is not None and self.cycle_index < t.cycles
        return ok, {"cycle": self.cycle_index, "rotated_deg": math.degrees(self.rotated_rad)}

    @guard
    def last_segment_done(self) -> tuple[bool, dict[str, Any]]:
        t = self.task
        ok = t is None or (self.segment_complete and self.cycle_index >= t.cycles)
        if ok and t is not None:
            self.outcome = (f"rotated {math.degrees(self.rotated_rad):.1f}° in {t.cycles} "
                            "cycle(s), open loop (commanded, not measured)")
            if self.segment_end.short_rad > 0.0:
                self.outcome += (f"; the fingers ended {self.segment_end.short_rad:.3f} rad "
                                 "from the planned angles")
            self.task = None
        return ok, {"rotated_deg": math.degrees(self.rotated_rad)}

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
                            "(safe state)")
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
                text += (f"; cycle {self.cycle_index + 1} of {self.task.cycles}, rotated "
                         f"{math.degrees(self.rotated_rad):.1f}° of "
                         f"{math.degrees(self.task.total_rad):.1f}° (open loop)")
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
        return out
