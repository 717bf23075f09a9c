"""The 3-RRS hand's rotation: the ``rotate`` request and the rotating phase.

A mixin of :class:`~handctl.supervisor.srrs.SrrsSupervisor` (split out to keep
one job per module; the module docstring there says how a rotation is planned,
tracked and cut into regrasp cycles). The request plans in the caller's thread
and returns the ``apply`` the next step runs; the phase leads the fingers along
the cycle's path and reports when the cycle has ended.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from handctl.actuator import Joint, Setpoint
from handctl.hands.srrs_model import SrrsModel
from handctl.supervisor.phases import HandSpec, guard
from handctl.supervisor.requests import RequestError
from handctl.supervisor.signals import Debounce
from handctl.supervisor.srrs_chart import FINGERS, SrrsParams
from handctl.supervisor.srrs_plan import RotationTask, SegmentEnd, SrrsHeld, plan_task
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

    # -- the rotating phase ----------------------------------------------------------------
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
