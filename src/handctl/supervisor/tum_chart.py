"""The TUM hand's chart and parameters (seed 004 Fig. 6.10); the behaviour is in :mod:`.tum`.

Fig. 6.10's grasp pattern, phase by phase: positioning and orientation of
the hand (the fingers stretched to their neutral pose, position control,
while the arm places the hand) → closing the fingers (the middle joints curl
to the pre-grasp shape) → vertical closing (the basic joints flex until every
fingertip touches: the oil-model force estimate rises) → [the grasp check]
→ hold (force control on the oil-model estimates, finger forces from the
force distribution) ↔ manipulation (``move_to``) → vertical opening → opening
the fingers. The figure staggers the fingers in time; here they move
together (a choice: the seed gives no timings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from statemachine import HistoryState, State, StateChart

from handctl.supervisor.phases import Phase


@dataclass(frozen=True)
class TumParams:
    """Thresholds, speeds and timeouts of the TUM sequence (units in the names)."""

    #: finger piston speed while positioning, curling and opening
    stroke_speed_m_s: float = 0.01
    #: basic pistons' speed while closing vertically onto the object
    approach_speed_m_s: float = 0.004
    #: middle-joint curl of each finger's pre-grasp shape ("closing the finger"), f1..f4.
    #: The curl must leave every fingertip outside the object it closes round (the
    #: seed's cuboid: 15 mm across between fingers 1 and 3, 25 mm between 2 and 4, 9 mm
    #: pads): 30° swung the distal links 29 mm inwards and they hit the object before
    #: the vertical closing began. The vertical closing flexes the basic joints, so a tip
    #: meets its face at the full reach of its curled finger; 20° leaves the tips 7 mm
    #: (fingers 2, 4) and 12 mm (1, 3) clear of the faces and meets them with the basic
    #: joints at 5-8° flexion: room to squeeze and to move the grasp ±2 mm along z
    #: (nearly straight fingers could not: "no joint angles reach ...", docs/hand_sequences.md).
    curl_middle_rad: tuple[float, float, float, float] = (math.radians(20.0),) * 4
    #: a finger touches when a drive's force estimate has risen this much in the
    #: vertical closing (above its lowest value there)
    contact_force_n: float = 3.0
    #: how long the force must stay up to count as a contact
    contact_dwell_s: float = 0.05
    #: every finger's least normal force in the distribution. 2.0 N: μΣN = 4 N against the
    #: cuboid's 1.9 N; at 2.5 N the middle pistons need 27-30 N (the 30 N limit: a move's
    #: step was refused at 30.04 N), at 2.0 N 22-24 N. (1.5 N once let the cuboid slide
    #: out after a move, but then the distribution's gravity pointed the wrong way: the
    #: tips pushed the object down with its own weight; see gravity_down.)
    min_normal_force_n: float = 2.0
    #: gravity's direction in the hand frame (palm plane z = 0, z along the extended
    #: fingers): the pattern grasps from above, palm down, so +z (seed §6.4: the cuboid
    #: "held against gravity"; firmware_sim/world/tum.toml). It was -z (the force model's
    #: default): the distribution's tip forces pushed the object down with its weight
    #: instead of holding it up, and the force-controlled hold let it sink and drift
    #: (lock-step: the object 0.3-0.7 mm down and up to 2.8 mm sideways 1.5 s after a move)
    gravity_down: tuple[float, float, float] = (0.0, 0.0, 1.0)
    #: a holding finger whose largest force estimate falls below this has lost contact
    contact_lost_force_n: float = 0.5
    #: how long a lost contact must last to be a slip
    slip_dwell_s: float = 0.1
    #: force tracking error that warns, N
    force_tolerance_n: float = 3.0
    #: the hold's dead band (:mod:`.tum_hold`): a drive whose force estimate is within
    #: this of its set force stands still (rack velocity 0) ...
    hold_rest_band_n: float = 0.3
    #: ... until its error exceeds this, then force control again. Left running at rest
    #: the force law hunted (stick-slip against the seal: the oil model holds F_K while
    #: the piston sticks, so a 0.05-0.2 N error crept the rack until the piston slipped).
    #: 0.3 N is ~3x the estimate's noise on a moving branch (0.05-0.1 N), 1 N well inside
    #: the warning's 3 N and the stiction band's 2·F_R (3-4 N at the hold's pressures).
    hold_resume_band_n: float = 1.0
    #: the closure margin t* must exceed this
    min_closure_margin: float = 0.01
    #: a piston is at its target within this
    reach_tolerance_m: float = 0.0003
    #: fingertip speed while manipulating
    manipulate_speed_m_s: float = 0.005
    #: largest fingertip step of a manipulation path
    path_step_m: float = 0.0005
    #: manipulation targets lie this far inside the object along each normal. 0: the
    #: move's goals go out relative to its first step (supervisor/tum_manipulating.py), so
    #: a squeeze no longer presses the tips in; it only skewed the angles the piston forces
    #: are planned at (1 mm: a step's middle force 30.04 N, refused)
    squeeze_m: float = 0.0
    #: after the planned duration, how long the fingers get to reach the path's end
    manipulate_settle_s: float = 1.0
    #: a move is done once the grasp's translation measured at the fingertips (the
    #: oil-model x_F through each finger's kinematics, the four tips' mean) is within this
    #: of the command; the pistons' reach_tolerance_m is ~12x that at a tip (the lever)
    lift_tolerance_m: float = 0.0002
    #: a manipulation step is sent only while the pistons are within this of it
    max_lead_m: float = 0.003
    #: phase timeouts: positioning, closing, vertical closing, checking, opening
    positioning_timeout_s: float = 5.0
    closing_timeout_s: float = 5.0
    vertical_timeout_s: float = 8.0
    check_timeout_s: float = 1.0
    opening_timeout_s: float = 6.0
    manipulate_margin_s: float = 2.0


class TumChart(StateChart):
    """The TUM sequence inside the shared fault part (``docs/supervisor.md``)."""

    allow_event_without_transition = False
    catch_errors_as_events = False

    disabled = Phase("Disabled", initial=True)

    class active(State.Compound, name="Sequence"):
        idle = Phase("Idle", initial=True)
        positioning = Phase("Positioning the hand", timeout="positioning_timeout_s",
                            on_timeout="failed")
        closing = Phase("Closing the fingers", timeout="closing_timeout_s",
                        on_timeout="failed")
        vertical_closing = Phase("Vertical closing", timeout="vertical_timeout_s",
                                 on_timeout="failed")
        checking = Phase("Checking", timeout="check_timeout_s", on_timeout="failed")
        holding = Phase("Hold (force control)")
        manipulating = Phase("Manipulation", timeout="manipulate_timeout_s",
                             on_timeout="stuck")
        vertical_opening = Phase("Vertical opening", timeout="opening_timeout_s",
                                 on_timeout="stuck")
        opening = Phase("Opening the fingers", timeout="opening_timeout_s",
                        on_timeout="stuck")
        paused = HistoryState()
        #: a resume before anything was paused (a fault at start-up) starts at idle
        no_history = paused.to(idle)

        grasp = idle.to(positioning)
        positioned = positioning.to(closing, cond="at_neutral")
        curled = closing.to(vertical_closing, cond="at_curl")
        contact = vertical_closing.to(checking, cond="all_in_contact")
        no_object = vertical_closing.to(vertical_opening, cond="closed_empty")
        checked = checking.to(holding, cond="grasp_ok")
        rejected = checking.to(vertical_opening, cond="grasp_rejected")
        failed = (positioning.to(opening) | closing.to(opening)
                  | vertical_closing.to(vertical_opening) | checking.to(vertical_opening))
        move = holding.to(manipulating)
        arrived = manipulating.to(holding, cond="path_done")
        release = (idle.to(opening) | positioning.to(opening) | closing.to(opening)
                   | vertical_closing.to(vertical_opening) | checking.to(vertical_opening)
                   | holding.to(vertical_opening) | manipulating.to(vertical_opening))
        lifted_off = vertical_opening.to(opening, cond="basic_open")
        released = opening.to(idle, cond="fingers_open")
        halt = (positioning.to(idle) | closing.to(idle) | vertical_closing.to(idle)
                | manipulating.to(holding) | vertical_opening.to(idle) | opening.to(idle))

    fault_hold = Phase("Hold", timeout="hold_escalate_s", on_timeout="trip", action="hold",
                       severity="hold")
    safe = Phase("Safe state", action="safe_stop", severity="safe")
    recovering = Phase("Recovering", timeout="recover_timeout_s", on_timeout="latch",
                       action="recover", severity="safe")
    stopped = Phase("Stopped", action="safe_stop", severity="stop")

    start = disabled.to(active, cond="healthy")
    slip = active.holding.to(fault_hold, cond="contact_lost") | active.manipulating.to(
        fault_hold, cond="contact_lost")
    stuck = (active.manipulating.to(fault_hold) | active.vertical_opening.to(fault_hold)
             | active.opening.to(fault_hold))
    freeze = active.to(fault_hold)
    thaw = fault_hold.to(active.paused, cond="hold_cleared")
    release = fault_hold.to(active.vertical_opening)
    trip = disabled.to(safe) | active.to(safe) | fault_hold.to(safe)
    reboot = safe.to(recovering, cond="reboot_due")
    recovered = recovering.to(active.paused, cond=["recovery_done", "resume_ok"]) | \
        recovering.to(active.vertical_opening, cond="recovery_done")
    latch = (disabled.to(stopped) | active.to(stopped) | fault_hold.to(stopped)
             | safe.to(stopped) | recovering.to(stopped))
    rearm = safe.to(active) | stopped.to(active)
