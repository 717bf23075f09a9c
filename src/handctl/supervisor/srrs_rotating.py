"""The 3-RRS hand's rotation: the ``rotate`` request and the rotating phase.

A mixin of :class:`~handctl.supervisor.srrs.SrrsSupervisor` (split out to keep
one job per module; the module docstring there says how a rotation is planned,
tracked and cut into regrasp cycles). The request plans in the caller's thread
and returns the ``apply`` the next step runs; the phase leads the fingers along
the cycle's path and reports when the cycle has ended.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from handctl.actuator import Joint, Setpoint
from handctl.hands.srrs_model import SrrsModel
from handctl.supervisor.checks import StagedCheck
from handctl.supervisor.phases import HandSpec, guard
from handctl.supervisor.requests import RequestError
from handctl.supervisor.signals import Debounce
from handctl.supervisor.srrs_chart import FINGERS, SrrsParams
from handctl.supervisor.srrs_plan import RotationTask, SegmentEnd, SrrsHeld, fit_cycle, plan_task
from handctl.supervisor.srrs_regrasp import RotationProgress, estimated_turn
from handctl.supervisor.srrs_track import CycleTracker


class RotatingPhase:
    """The rotate request and the rotating phase (see the module docstring)."""

    # provided by SrrsSupervisor and SequenceSupervisor
    _guard_cache: dict[str, bool]
    _guard_values: dict[str, dict[str, Any]]
    model: SrrsModel
    params: SrrsParams
    hand: HandSpec
    joint: dict[str, Joint]
    held: SrrsHeld | None
    task: RotationTask | None
    cycle_index: int
    step_index: int
    offset_rad: np.ndarray
    segment_complete: bool
    segment_end: SegmentEnd
    rotated_rad: float
    orientation: np.ndarray
    tracker: CycleTracker
    progress_: RotationProgress | None
    #: the cycle that just ended leaves more to do (a regrasp follows)
    rotation_more: bool
    #: θ1 and orientation (since the grasp) the present cycle started from
    cycle_theta0: np.ndarray
    cycle_orientation: np.ndarray
    #: after a regrasp: the next cycle's plan from the grasp found (None: not started)
    next_cycle: StagedCheck | None
    worker: Any
    slip_watch: Debounce
    current_a: float
    t_s: float
    outcome: str

    if TYPE_CHECKING:
        @property
        def state(self) -> str: ...
        @property
        def resting_state(self) -> str: ...
        def value(self, joint: str, what: Any) -> float: ...
        def in_phase_s(self, phase: str | None = None) -> float: ...
        def fire(self, event: str, values: dict[str, Any] | None = None,
                 message: str = "") -> None: ...
        def carry(self, *detectors: Any) -> None: ...
        def _drop(self, method: str) -> None: ...
        def _wait(self, method: str, why: str) -> None: ...
        def _positions(self) -> np.ndarray: ...
        def _fingers(self, goals: np.ndarray, current_a: float) -> dict[str, Setpoint]: ...
        def _squeeze(self) -> dict[str, Setpoint]: ...
        def _squeeze_goal(self, contact: np.ndarray, squeeze_rad: float | None = None
                          ) -> np.ndarray: ...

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
            # a rotation planned in one grasp never opens the hand: its reply did not ask
            # for a socket, and without one an opened hand drops the object
            self.progress_ = RotationProgress(axis, total, regrasps=task.cycles > 1)
            self.fire("rotate", {"axis": axis.tolist(), "angle_deg": math.degrees(total),
                                 "cycles": task.cycles}, "rotate requested")
        regrasp = ({"regrasps": f"the hand opens {task.cycles - 1} time(s) between cycles: "
                               "the object must be held meanwhile (a socket); each cycle "
                               "after a regrasp is planned again from the grasp found, so "
                               "the count is a preview"}
                   if task.cycles > 1 else {})
        return apply, {"cycles": task.cycles, **regrasp,
                       "cycle_deg": [math.degrees(s) for s in segments],
                       "steps": [len(p) - 1 for p in paths],
                       "open_loop": ("motor angles of the compliant grasp's statics, tracked; "
                                     "the object's pose is not measured"
                                     if task.goals else
                                     "rotation by inverse kinematics, not measured")}

    # -- the rotating phase ----------------------------------------------------------------
    def enter_rotating(self) -> None:
        self.slip_watch.reset()
        self.next_cycle = None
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
        self.cycle_theta0 = self.model.theta(self._positions())
        self.cycle_orientation = self.orientation.copy() if self.cycle_index == 0 else np.eye(3)
        if self.progress_ is not None:
            self.progress_.remaining_at_start.append(abs(self.progress_.remaining_rad))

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
            self._cycle_ended(t, here)
            self.held.contact_rad = contact.copy()
            # the rotated object is held where the IK put it (the torque-mode squeeze
            # would let the three equal torques turn it back)
            self.held.goal_rad = goal
            self.held.current_a = max(self.current_a, p.rotate_current_a)
        return self._fingers(goal, max(self.current_a, p.rotate_current_a))

    def _cycle_ended(self, t: RotationTask, here: np.ndarray) -> None:
        """Book the cycle just ended (its rotation as the motors give it) and decide
        whether a regrasp follows: not once the estimate has reached the request, nor
        after ``max_cycles``."""
        commanded = t.segments[self.cycle_index]
        held, prog = self.held, self.progress_
        assert held is not None and prog is not None  # a task always has its progress
        turn = estimated_turn(self.model, held.grasp, self.cycle_orientation,
                              self.cycle_theta0, here)
        prog.add("cycle", commanded, turn)
        self.rotated_rad = prog.rotated_rad
        self.cycle_index += 1
        if not prog.regrasps:
            self.rotation_more = self.cycle_index < t.cycles
            return
        done = prog.done(self.params.finish_tolerance_rad)
        self.rotation_more = not done and self.cycle_index < self.params.max_cycles
        if not done and not self.rotation_more:
            self.outcome = (f"rotation stopped after max_cycles {self.params.max_cycles}: "
                            f"{prog.summary()}; request rotate again")

    def _amps_per_rad(self) -> float:
        """The servos' position gain, A/rad (from the profile's grasp compliance)."""
        comp = self.model.compliance
        assert comp is not None
        return comp.servo_nm_per_rad / self.model.torque_per_amp_nm

    @guard
    def segment_done_more_left(self) -> tuple[bool, dict[str, Any]]:
        t = self.task
        ok = self.segment_complete and t is not None and self.rotation_more
        return ok, {"cycle": self.cycle_index, "rotated_deg": math.degrees(self.rotated_rad)}

    @guard
    def last_segment_done(self) -> tuple[bool, dict[str, Any]]:
        t = self.task
        ok = t is None or (self.segment_complete and not self.rotation_more)
        if ok and t is not None:
            prog = self.progress_
            assert prog is not None  # a task always has its progress
            if not prog.regrasps or prog.done(self.params.finish_tolerance_rad):
                self.outcome = self.rotation_report()
            if self.segment_end.short_rad > 0.0:
                self.outcome += (f"; the fingers ended {self.segment_end.short_rad:.3f} rad "
                                 "from the planned angles")
            self.task = None
        return ok, {"rotated_deg": math.degrees(self.rotated_rad)}

    def rotation_report(self) -> str:
        """The outcome of a rotation that reached its angle (the hand's estimate)."""
        prog = self.progress_
        assert prog is not None  # only for a task, which always has its progress
        if prog.cycles <= 1 and not prog.part("regrasp"):
            return (f"rotated {math.degrees(self.rotated_rad):.1f}° in "
                    f"{self.cycle_index} cycle(s), open loop (from the motor angles, not "
                    "measured)")
        return (f"rotated {math.degrees(self.rotated_rad):.1f}° in {prog.cycles} cycle(s), "
                f"open loop: {prog.summary()} (from the motor angles, not measured)")

    # -- after a regrasp (the checking phase) ------------------------------------------------
    def regrasp_step(self) -> None:
        """In checking after a regrasp, once the grasp has passed its check and settled
        (``regrasp_settle_s``: the socket has let go): book the object's turn since the
        contact (the squeeze, the let-go), then plan the next cycle from the grasp found
        — one cycle of what is left, on the worker — or end the rotation: reached, not
        progressing, or no rotation fits this grasp (the reason in the outcome)."""
        t, held, prog = self.task, self.held, self.progress_
        if t is None or held is None or self.cycle_index == 0:
            return
        assert prog is not None  # a task always has its progress
        if self.next_cycle is None:
            if not (held.check.done and held.check.passed) or \
                    self.in_phase_s() < self.params.regrasp_settle_s:
                return
            turn = estimated_turn(self.model, held.grasp, np.eye(3),
                                  self.model.theta(held.contact_rad),
                                  self.model.theta(self._positions()))
            self._hold_here(held)
            prog.add("regrasp", 0.0, turn)
            self.rotated_rad = prog.rotated_rad
            if prog.done(self.params.finish_tolerance_rad):
                self._end_rotation(self.rotation_report())
                return
            if prog.stalled():
                self._end_rotation(
                    f"rotation stopped after {self.cycle_index} cycle(s): the regrasps "
                    f"turn the object back as far as a cycle turns it ({prog.summary()})")
                return
            remaining = prog.remaining_rad
            self.next_cycle = StagedCheck([("plan_cycle", lambda: self._plan_next(remaining))])
        self.next_cycle.advance(self.worker)
        if not self.next_cycle.done:
            return
        ok, value = self.next_cycle.results.get("plan_cycle", (False, None))
        if not (ok and self.next_cycle.passed):
            self._end_rotation(f"rotation stopped after {self.cycle_index} cycle(s): "
                               f"{self.next_cycle.error or value}")
            return
        k = self.cycle_index
        seg, path, goals, later = value   # the plan may come from the worker cycles later
        self.task = dataclasses.replace(
            t, segments=t.segments[:k] + (seg,) * (1 + later),
            paths=t.paths[:k] + (path,) * (1 + later),
            goals=(t.goals[:k] + (goals,) * (1 + later)) if goals is not None else (),
            grasp_theta=np.asarray(held.grasp.theta1_grasp_rad, dtype=float).copy())

    def _plan_next(self, remaining_rad: float) -> tuple[bool, Any]:
        """One cycle of ``remaining_rad`` about the task's axis from the regrasp's grasp
        (runs on the worker): (signed angle, θ1 path, goal increments, cycles left after
        it)."""
        t, held = self.task, self.held
        assert t is not None and held is not None
        sign = math.copysign(1.0, remaining_rad)
        want = min(t.cycle_max_rad, abs(remaining_rad))
        angle, path, goals = fit_cycle(self.model, self.hand, self.params, held.grasp, t.axis,
                                       sign, want, np.eye(3),
                                       np.asarray(held.grasp.theta1_grasp_rad, dtype=float),
                                       self.current_a, mass_kg=held.mass_kg)
        later = max(0, math.ceil((abs(remaining_rad) - angle) / angle - 1e-9))
        return True, (sign * angle, path, goals, later)

    def _hold_here(self, held: SrrsHeld) -> None:
        """Hold the regrasped object where it is in the position loop (bumpless: goals that
        ask for the current each finger presses with; limit ``rotate_current_a``). Why:
        once the socket has let go, three fingers saturated at one Goal Current do not
        set the orientation: with the rotation stopped after a regrasp the object rolled
        8° about x within 0.3 s (lock-step). Without the servos' gain (no compliance
        model) the squeeze is kept."""
        if self.model.compliance is None:
            return
        pos = self._positions()
        cur = np.array([self.value(f, "effort") for f in FINGERS])
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(cur))):
            return
        hi = np.array([self.joint[f].upper for f in FINGERS])
        lo = np.array([self.joint[f].lower for f in FINGERS])
        held.goal_rad = np.clip(pos + cur / self._amps_per_rad(), lo, hi)
        held.current_a = max(self.current_a, self.params.rotate_current_a)

    def _end_rotation(self, outcome: str) -> None:
        """End a large rotation in checking: the grasp is held, the outcome says why."""
        self.outcome = outcome
        self.task = None
        self.next_cycle = None

    @property
    def next_cycle_ready(self) -> bool:
        """After a regrasp: the next cycle is planned from the grasp found."""
        c = self.next_cycle
        return c is not None and c.done and c.passed and self.task is not None
