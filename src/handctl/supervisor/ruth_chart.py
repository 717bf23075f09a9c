"""The RUTH gripper's chart and parameters (seed 003); the behaviour is in :mod:`.ruth`.

The chart is the explicit state machine: the sequence (a compound state
with a history state, so a pause resumes where it stopped) inside the fault
part shared by every hand (``docs/supervisor.md``). :func:`grasp_check` is
the grasp test run before the object is held and along every planned path;
:func:`plan_move` validates a ``move_to`` before anything moves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from statemachine import HistoryState, State, StateChart

from handctl.actuator import Setpoint
from handctl.errors import LimitError
from handctl.hands.ruth_model import RuthModel
from handctl.manipulation.ruth_map import ManipulationPlan, PlanningError
from handctl.supervisor.checks import StagedCheck
from handctl.supervisor.phases import HandSpec, Phase
from handctl.supervisor.requests import RequestError

PALM = ("palm_left", "palm_right")
TENDON = "tendon"


@dataclass(frozen=True)
class RuthParams:
    """Thresholds, speeds and timeouts of the RUTH sequence (units in the names)."""

    #: palm crank speed while pre-shaping
    palm_preshape_speed_rad_s: float = 1.0
    #: tendon goal ramp while opening (pre-shape, release)
    tendon_open_speed_rad_s: float = 4.0
    #: tendon goal ramp while closing
    tendon_close_speed_rad_s: float = 2.0
    #: Goal Current while opening and closing (mode 5 limit)
    close_current_a: float = 0.6
    #: Present Current (magnitude) at or above this with the tendon still is a contact
    contact_current_a: float = 0.45
    #: "still": the tendon stays within this of where the current first rose
    stall_tolerance_rad: float = 0.02
    #: how long current and standstill must last to count as a contact
    contact_dwell_s: float = 0.1
    #: Goal Current while holding (the grasp force)
    grasp_current_a: float = 0.8
    #: the holding goal lies this far beyond the contact
    squeeze_rad: float = 0.5
    #: holding current below this, or the tendon past contact + slip_tolerance_rad, is a slip
    contact_lost_current_a: float = 0.2
    slip_tolerance_rad: float = 0.3
    #: how long a slip condition must last
    slip_dwell_s: float = 0.1
    #: the closure margin t* must exceed this for the grasp to be kept
    min_closure_margin: float = 0.01
    #: a joint is at its target within this
    reach_tolerance_rad: float = 0.03
    #: palm speed along a planned path
    palm_speed_rad_s: float = 0.5
    #: largest joint step of the equal-step path (Algorithm 2)
    path_step_rad: float = math.radians(1.0)
    #: the path setpoint never runs further than this ahead of the measured palm
    max_lead_rad: float = 0.15
    #: refuse a move_to farther than this (normalised, eq. 6) from every map pose
    max_pose_error_norm: float = 0.02
    #: grasp checks along a planned path, besides its end
    path_checks: int = 4
    #: phase timeouts: pre-shape, closing, checking, releasing
    preshape_timeout_s: float = 6.0
    close_timeout_s: float = 6.0
    check_timeout_s: float = 1.0
    release_timeout_s: float = 6.0
    #: manipulating may take the path's duration plus this
    manipulate_margin_s: float = 2.0


class RuthChart(StateChart):
    """The RUTH sequence inside the shared fault part (``docs/supervisor.md``)."""

    allow_event_without_transition = False
    catch_errors_as_events = False

    disabled = Phase("Disabled", initial=True)

    class active(State.Compound, name="Sequence"):
        idle = Phase("Idle", initial=True)
        preshape = Phase("Pre-shape", timeout="preshape_timeout_s", on_timeout="failed")
        closing = Phase("Closing", timeout="close_timeout_s", on_timeout="failed")
        checking = Phase("Checking", timeout="check_timeout_s", on_timeout="failed")
        holding = Phase("Holding")
        manipulating = Phase("Manipulating", timeout="manipulate_timeout_s",
                             on_timeout="stuck")
        releasing = Phase("Releasing", timeout="release_timeout_s", on_timeout="stuck")
        paused = HistoryState()
        #: a resume before anything was paused (a fault at start-up) starts at idle
        no_history = paused.to(idle)

        grasp = idle.to(preshape)
        preshaped = preshape.to(closing, cond="preshape_reached")
        contact = closing.to(checking, cond="contact_detected")
        no_object = closing.to(releasing, cond="closed_empty")
        checked = checking.to(holding, cond="grasp_ok")
        rejected = checking.to(releasing, cond="grasp_rejected")
        failed = preshape.to(releasing) | closing.to(releasing) | checking.to(releasing)
        move = holding.to(manipulating)
        arrived = manipulating.to(holding, cond="path_done")
        release = (idle.to(releasing) | preshape.to(releasing) | closing.to(releasing)
                   | checking.to(releasing) | holding.to(releasing)
                   | manipulating.to(releasing))
        released = releasing.to(idle, cond="open_reached")
        halt = (preshape.to(idle) | closing.to(idle) | manipulating.to(holding)
                | releasing.to(idle))

    fault_hold = Phase("Hold", timeout="hold_escalate_s", on_timeout="trip", action="hold",
                       severity="hold")
    safe = Phase("Safe state", action="safe_stop", severity="safe")
    recovering = Phase("Recovering", timeout="recover_timeout_s", on_timeout="latch",
                       action="recover", severity="safe")
    stopped = Phase("Stopped", action="safe_stop", severity="stop")

    start = disabled.to(active, cond="healthy")
    slip = active.holding.to(fault_hold, cond="contact_lost") | active.manipulating.to(
        fault_hold, cond="contact_lost")
    stuck = active.manipulating.to(fault_hold) | active.releasing.to(fault_hold)
    freeze = active.to(fault_hold)
    thaw = fault_hold.to(active.paused, cond="hold_cleared")
    release = fault_hold.to(active.releasing)
    trip = disabled.to(safe) | active.to(safe) | fault_hold.to(safe)
    reboot = safe.to(recovering, cond="reboot_due")
    recovered = recovering.to(active.paused, cond=["recovery_done", "resume_ok"]) | \
        recovering.to(active.releasing, cond="recovery_done")
    latch = (disabled.to(stopped) | active.to(stopped) | fault_hold.to(stopped)
             | safe.to(stopped) | recovering.to(stopped))
    rearm = safe.to(active) | stopped.to(active)


def grasp_check(model: RuthModel, theta1_rad: float, theta2_rad: float, radius_mm: float,
                min_margin: float) -> StagedCheck:
    """Edwards's stability test, then finite-friction closure, on the contact model."""
    points, normals = model.contacts(theta1_rad, theta2_rad, radius_mm)

    def closure() -> tuple[bool, Any]:
        margin = model.closure_margin(points, normals)
        return margin > min_margin, {"margin": margin, "min": min_margin, "mu": model.mu}

    return StagedCheck([("edwards_stable", lambda: (model.edwards_stable(points, normals),
                                                     "mu -> inf")),
                        ("force_closure", closure)])


@dataclass
class RuthGrasp:
    """A detected grasp: tendon angle at contact, the holding goal, radius, its check."""

    contact_rad: float
    goal_rad: float
    radius_mm: float
    check: StagedCheck


@dataclass(frozen=True)
class RuthMove:
    """A validated ``move_to``: the planned path and how long it takes at the palm speed, s."""

    plan: ManipulationPlan
    duration_s: float


def plan_move(model: RuthModel, hand: HandSpec, params: RuthParams, radius_mm: float,
              palm_rad: tuple[float, float], pose: tuple[float, float, float]) -> RuthMove:
    """Plan a ``move_to`` of the held object to ``pose`` = (x mm, y mm, φ deg).

    The equal-step path from the palm cranks ``palm_rad`` is refused with a
    :class:`RequestError` on the ``pose`` field when the map has no pose near
    enough, a waypoint does not assemble or leaves the joint limits, or the
    grasp (object radius ``radius_mm``) would fail at one of ``path_checks``
    waypoints.
    """
    x, y, phi_deg = pose
    try:
        plan = model.manipulation_map.plan(list(palm_rad), (x, y, math.radians(phi_deg)),
                                           params.path_step_rad,
                                           max_distance_norm=params.max_pose_error_norm)
    except (PlanningError, LimitError) as exc:
        raise RequestError("move_to", "pose", str(exc)) from None
    path = plan.path_rad
    steps = len(path) - 1
    ok = model.assembles(path)
    for k, row in enumerate(path):
        if not ok[k]:
            raise RequestError("move_to", "pose", f"waypoint {k} of {steps}: the five-bar "
                               "does not assemble there")
        try:
            hand.check({PALM[0]: Setpoint(position=float(row[0])),
                        PALM[1]: Setpoint(position=float(row[1]))})
        except LimitError as exc:
            raise RequestError("move_to", "pose", f"waypoint {k} of {steps}: {exc}") from None
    samples = np.unique(np.linspace(0, steps, params.path_checks + 1).round().astype(int))
    for k in samples:
        check = grasp_check(model, float(path[k, 0]), float(path[k, 1]), radius_mm,
                            params.min_closure_margin).run_all()
        if not check.passed:
            raise RequestError("move_to", "pose", f"the grasp would fail at waypoint {k} of "
                               f"{steps}: {check.summary()}")
    return RuthMove(plan, steps * params.path_step_rad / params.palm_speed_rad_s)
