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
  manipulate: ``rotate`` 20° about the hand's z axis through the fixed centre; release.
* **heidari**: grasp open loop to the profile's excursion with the object's radius as
  hint (the model's prediction is checked); manipulate: hold 1 s (nothing is measured,
  nothing can be manipulated); release open loop.
* **tum**: grasp as in Fig. 6.10 (position, close, vertical closing, check, hold);
  manipulate: ``move_to`` ``offset_mm`` [0, 0, 5] (a 5 mm lift); release (vertical
  opening, opening).

Tolerances (planned vs achieved) are stated in :data:`TOLERANCES` with their reasons.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from handctl.daemon.client import ApiError, DaemonClient
from handctl.demo.observe import Event, EventWatcher, TruthSampler, object_pose
from handctl.errors import HandctlError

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
    # the rotation is open-loop IK about the fixed centre; contacts may roll
    "srrs": {"angle_deg": 3.0, "position_mm": 3.0},
    # the lift is force/position control on oil-model estimates (no direct
    # position sensor on the fingertips)
    "tum": {"position_mm": 2.0},
}

#: the one sentence the heidari report always carries
NO_FEEDBACK = ("no feedback: the hobby servos report neither position nor force; the "
               "controller cannot tell whether the object is held. What is shown as "
               "achieved comes from the simulator's ground truth, not from the hand.")


class SequenceFailed(HandctlError):
    """A phase of the user program did not succeed (the demo exits 1 with this)."""


@dataclass
class PhaseRecord:
    """One phase as it ran: its request's reply and how it ended."""

    name: str
    ok: bool
    started_s: float
    ended_s: float
    method: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    reply: Any = None
    ended_by: str = ""
    #: how the program handled refusals on the way (retries)
    notes: list[str] = field(default_factory=list)


@dataclass
class Comparison:
    """Planned vs achieved for one quantity, with its tolerance."""

    what: str
    planned: dict[str, Any]
    achieved: dict[str, Any]
    error: dict[str, float]
    tolerance: dict[str, float]

    @property
    def ok(self) -> bool:
        """Every error within its tolerance (a NaN error fails)."""
        return all(abs(self.error.get(k, math.nan)) <= tol for k, tol in self.tolerance.items())


@dataclass
class ProgramResult:
    """What the user program did."""

    phases: list[PhaseRecord] = field(default_factory=list)
    comparisons: list[Comparison] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    truth: dict[str, dict[str, Any]] = field(default_factory=dict)
    failure: str = ""

    @property
    def ok(self) -> bool:
        return not self.failure and all(p.ok for p in self.phases) and \
            all(c.ok for c in self.comparisons)


class DemoContext:
    """What a user program has: the API, the event stream, the truth (for reporting)."""

    def __init__(self, hand: str, client: DaemonClient, events: EventWatcher,
                 truth: TruthSampler, progress: Callable[[str], None],
                 timeout_scale: float = 1.0) -> None:
        self.hand = hand
        self.client = client
        self.events = events
        self.truth = truth
        self.progress = progress
        self.timeout_scale = timeout_scale
        self.t0 = time.monotonic()
        self.result = ProgramResult()

    def now(self) -> float:
        """Seconds since the program started."""
        return time.monotonic() - self.t0

    def supervisor(self) -> dict[str, Any]:
        """The supervisor's status detail (state, status line, outcome ...)."""
        status = self.client.call("status", {"sections": ["supervisor", "lifecycle"]})
        detail: dict[str, Any] = dict(status["supervisor"].get("detail") or {})
        detail["lifecycle"] = status["lifecycle"]["state"]
        detail["status_line"] = status["supervisor"].get("status", "")
        return detail

    def estimates(self) -> dict[str, Any]:
        """The hand's own estimates (``status`` state.estimates)."""
        est: dict[str, Any] = self.client.call("status", {"sections": ["state"]})["state"] \
            .get("estimates") or {}
        return est

    def run_phase(self, name: str, method: str | None, params: dict[str, Any], *,
                  done_to: str | None, done_from: str | None = None,
                  fail_to: tuple[str, ...] = ("stopped",), timeout_s: float = 15.0,
                  hold_s: float = 0.0) -> PhaseRecord:
        """Send ``method`` (if any), then wait for the transition into ``done_to``
        (from ``done_from``) after the request; a transition into one of ``fail_to``
        first, or no transition within ``timeout_s``, raises :class:`SequenceFailed`."""
        self.progress(name)
        started = self.now()
        after = self.events.last_seq
        record = PhaseRecord(name, False, started, started, method, params)
        self.result.phases.append(record)
        if method is not None:
            record.reply = self._call_retrying(name, method, params, record)
            seen = self.events.wait_for(
                lambda ev: ev.get("kind") == "request" and ev.get("method") == method,
                after_seq=after, timeout_s=5.0)
            if seen is not None:
                after = int(seen["seq"])
        if done_to is not None:
            def matches(ev: Event) -> bool:
                if ev.get("kind") == "lifecycle" and ev.get("to") == "fault":
                    return True  # the daemon faulted: the supervisor is no longer stepped
                # a fault event is a transition into a fault state (fault_hold, safe ...)
                if ev.get("kind") not in ("transition", "fault") \
                        or ev.get("origin") != "supervisor":
                    return False
                to = ev.get("to")
                if to in fail_to:
                    return True
                return to == done_to and (done_from is None or ev.get("from") == done_from)

            deadline = time.monotonic() + timeout_s * self.timeout_scale

            def done_or_safe(ev: Event) -> bool:
                return matches(ev) or (ev.get("origin") == "supervisor"
                                       and ev.get("to") == "safe")

            while True:
                ev = self.events.wait_for(done_or_safe, after_seq=after,
                                          timeout_s=max(0.0, deadline - time.monotonic()))
                if ev is None or ev.get("to") != "safe" or "safe" in fail_to:
                    break
                # The safe state: a recoverable unit is rebooted and the phase resumed
                # (safe -> recovering -> ...) within recover_delay_s; without that the
                # supervisor waits for a new request and this phase cannot finish.
                after = int(ev["seq"])
                left = self.events.wait_for(lambda e: e.get("from") == "safe",
                                            after_seq=after, timeout_s=3.0 * self.timeout_scale)
                if left is None:
                    break
                after = int(left["seq"])
            if ev is not None and ev.get("kind") == "lifecycle":
                raise SequenceFailed(f"{name}: the daemon went to fault: {ev.get('reason')}")
            if ev is None or ev.get("to") != done_to:
                sup = self.supervisor()
                why = (f"went to {ev.get('to')} ({ev.get('message')})" if ev is not None else
                       f"did not reach {done_to} within {timeout_s * self.timeout_scale:g} s")
                outcome = sup.get("outcome") or sup.get("reason") or ""
                raise SequenceFailed(f"{name}: the supervisor {why}; now "
                                     f"{sup.get('status_line')}"
                                     + (f"; {outcome}" if outcome else ""))
            record.ended_by = str(ev.get("message", ""))
        if hold_s > 0:
            time.sleep(hold_s)
            # a monitored hold (a late cycle) thaws back to holding by itself within
            # resume_after_s; anything else (released, stopped) is a failure
            deadline = time.monotonic() + 3.0 * self.timeout_scale
            while True:
                sup = self.supervisor()
                state = sup.get("state")
                if state == "holding":
                    break
                if state not in ("fault_hold",) or time.monotonic() > deadline:
                    raise SequenceFailed(f"{name}: the supervisor left holding: "
                                         f"{sup.get('status_line')}")
                time.sleep(0.05)
            record.ended_by = f"held {hold_s:g} s ({sup.get('status_line')})"
        record.ok = True
        record.ended_s = self.now()
        return record

    def _call_retrying(self, name: str, method: str, params: dict[str, Any],
                       record: PhaseRecord, patience_s: float = 5.0) -> Any:
        """``method``; a refusal because the hand is in a fault state *right now* (a
        hold while a late cycle clears) is retried for ``patience_s``, as a user's
        program would; any other refusal fails the phase."""
        deadline = time.monotonic() + patience_s * self.timeout_scale
        while True:
            try:
                return self.client.call(method, params)
            except ApiError as exc:
                text = str(exc)
                transient = exc.code == -32602 and ("hand is in" in text
                                                    or "(state fault_hold)" in text)
                if not transient or time.monotonic() > deadline:
                    raise SequenceFailed(f"{name}: {method} refused: {exc}") from None
                note = f"{method} refused while {str(exc).split(': ', 2)[-1][:120]}; retried"
                if note not in record.notes:
                    record.notes.append(note)
                time.sleep(0.2)

    def activate(self, attempts: int = 3) -> None:
        """``activate`` the daemon (inactive -> active), as a user's start-up script
        would: a device that did not answer in time (a loaded bus) is tried again; a
        device that refuses (a servo with a latched overload) is recovered first
        (``recover``: reboot, settings restored; it needs the fault state)."""
        failures: list[str] = []
        for _ in range(attempts):
            try:
                self.client.call("activate")
                break
            except ApiError as exc:
                if exc.code != -32001:
                    raise SequenceFailed(f"activate refused: {exc}") from None
                failures.append(str(exc))
                self.progress(f"activate failed ({str(exc)[:100]}); trying again")
            try:
                state = self.client.call("status", {"sections": ["lifecycle"]})["lifecycle"]
                if state["state"] == "fault" or "HardwareError" in failures[-1]:
                    if state["state"] != "fault":
                        self.client.call("emergency_stop",
                                         {"reason": "demo: recover a device that refused "
                                                    "activation"})
                    self.client.call("recover")
            except ApiError as exc:
                raise SequenceFailed(f"activate failed ({failures[-1]}); recovery failed: "
                                     f"{exc}") from None
        else:
            raise SequenceFailed(f"activate failed {attempts} times; last: {failures[-1]}")
        for failure in failures:
            self.result.notes.append(f"activation failed ({failure}); tried again")

    def snap(self, label: str) -> dict[str, Any]:
        """Record the truth now under ``label`` and return it."""
        truth = self.truth.latest()
        self.result.truth[label] = truth
        return truth


# -- per-profile programs ---------------------------------------------------------------------
def _release(ctx: DemoContext, done_to: str = "idle") -> None:
    ctx.run_phase("release", "release", {}, done_to=done_to, timeout_s=15.0)
    ctx.snap("released")


def ruth(ctx: DemoContext) -> None:
    """Grasp by tendon current, move the object on the map, release."""
    ctx.run_phase("grasp", "grasp", {}, done_to="holding",
                  fail_to=("releasing", "idle", "stopped"), timeout_s=15.0)
    before = object_pose("ruth", ctx.snap("grasped"))
    est = ctx.estimates()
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
    axis, angle = [0.0, 0.0, 1.0], 20.0
    ctx.run_phase("manipulate", "rotate", {"axis": axis, "angle_deg": angle},
                  done_to="holding", done_from="rotating",
                  fail_to=("releasing", "idle", "stopped"), timeout_s=25.0)
    r1 = np.asarray(ctx.snap("manipulated")["object"]["rotation"], dtype=float)
    rel = r1 @ r0.T
    achieved = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(rel) - 1) / 2))))
    vec = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
    signed = achieved * (1.0 if float(vec @ np.asarray(axis)) >= 0 else -1.0)
    ctx.result.comparisons.append(Comparison(
        "object rotation about the hand's z axis, deg (relative to the grasp)",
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
    """Fig. 6.10: position, close, vertical closing, check, hold; lift 5 mm; open."""
    ctx.run_phase("grasp", "grasp", {}, done_to="holding",
                  fail_to=("vertical_opening", "opening", "idle", "stopped"), timeout_s=25.0)
    p0 = object_pose("tum", ctx.snap("grasped"))["position_mm"]
    offset = [0.0, 0.0, 5.0]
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
    return ctx.result
