"""3-RRS grasp records and checks, and planning a rotation request (seed 002 §III, §V).

Runs in the requesting thread, never in a control cycle: one
``plan_rotation`` of a 20° cycle is tens of milliseconds. The first cycle
starts from the present orientation and motor angles. The later cycles of
:func:`plan_task` are a preview from the present grasp (how many cycles, refused
beyond ``max_cycles``); each is planned again after its regrasp, from the grasp
the regrasp found (:mod:`.srrs_regrasp`, ``RotatingPhase.regrasp_step``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from handctl.actuator import Setpoint
from handctl.errors import LimitError
from handctl.hands.srrs_model import SrrsModel
from handctl.kinematics.srrs import UnreachableError, rotation_matrix
from handctl.kinematics.srrs_compliance import cone_margins
from handctl.manipulation.srrs_rotation import (
    RotationError,
    RotationPlan,
    SrrsGrasp,
    plan_rotation,
)
from handctl.supervisor.checks import StagedCheck
from handctl.supervisor.phases import HandSpec
from handctl.supervisor.requests import RequestError
from handctl.supervisor.srrs_chart import FINGERS, SrrsParams


@dataclass
class SrrsHeld:
    """A detected grasp: motor positions at contact, holding goals, mass, its check."""

    contact_rad: np.ndarray
    goal_rad: np.ndarray
    grasp: SrrsGrasp
    mass_kg: float
    check: StagedCheck
    #: Goal Current of the holding goals (None: the grasp's); a rotated object is held in
    #: the position loop, whose torque may exceed the grasp's
    current_a: float | None = None


def grasp_check(model: SrrsModel, grasp: SrrsGrasp, current_a: float, mass_kg: float,
                params: SrrsParams) -> StagedCheck:
    """Edwards's stability, finite-friction closure, then seed 002's friction-cone test."""

    def cone() -> tuple[bool, Any]:
        r = model.friction_cone(grasp, current_a, mass_kg)
        worst = float(np.min(r.margins_n))
        return r.stable and worst >= params.min_cone_margin_n, {
            "min_margin_n": worst, "mass_kg": mass_kg,
            "torque_nm": model.torque_per_amp_nm * current_a}

    def closure() -> tuple[bool, Any]:
        margin = model.closure_margin(grasp)
        return margin > params.min_closure_margin, {"margin": margin, "mu": model.mu}

    return StagedCheck([("edwards_stable", lambda: (model.edwards_stable(grasp), "mu -> inf")),
                        ("force_closure", closure), ("friction_cone", cone)])


#: halvings tried when a cycle's rotation leaves the joint limits
MAX_HALVINGS = 5


@dataclass(frozen=True)
class RotationTask:
    """A planned rotation: axis, signed cycle angles, and the IK paths (θ1, rad)."""

    axis: np.ndarray
    total_rad: float
    segments: tuple[float, ...]
    paths: tuple[np.ndarray, ...]       # per cycle: (k+1, 3) θ1 steps (predicted, compliant)
    grasp_theta: np.ndarray             # θ1 at grasp the later cycles were planned from
    #: per cycle: (k+1, 3) goal increments from the cycle's start goals (the compliant
    #: grasp's statics); empty: the rigid IK's paths are the goals (no compliance known)
    goals: tuple[np.ndarray, ...] = ()
    #: the request's largest rotation per cycle (the cycles after a regrasp are planned
    #: with it from the grasp the regrasp found), rad
    cycle_max_rad: float = math.inf

    @property
    def cycles(self) -> int:
        """Number of grasp cycles."""
        return len(self.segments)


def check_path(model: SrrsModel, hand: HandSpec, plan: RotationPlan, current_a: float) -> None:
    """Every step's motor positions through ``hand.check`` (LimitError naming the step)."""
    for k, theta in enumerate(plan.theta1_rad):
        pos = model.positions(theta)
        try:
            hand.check({f: Setpoint(position=float(p), effort=current_a)
                        for f, p in zip(FINGERS, pos, strict=True)})
        except LimitError as exc:
            raise LimitError(f"step {k} of {len(plan.theta1_rad) - 1}: {exc}") from None


def compliant_goals(model: SrrsModel, hand: HandSpec, params: SrrsParams, grasp: SrrsGrasp,
                    rotvec: np.ndarray, start: np.ndarray, steps: int, current_a: float,
                    mass_kg: float) -> tuple[np.ndarray, np.ndarray]:
    """Motor-angle increments (steps+1, 3) that turn the held object by ``rotvec`` (hand
    frame, rad) from orientation ``start``, and the motor angles (steps+1, 3).

    The compliant grasp's statics (:meth:`SrrsModel.response`): increments ``A⁻¹ r`` on
    a straight line, which the supervisor makes the fingers follow. Refused
    (RotationError) where the grasp cannot transmit it: the contact forces — the seed's
    eq. 2 forces at the grasp current plus the predicted increments — must keep every
    normal force at least ``min_rotate_normal_n`` and inside its friction cone, and no
    servo may need more than ``rotate_current_a``; the angles go through ``hand.check``
    (LimitError). Only the path's end is checked: along the straight line the forces,
    currents and angles change linearly from the start's (which hold), so normal force,
    current and angle are extreme at an end, and the friction margin μ f_n − |f_t|, a
    concave function of the step, is smallest at one."""
    resp = model.response(grasp, start)
    assert resp is not None
    end = resp.goals_for(rotvec)
    df = resp.force_change(end)
    base = model.friction_cone(grasp, current_a, mass_kg).forces_n @ start.T
    fn, margin = cone_margins(base + df, resp.normals, model.mu)
    if not (np.all(fn >= params.min_rotate_normal_n) and np.all(margin >= 0.0)):
        raise RotationError(f"the grasp cannot transmit it: at its end the contact normal "
                            f"forces would be {np.round(fn, 2).tolist()} N, friction "
                            f"margins {np.round(margin, 2).tolist()} N")
    # motor torque change: the moment about u of the force the object gets, N·m
    arms = np.cross(model.design.u, np.asarray(grasp.contacts_mm) @ start.T)
    amps = current_a + np.einsum("ik,ik->i", arms, df) / 1e3 / model.torque_per_amp_nm
    if float(np.max(np.abs(amps))) > params.rotate_current_a:
        raise RotationError(f"at its end a servo would need {float(np.max(np.abs(amps))):.2f}"
                            f" A, above rotate_current_a {params.rotate_current_a:g} A")
    first = grasp.motor_angles(start, grasp.theta1_grasp_rad)
    try:
        hand.check({f: Setpoint(position=float(p), effort=params.rotate_current_a)
                    for f, p in zip(FINGERS, model.positions(first + end), strict=True)})
    except LimitError as exc:
        raise LimitError(f"the rotation's end: {exc}") from None
    increments = np.linspace(0.0, 1.0, steps + 1)[:, None] * end
    return increments, first + increments


def fit_cycle(model: SrrsModel, hand: HandSpec, params: SrrsParams, grasp: SrrsGrasp,
              axis: np.ndarray, sign: float, angle: float, start: np.ndarray,
              theta_ref: np.ndarray, current_a: float, exact: bool = False,
              mass_kg: float | None = None) -> tuple[float, np.ndarray, np.ndarray | None]:
    """The largest rotation ≤ ``angle`` (by halving) whose IK path stays in the limits
    (and, with the grasp's compliance known, that the grasp can transmit): the angle, the
    θ1 path and the goal increments (None: rigid IK)."""
    why = ""
    mass = model.object_mass_kg if mass_kg is None else mass_kg
    for _ in range(1 if exact else MAX_HALVINGS + 1):
        try:
            if model.compliance is not None:  # cheap (one linear solve): first
                compliant_goals(model, hand, params, grasp, sign * angle * axis, start, 1,
                                current_a, mass)
            plan = plan_rotation(grasp, rotation_matrix(axis, sign * angle) @ start, start,
                                 theta_ref, params.rotation_step_rad, model.max_type2_condition)
            check_path(model, hand, plan, current_a)
            if model.compliance is None:
                return angle, np.asarray(plan.theta1_rad), None
            goals, theta = compliant_goals(model, hand, params, grasp, sign * angle * axis,
                                           start, len(plan.theta1_rad) - 1, current_a, mass)
            return angle, theta, goals
        except (UnreachableError, RotationError, LimitError) as exc:
            why = str(exc)
        angle *= 0.5
    raise RequestError("rotate", "angle_deg", f"no rotation about {axis.round(3).tolist()} "
                       f"fits the joint limits and the grasp from this grasp: {why}")


def plan_task(model: SrrsModel, hand: HandSpec, params: SrrsParams, grasp: SrrsGrasp,
              axis: np.ndarray, total_rad: float, cycle_max_rad: float,
              orientation: np.ndarray, theta_now: np.ndarray, current_a: float,
              mass_kg: float | None = None) -> RotationTask:
    """Cycles and IK paths for ``total_rad`` about unit ``axis`` (RequestError if not)."""
    sign = math.copysign(1.0, total_rad)
    first, path0, goals0 = fit_cycle(model, hand, params, grasp, axis, sign,
                                     min(cycle_max_rad, abs(total_rad)), orientation,
                                     theta_now, current_a, mass_kg=mass_kg)
    segments, paths, goals = [sign * first], [path0], [goals0]
    rest = abs(total_rad) - first
    if rest > 1e-9:
        ref = np.asarray(grasp.theta1_grasp_rad, dtype=float)
        full, path_full, goals_full = fit_cycle(model, hand, params, grasp, axis, sign,
                                                min(cycle_max_rad, rest), np.eye(3), ref,
                                                current_a, mass_kg=mass_kg)
        n = math.ceil(rest / full - 1e-9)
        if 1 + n > params.max_cycles:
            raise RequestError("rotate", "angle_deg", f"needs {1 + n} grasp cycles of at most "
                               f"{math.degrees(full):.1f}°, more than max_cycles "
                               f"{params.max_cycles}")
        last = rest - (n - 1) * full
        path_last, goals_last = (path_full, goals_full) if abs(last - full) < 1e-9 else \
            fit_cycle(model, hand, params, grasp, axis, sign, last, np.eye(3), ref, current_a,
                      exact=True, mass_kg=mass_kg)[1:]
        segments += [sign * full] * (n - 1) + [sign * last]
        paths += [path_full] * (n - 1) + [path_last]
        goals += [goals_full] * (n - 1) + [goals_last]
    compliant = tuple(g for g in goals if g is not None)
    return RotationTask(axis, total_rad, tuple(segments), tuple(paths),
                        np.asarray(grasp.theta1_grasp_rad, dtype=float).copy(),
                        compliant if len(compliant) == len(goals) else (), cycle_max_rad)


class SegmentEnd:
    """When a rotation segment has ended: its last IK step has been commanded, the fingers
    have stayed within ``stall_tolerance_rad`` for ``rotate_settle_s``, and each is within
    ``reach_tolerance_rad`` of the path's end or short of it by at most
    ``rotate_lag_fraction`` of its travel (open loop: the pads' compliance keeps the
    measured angles a few hundredths of a radian off the IK path)."""

    def __init__(self) -> None:
        #: since when the fingers have been still after the last step, s (None: not yet)
        self.since: float | None = None
        self.ref = np.zeros(3)
        #: a tracked cycle: when its last step was commanded, and how far the fingers
        #: were from the plan when it ended, rad
        self.last_step: float | None = None
        self.short_rad = 0.0

    def reset(self) -> None:
        self.since = self.last_step = None
        self.short_rad = 0.0

    def done(self, t_s: float, path: np.ndarray, here: np.ndarray, at_last_step: bool,
             params: SrrsParams) -> bool:
        p = params
        if not at_last_step:
            return False
        if self.since is None or float(np.max(np.abs(here - self.ref))) > \
                p.stall_tolerance_rad:
            self.since, self.ref = t_s, here.copy()
            return False
        if t_s - self.since < p.rotate_settle_s:
            return False
        gap = np.abs(path[-1] - here)
        travel = np.abs(path[-1] - path[0])
        return bool(np.all((gap <= p.reach_tolerance_rad)
                           | (gap <= p.rotate_lag_fraction * travel)))

    def tracked(self, t_s: float, error: np.ndarray, at_last_step: bool,
                params: SrrsParams) -> bool:
        """A compliant cycle's end: the last step is commanded and every finger has been
        within ``track_tolerance_rad`` of its planned angle for ``rotate_settle_s`` — or,
        ``track_patience_s`` after the last step, within ``reach_tolerance_rad`` (a late,
        loaded loop or a finger at its current limit: :attr:`short_rad` says by how much,
        for the report)."""
        worst = float(np.max(np.abs(error)))
        if not at_last_step:
            self.since = self.last_step = None
            return False
        if self.last_step is None:
            self.last_step = t_s
        if worst <= params.track_tolerance_rad:
            if self.since is None:
                self.since = t_s
            if t_s - self.since >= params.rotate_settle_s:
                self.short_rad = 0.0
                return True
        else:
            self.since = None
        if t_s - self.last_step >= params.track_patience_s and \
                worst <= params.reach_tolerance_rad:
            self.short_rad = worst
            return True
        return False
