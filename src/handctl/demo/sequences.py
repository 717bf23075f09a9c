"""The demo's user program per profile: grasp → manipulate → release through the API.

Each program is what a user's own script would do with
:class:`~handctl.daemon.client.DaemonClient`: send a request, then wait for
the supervisor's transition that means it is done (seen on the event stream,
:class:`~handctl.demo.observe.EventWatcher`), and fail with the reason when the
supervisor goes elsewhere (a rejected grasp opens the hand, a latched stop) or
when it takes too long. Ground truth from the simulator's backdoor is read
only to *report* what happened (planned vs achieved); it never steers the
program.

* **ruth**: grasp (the tendon closes by current until it stalls on the object; the
  grasp is checked); manipulate: ``move_to`` the object 5 mm along −x, turned −5°,
  from where it was grasped (the map's nearest pose is the plan); release.
* **srrs**: grasp (fingers close by current, the contact triangle is checked);
  manipulate: ``rotate`` 10° about the hand's x axis through the fixed centre, what one
  grasp carries (about +z the R2 return springs unload the contacts: ~2° per grasp,
  larger turns need release-regrasp cycles with the object held by its socket, which
  the demo's free sphere does not have; docs/hand_sequences.md); release.
* **heidari**: grasp open loop to the profile's excursion with the object's radius as
  hint (the model's prediction is checked); manipulate: hold 1 s (nothing is measured,
  nothing can be manipulated); release open loop.
* **tum**: grasp as in Fig. 6.10 (position, close, vertical closing, check, hold);
  manipulate: ``move_to`` ``offset_mm`` [0, 0, -2] (a 2 mm lift towards the palm);
  release (vertical opening, opening).

Tolerances (planned vs achieved) are stated in :data:`TOLERANCES` with their reasons.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from handctl.demo.context import Comparison, DemoContext, ProgramResult, SequenceFailed
from handctl.demo.observe import object_pose

__all__ = ["NO_FEEDBACK", "PROGRAMS", "TOLERANCES", "DemoContext", "ProgramResult",
           "SequenceFailed", "run_program"]

#: how far the achieved object pose may be from the planned one
TOLERANCES: dict[str, dict[str, float]] = {
    # The object: the map plans the centroid of the fingers' bases P2 P3 P4 (the
    # controller's object pose); the simulated object sits where the three closing
    # fingers meet it, near the incentre of that triangle. The two coincide only for
    # an equilateral triangle (the start pose); after this move they are 3.6-3.8 mm
    # apart (measured in every run, the incentre 0.6 mm from the object). 5 mm and 2°
    # allow that model difference plus the palm's own error below.
    "ruth": {"position_mm": 5.0, "angle_deg": 2.0},
    # The palm itself (the centroid of the fingers' bases P2 P3 P4 and its angle in
    # the world's truth): the path ends within reach_tolerance_rad = 0.03 rad of the
    # last waypoint on each crank (≈ 0.75 mm at 25 mm), and the map's pose for a grid
    # point is exact to its grid (300 intervals).
    "ruth_palm": {"position_mm": 1.5, "angle_deg": 1.0},
    # the rotation is open loop (IK through the grasp's compliance model, no sensor on
    # the object): 0.45° off in lock-step; the daemon on a loaded machine adds the
    # fingers' tracking lag at the end of the move
    "srrs": {"angle_deg": 3.0, "position_mm": 3.0},
    # the lift ends when the fingertips' translation, estimated from the oil-model
    # piston positions through the finger kinematics, is within 0.2 mm of the command
    # (no sensor on the object); the world's object then lies 0.24-0.31 mm short
    # (-1.69..-1.76 of -2 mm in lock-step and through the daemon, sideways <= 0.63 mm):
    # the bound of the end-to-end test, 0.5 mm
    "tum": {"position_mm": 0.5},
}

#: the one sentence the heidari report always carries
NO_FEEDBACK = ("no feedback: the hobby servos report neither position nor force; the "
               "controller cannot tell whether the object is held. What is shown as "
               "achieved comes from the simulator's ground truth, not from the hand.")


# -- per-profile programs ---------------------------------------------------------------------
def _release(ctx: DemoContext, done_to: str = "idle") -> None:
    ctx.run_phase("release", "release", {}, done_to=done_to, timeout_s=15.0)
    ctx.snap("released")


def ruth(ctx: DemoContext) -> None:
    """Grasp by tendon current, move the object on the map, release."""
    ctx.run_phase("grasp", "grasp", {}, done_to="holding",
                  fail_to=("releasing", "idle", "stopped"), timeout_s=15.0)
    before = object_pose("ruth", ctx.snap("grasped"))
    est = ctx.estimates("palm_x_mm", "palm_y_mm", "palm_phi_rad")
    x0, y0 = float(est["palm_x_mm"]), float(est["palm_y_mm"])
    phi0 = math.degrees(float(est["palm_phi_rad"]))
    target = [round(x0 - 5.0, 3), round(y0, 3), round(phi0 - 5.0, 3)]
    rec = ctx.run_phase("manipulate", "move_to", {"pose": target}, done_to="holding",
                        done_from="manipulating", fail_to=("releasing", "idle", "stopped"),
                        timeout_s=20.0)
    moved = ctx.snap("manipulated")
    after = object_pose("ruth", moved)
    planned = rec.reply["planned_pose"]
    mech = moved.get("mechanism") or {}
    centroid = [1e3 * float(v) for v in mech.get("centroid_m") or [math.nan, math.nan]]
    phi = math.degrees(float(mech.get("phi_rad", math.nan)))
    ctx.result.comparisons.append(Comparison(
        "palm pose [x_mm, y_mm, phi_deg] (centroid of P2 P3 P4 and its angle, world truth) "
        "after move_to",
        {"pose": planned}, {"pose": [*centroid, phi]},
        {"position_mm": math.hypot(centroid[0] - planned[0], centroid[1] - planned[1]),
         "angle_deg": phi - planned[2]}, TOLERANCES["ruth_palm"]))
    err = {"position_mm": math.hypot(after["position_mm"][0] - planned[0],
                                     after["position_mm"][1] - planned[1]),
           "angle_deg": after["angle_deg"] - planned[2]}
    ctx.result.comparisons.append(Comparison(
        "object pose [x_mm, y_mm, yaw_deg] after move_to (planned: the map's nearest pose)",
        {"pose": planned, "requested": target},
        {"pose": [after["position_mm"][0], after["position_mm"][1], after["angle_deg"]],
         "before": [before["position_mm"][0], before["position_mm"][1],
                    before["angle_deg"]]},
        err, TOLERANCES["ruth"]))
    _release(ctx)


def srrs(ctx: DemoContext) -> None:
    """Grasp by current, rotate about the fixed centre, release."""
    ctx.run_phase("grasp", "grasp", {}, done_to="holding",
                  fail_to=("releasing", "idle", "stopped"), timeout_s=15.0)
    r0 = np.asarray(ctx.snap("grasped")["object"]["rotation"], dtype=float)
    axis, angle = [1.0, 0.0, 0.0], 10.0
    ctx.run_phase("manipulate", "rotate", {"axis": axis, "angle_deg": angle},
                  done_to="holding", done_from="rotating",
                  fail_to=("releasing", "idle", "stopped"), timeout_s=25.0)
    r1 = np.asarray(ctx.snap("manipulated")["object"]["rotation"], dtype=float)
    rel = r1 @ r0.T
    achieved = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(rel) - 1) / 2))))
    vec = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
    signed = achieved * (1.0 if float(vec @ np.asarray(axis)) >= 0 else -1.0)
    ctx.result.comparisons.append(Comparison(
        "object rotation about the hand's x axis, deg (relative to the grasp)",
        {"angle_deg": angle, "axis": axis}, {"angle_deg": signed},
        {"angle_deg": signed - angle}, {"angle_deg": TOLERANCES["srrs"]["angle_deg"]}))
    _release(ctx)


def heidari(ctx: DemoContext) -> None:
    """Open-loop grasp with the object's radius as hint, hold, release."""
    ctx.result.notes.append(NO_FEEDBACK)
    radius_mm = 1e3 * float(ctx.snap("start")["object"]["radius_m"])
    rec = ctx.run_phase("grasp", "grasp", {"object_radius_mm": radius_mm},
                        done_to="holding", fail_to=("releasing", "idle", "stopped"),
                        timeout_s=15.0)
    ctx.run_phase("manipulate", None, {}, done_to=None, hold_s=1.0)
    held = ctx.snap("grasped")
    prediction = (rec.reply or {}).get("prediction") or {}
    ctx.result.comparisons.append(Comparison(
        "grasp: the seed model's prediction vs the world (open loop: not measured)",
        {"encloses": prediction.get("encloses"), "free_arc_deg": prediction.get("free_arc_deg")},
        {"encloses": held.get("encloses"), "free_arc_deg": held.get("max_gap_deg"),
         "contacts": len(held.get("contacts") or [])},
        {"encloses": 0.0 if held.get("encloses") and prediction.get("encloses") else 1.0},
        {"encloses": 0.0}))
    _release(ctx)


def tum(ctx: DemoContext) -> None:
    """Fig. 6.10: position, close, vertical closing, check, hold; lift 2 mm; open."""
    # held 1 s before the move: the world's support of the object (where the hand was
    # positioned round it) fades once the fingers hold it still (0.3 s + 0.2 s)
    ctx.run_phase("grasp", "grasp", {}, done_to="holding",
                  fail_to=("vertical_opening", "opening", "idle", "stopped"), timeout_s=25.0,
                  hold_s=1.0)
    p0 = object_pose("tum", ctx.snap("grasped"))["position_mm"]
    # 2 mm up: towards the palm, against gravity (the palm faces down); the curled fingers
    # cannot reach further away from the palm than where they hold the object
    offset = [0.0, 0.0, -2.0]
    ctx.run_phase("manipulate", "move_to", {"offset_mm": offset}, done_to="holding",
                  done_from="manipulating", fail_to=("vertical_opening", "idle", "stopped"),
                  timeout_s=20.0)
    p1 = object_pose("tum", ctx.snap("manipulated"))["position_mm"]
    moved = [b - a for a, b in zip(p0, p1, strict=True)]
    ctx.result.comparisons.append(Comparison(
        "object displacement [dx, dy, dz] mm in the hand frame after move_to",
        {"offset_mm": offset}, {"offset_mm": moved},
        {"position_mm": math.dist(moved, offset)}, TOLERANCES["tum"]))
    _release(ctx)


#: profile -> its user program
PROGRAMS: dict[str, Callable[[DemoContext], None]] = {
    "ruth": ruth, "srrs": srrs, "heidari": heidari, "tum": tum}


def run_program(ctx: DemoContext) -> ProgramResult:
    """Run the hand's program; a failed phase is recorded in ``failure``, not raised."""
    try:
        PROGRAMS[ctx.hand](ctx)
    except SequenceFailed as exc:
        ctx.result.failure = str(exc)
    for label in ("grasped", "manipulated"):
        truth = ctx.result.truth.get(label)
        if truth is not None and object_pose(ctx.hand, truth)["dropped"]:
            # the world knows what the controller may not: say it plainly
            dropped: dict[str, Any] = next(
                (e for e in truth.get("events") or [] if e.get("kind") == "drop"), {})
            ctx.result.notes.append(
                f"the simulator's truth says the object was dropped by the end of the "
                f"{label} phase (world time {dropped.get('t_s', '?')} s) while the "
                "supervisor went on as if it held it")
            ctx.result.failure = ctx.result.failure or \
                f"the object was dropped ({label}; simulator truth)"
            break
    return ctx.result
