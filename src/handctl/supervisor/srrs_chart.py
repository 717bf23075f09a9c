"""The 3-RRS hand's chart and parameters (seed 002); the behaviour is in :mod:`.srrs`.

The sequence: pre-shape (fingers open) → close the three fingers in
current-based position mode until each stalls on the object → check the
contact triangle → hold → ``rotate``: turn the object about the fixed centre
by open-loop IK, in cycles of at most ``max_cycle_deg`` (seed 002 §V.C:
rotations within ~20° are the accurate ones); between cycles the fingers
release, re-open and re-grasp (the light-bulb task of §V.D) → release.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from statemachine import HistoryState, State, StateChart

from handctl.supervisor.phases import Phase

FINGERS = ("finger1", "finger2", "finger3")


@dataclass(frozen=True)
class SrrsParams:
    """Thresholds, speeds and timeouts of the 3-RRS sequence (units in the names)."""

    #: finger goal ramp while opening (pre-shape, regrasp, release)
    finger_open_speed_rad_s: float = 1.5
    #: finger goal ramp while closing
    finger_close_speed_rad_s: float = 0.8
    #: Goal Current while opening and closing (mode 5 limit)
    close_current_a: float = 0.3
    #: Present Current (magnitude) at or above this with the finger still is a contact
    contact_current_a: float = 0.22
    #: "still": the finger stays within this of where the current first rose
    stall_tolerance_rad: float = 0.01
    #: how long current and standstill must last to count as a contact
    contact_dwell_s: float = 0.08
    #: Goal Current while holding and rotating (the grasp torque τ_g = k_t · I)
    grasp_current_a: float = 0.4
    #: the holding goal of each finger lies this far beyond its contact (torque mode: the
    #: goal error saturates at the Goal Current, so the grasp torque is k_t * I)
    squeeze_rad: float = 0.15
    #: while rotating (and holding a rotated object) the goals lie only this far beyond the
    #: IK contacts: in the position controller's linear region (1.5 deg ~ 0.29 A at the
    #: default Position P Gain, below ``grasp_current_a``) the fingers follow the IK path;
    #: with every finger saturated at the Goal Current the goals would not set the
    #: object's orientation at all (docs/world_srrs.md uses the same 1.5 deg offset)
    rotate_squeeze_rad: float = math.radians(1.5)
    #: Goal Current while rotating: a limit above what the position controller asks for,
    #: so a finger that has to push the object along is not stopped by its current limit
    #: (the fingers' 1.0 A limit: the rotation's goals ask for up to ~0.6 A)
    rotate_current_a: float = 1.0
    #: after a grasp (in holding, before a rotation starts) or a regrasp (checking, before
    #: the next cycle turns) the grip settles this long: the operator or the socket of the
    #: light-bulb task holds the object until the squeeze has built up (firmware_sim world:
    #: 0.3 s still, then 0.2 s to let go)
    regrasp_settle_s: float = 0.6
    #: the fingers follow a compliant plan's angles (the tracking integral's gain, 1/s) ...
    rotate_track_gain_per_s: float = 8.0
    #: ... and a compliant cycle has ended once they are this close, rad
    track_tolerance_rad: float = 0.004
    #: ... or, this long after its last step, within ``reach_tolerance_rad`` (reported)
    track_patience_s: float = 1.0
    #: a rotation step is planned only where every contact is predicted to press at least
    #: this hard (the compliant grasp's statics, :func:`.srrs_plan.compliant_goals`), N
    min_rotate_normal_n: float = 1.0
    #: a finger's current below this while holding is a lost contact
    contact_lost_current_a: float = 0.08
    #: how long a lost contact must last to be a slip
    slip_dwell_s: float = 0.08
    #: the closure margin t* must exceed this
    min_closure_margin: float = 0.01
    #: every contact force of seed 002 eq. 2 at least this far inside its cone, N
    min_cone_margin_n: float = 0.0
    #: a finger is at its target within this
    reach_tolerance_rad: float = 0.03
    #: object turning speed while rotating
    rotation_speed_rad_s: float = 0.35
    #: largest rotation between two IK steps
    rotation_step_rad: float = math.radians(1.0)
    #: largest rotation per grasp before a release-regrasp cycle
    max_cycle_deg: float = 20.0
    #: most regrasp cycles one rotate request may need
    max_cycles: int = 12
    #: a large rotation is done once the hand's estimate of it (srrs_regrasp: the cycles'
    #: and the regrasps' rotations from the motor angles) is within this of the request;
    #: a quarter of a rotation step: a further cycle for less would cost a whole regrasp
    finish_tolerance_rad: float = math.radians(0.25)
    #: the setpoint never runs further than this ahead of the measured fingers
    max_lead_rad: float = 0.1
    #: phase timeouts: pre-shape, closing, checking, opening (release and regrasp)
    preshape_timeout_s: float = 5.0
    close_timeout_s: float = 6.0
    check_timeout_s: float = 1.0
    release_timeout_s: float = 5.0
    #: a rotation segment ends once its last IK step is commanded and the fingers have
    #: been still (within ``stall_tolerance_rad``) this long: the whole path of a 10 deg
    #: turn can be a few degrees of motor angle, and the pads' compliance keeps the
    #: measured angles off the IK path by about ``reach_tolerance_rad``, so reaching the
    #: path's end cannot be judged by that tolerance
    rotate_settle_s: float = 0.25
    #: ... and each finger is within ``reach_tolerance_rad`` of the path's end or short of
    #: it by at most this fraction of its travel (the pads' compression: 0.041 rad of a
    #: 0.33 rad travel measured for a 20 deg turn about x in the simulated world)
    rotate_lag_fraction: float = 0.25
    #: rotating may take the segment's duration plus this
    rotate_margin_s: float = 2.0


class SrrsChart(StateChart):
    """The 3-RRS sequence inside the shared fault part (``docs/supervisor.md``)."""

    allow_event_without_transition = False
    catch_errors_as_events = False

    disabled = Phase("Disabled", initial=True)

    class active(State.Compound, name="Sequence"):
        idle = Phase("Idle", initial=True)
        preshape = Phase("Pre-shape", timeout="preshape_timeout_s", on_timeout="failed")
        closing = Phase("Closing", timeout="close_timeout_s", on_timeout="failed")
        checking = Phase("Checking", timeout="check_timeout_s", on_timeout="failed")
        holding = Phase("Holding")
        rotating = Phase("Rotating", timeout="rotate_timeout_s", on_timeout="stuck")
        regrasp_opening = Phase("Regrasp: opening", timeout="release_timeout_s",
                                on_timeout="stuck")
        releasing = Phase("Releasing", timeout="release_timeout_s", on_timeout="stuck")
        paused = HistoryState()
        #: a resume before anything was paused (a fault at start-up) starts at idle
        no_history = paused.to(idle)

        grasp = idle.to(preshape)
        preshaped = preshape.to(closing, cond="preshape_reached")
        contact = closing.to(checking, cond="contact_detected")
        no_object = closing.to(releasing, cond="closed_empty")
        resume_rotation = checking.to(rotating, cond=["grasp_ok", "rotation_pending"])
        checked = checking.to(holding, cond=["grasp_ok", "no_rotation_pending"])
        rejected = checking.to(releasing, cond="grasp_rejected")
        failed = preshape.to(releasing) | closing.to(releasing) | checking.to(releasing)
        rotate = holding.to(rotating)
        cycle = rotating.to(regrasp_opening, cond="segment_done_more_left")
        rotated = rotating.to(holding, cond="last_segment_done")
        reopened = regrasp_opening.to(closing, cond="fingers_open")
        release = (idle.to(releasing) | preshape.to(releasing) | closing.to(releasing)
                   | checking.to(releasing) | holding.to(releasing) | rotating.to(releasing)
                   | regrasp_opening.to(releasing))
        released = releasing.to(idle, cond="open_reached")
        halt = (preshape.to(idle) | closing.to(idle) | rotating.to(holding)
                | regrasp_opening.to(idle) | releasing.to(idle))

    fault_hold = Phase("Hold", timeout="hold_escalate_s", on_timeout="trip", action="hold",
                       severity="hold")
    safe = Phase("Safe state", action="safe_stop", severity="safe")
    recovering = Phase("Recovering", timeout="recover_timeout_s", on_timeout="latch",
                       action="recover", severity="safe")
    stopped = Phase("Stopped", action="safe_stop", severity="stop")

    start = disabled.to(active, cond="healthy")
    slip = active.holding.to(fault_hold, cond="contact_lost") | active.rotating.to(
        fault_hold, cond="contact_lost")
    stuck = (active.rotating.to(fault_hold) | active.regrasp_opening.to(fault_hold)
             | active.releasing.to(fault_hold))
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
