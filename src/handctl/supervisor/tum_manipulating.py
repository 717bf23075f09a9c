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
        self.move_base = np.zeros(len(DRIVES))
        if self.held is not None:
            now = self._x()
            held = np.concatenate([self.model.positions(*q) for q in self.held.q])
            if np.all(np.isfinite(now)):
                self.move_base = now - held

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
        # done once the last step has been commanded and the pistons have reached it, or
        # have had manipulate_settle_s after the planned duration (a finger pressing on the
        # object may stop short of a force-limited goal); the hold switched on as soon as
        # the last step was sent ended the move ~40 % short (lock-step)
        last = self.path_index == len(mv.positions) - 1
        reached = float(np.max(np.abs(self._x() - self.move_base - mv.positions[-1]))) \
            <= self.params.reach_tolerance_m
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
        return done, {"index": self.path_index, "steps": len(mv.positions) - 1}
