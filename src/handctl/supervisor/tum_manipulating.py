"""The TUM hand's manipulation: the ``move_to`` request and the manipulating phase.

A mixin of :class:`~handctl.supervisor.tum.TumSupervisor` (split out to keep one
job per module). ``move_to {offset_mm}`` moves the held object by an offset: the
piston path is planned at once in the caller's thread (:func:`.tum_plan.plan_move`)
and sent relative to where the hold has put the pistons.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from handctl.actuator import Setpoint
from handctl.hands.tum_model import DRIVES, FINGER_NAMES, TumModel
from handctl.supervisor.phases import HandSpec, guard
from handctl.supervisor.requests import RequestError
from handctl.supervisor.signals import Debounce
from handctl.supervisor.tum_chart import TumParams
from handctl.supervisor.tum_plan import TumHeld, TumMove, plan_move

N_FINGERS = len(FINGER_NAMES)


class ManipulatingPhase:
    """The move_to request and the manipulating phase (see the module docstring)."""

    # provided by TumSupervisor and SequenceSupervisor
    _guard_cache: dict[str, bool]
    _guard_values: dict[str, dict[str, Any]]
    model: TumModel
    params: TumParams
    hand: HandSpec
    held: TumHeld | None
    move: TumMove | None
    move_base: np.ndarray
    path_index: int
    #: the fingertips (4 x 3, m, from the estimates) when the present move started
    move_tips0: np.ndarray | None = None
    #: the grasp's translation the tips measure since the move started, m (None: unknown)
    move_achieved_m: np.ndarray | None = None
    slip_watch: Debounce

    if TYPE_CHECKING:
        @property
        def state(self) -> str: ...
        @property
        def resting_state(self) -> str: ...
        def in_phase_s(self, phase: str | None = None) -> float: ...
        def fire(self, event: str, values: dict[str, Any] | None = None,
                 message: str = "") -> None: ...
        def carry(self, *detectors: Any) -> None: ...
        def _drop(self, method: str) -> None: ...
        def _x(self) -> np.ndarray: ...
        def _hold_forces(self) -> dict[str, Setpoint]: ...

    def _request_move_to(self, values: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        held = self.held
        if self.resting_state != "holding" or held is None or held.tip_forces_n is None:
            raise RequestError("move_to", None, f"no object is held (state {self.state})")
        if "offset_mm" not in values:
            raise RequestError("move_to", "offset_mm", "required parameter missing")
        move = self._plan_move(held, np.asarray(values["offset_mm"], dtype=float) / 1e3)

        def apply() -> None:
            if self.state != "holding":
                self._drop("move_to")
                return
            self.move = move
            self.fire("move", {"offset_mm": list(values["offset_mm"]),
                               "steps": len(move.positions) - 1}, "move_to requested")
        return apply, {"steps": len(move.positions) - 1, "duration_s": move.duration_s,
                       "max_piston_force_n": float(np.max(move.efforts))}

    def _plan_move(self, held: TumHeld, offset: np.ndarray) -> TumMove:
        return plan_move(self.model, self.hand, self.params, held, offset)

    # -- the manipulating phase -------------------------------------------------------------
    def enter_manipulating(self) -> None:
        self.slip_watch.reset()
        self.path_index = 0
        # The path's steps go out relative to where the hold has put the pistons (not as
        # absolute IK results): through a finger's lever (~12) a 0.1 mm error of the
        # oil-model x_F is ~1.2 mm at the tip, as much as the pads are pressed in; absolute
        # targets let go of the object (lock-step: dropped in 3 of 3 runs).
        # The base is the path's own first step (the held tips plus the squeeze), not the
        # held angles: relative to those, step 0 already pressed the tips squeeze_m further
        # in, the move ended 6-14 N above the held piston forces, and the hold that followed
        # let that squeeze go again, taking back ~0.5 mm of a 2 mm lift (lock-step). From
        # the first step on, the steps are the grasp's translation only; the hold's forces
        # keep pressing.
        self.move_base = np.zeros(len(DRIVES))
        self.move_tips0 = self._tips_now()
        self.move_achieved_m = None
        if self.move is not None:
            now = self._x()
            if np.all(np.isfinite(now)):
                self.move_base = now - self.move.positions[0]

    def _tips_now(self) -> np.ndarray | None:
        """The four fingertips (m) from the pistons' estimates, None if one is unknown (a
        stroke not measured or outside the linkage's range: unknown, never a latch)."""
        tips, problems = self.model.fingertips(self._x())
        return None if any(problems) else tips

    def _achieved(self) -> np.ndarray | None:
        """The grasp's translation since the move started as the tips measure it, m."""
        now = self._tips_now()
        if now is None or self.move_tips0 is None:
            return None
        self.move_achieved_m = np.mean(now - self.move_tips0, axis=0)
        return self.move_achieved_m

    def resume_manipulating(self) -> None:
        """After a hold: the path goes on from its step, relative to the same base (the
        entry hook restarted it at step 0, sending the pistons back along it)."""
        self.carry(self.slip_watch)

    @property
    def manipulate_timeout_s(self) -> float:
        """Planned duration plus the margin, s."""
        return (self.move.duration_s if self.move else 0.0) + self.params.manipulate_margin_s

    def act_manipulating(self) -> dict[str, Setpoint]:
        mv = self.move
        if mv is None:
            return self._hold_forces()
        per_step = self.params.path_step_m / self.params.manipulate_speed_m_s
        due = min(len(mv.positions) - 1, int(self.in_phase_s() / per_step) + 1)
        here = self._x() - self.move_base
        while self.path_index < due and float(np.max(np.abs(
                mv.positions[self.path_index + 1] - here))) <= self.params.max_lead_m:
            self.path_index += 1   # the fingers follow: never run further ahead than that
        x = mv.positions[self.path_index] + self.move_base
        f = mv.efforts[self.path_index]
        return {d: Setpoint(position=float(a), effort=float(b))
                for d, a, b in zip(DRIVES, x, f, strict=True)}

    @guard
    def path_done(self) -> tuple[bool, dict[str, Any]]:
        mv, held = self.move, self.held
        if mv is None or held is None:
            return True, {"plan": "discarded after a fault"}
        # done once the last step has been commanded and the fingertips measure the
        # commanded translation (within lift_tolerance_m), or have had manipulate_settle_s
        # after the planned duration (a finger pressing on the object may stop short). The
        # hold switched on as soon as the last step was sent ended the move ~40 % short;
        # judged on the pistons (reach_tolerance_m, 0.3 mm: ~3.6 mm at a tip) it ended at
        # 0.9-1.5 mm of 2 (lock-step)
        last = self.path_index == len(mv.positions) - 1
        achieved = self._achieved() if last else None
        reached = achieved is not None and float(np.linalg.norm(achieved - mv.offset_m)) \
            <= self.params.lift_tolerance_m
        settled = self.in_phase_s() >= mv.duration_s + self.params.manipulate_settle_s
        done = last and (reached or settled)
        if done:
            held.tips_m = held.tips_m + mv.offset_m
            held.centre_m = held.centre_m + mv.offset_m
            held.piston_forces_n = mv.efforts[-1].copy()
            held.q = np.array([[a.flexion_rad, a.abduction_rad, a.middle_rad] for a in (
                self.model.angles(mv.positions[-1][3 * k:3 * k + 3])
                for k in range(N_FINGERS))])
            self.move = None
        return done, {"index": self.path_index, "steps": len(mv.positions) - 1,
                      "achieved_mm": None if achieved is None else (achieved * 1e3).tolist(),
                      "commanded_mm": (mv.offset_m * 1e3).tolist()}
