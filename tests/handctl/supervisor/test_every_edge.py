"""Every transition of every chart, one observation at a time.

For each edge of each hand's chart the test puts the supervisor in the
edge's source state (by driving its real sequence on an ideal-servo
observation stream), causes the edge's event the way it happens in use — a
request, a phase running out of time with the joints stopped, a fault in the
observation, a cleared fault — and checks that the transition recorded is
exactly that edge. The hand-specific tests check what each transition does;
this one checks that none is unreachable or miswired.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from handctl.actuator import Fault
from handctl.hands.heidari import DEFAULT_PROFILE, load_profile
from handctl.hands.ruth_model import RuthModel
from handctl.hands.srrs_model import SrrsModel
from handctl.hands.tum_model import DRIVES, TumModel
from handctl.supervisor import build, supervisor_class
from handctl.supervisor.offline import offline_hand

MODELS = {"ruth": RuthModel(), "srrs": SrrsModel(), "tum": TumModel(),
          "heidari": load_profile(DEFAULT_PROFILE).model}
CENTRE, RADIUS = np.array([0.0, 0.0, 0.075]), 0.03
FAULT_TOP = ("disabled", "fault_hold", "safe", "recovering", "stopped")


def held_squeeze(sup) -> float:
    """How far the rigid object keeps each finger short of its goal: the squeeze the 3-RRS
    supervisor puts on it (the smaller rotation squeeze while rotating and while holding
    an object it has rotated, the holding squeeze otherwise)."""
    p = sup.params
    held = sup.held
    if sup.state == "rotating" or (held is not None and np.allclose(
            held.goal_rad - held.contact_rad, p.rotate_squeeze_rad)):
        return p.rotate_squeeze_rad
    return p.squeeze_rad


class Rig:
    """A supervisor, its observation stream and an ideal-servo plant for one hand."""

    def __init__(self, hand: str, feed_class, follow_fn, params=None) -> None:
        self.name = hand
        h = offline_hand(hand, MODELS[hand])
        self.sup = build(h) if params is None else supervisor_class(hand)(h, params)
        self.feed = feed_class(h)
        self.follow = follow_fn
        if hand == "ruth":
            self.feed.set(palm_left=math.radians(120.0), palm_right=math.radians(60.0),
                          tendon=0.3)
        elif hand == "srrs":
            self.feed.position[:] = 0.2
        elif hand == "tum":
            self.feed.position[:] = 0.003

    def plant(self, d) -> None:
        s, f = self.sup, self.feed
        if self.name == "ruth":
            self.follow(f, d, blocked={"tendon": 2.0}, free_effort=0.05)
        elif self.name == "srrs":
            if s.state == "closing":
                blocked = dict.fromkeys(f.names, 0.0)
            elif s.state in ("checking", "holding", "rotating"):
                blocked = {j: sp.position - held_squeeze(s) for j, sp in d.setpoints.items()}
            else:
                blocked = None
            self.follow(f, d, blocked=blocked, free_effort=0.02)
        elif self.name == "tum":
            for k in range(4):
                sl = slice(3 * k, 3 * k + 3)
                sps = [d.setpoints.get(n) for n in DRIVES[sl]]
                if all(p is not None and p.position is not None for p in sps):
                    x = np.array([p.position for p in sps])
                    a = MODELS["tum"].angles(x)
                    tip = MODELS["tum"].tip(k, (a.flexion_rad, a.abduction_rad, a.middle_rad))
                    pressing = np.linalg.norm(tip - CENTRE) < RADIUS
                    if not pressing:
                        f.position[sl] = x
                    eff = [p.effort for p in sps]
                    f.effort[sl] = eff if all(e is not None for e in eff) else (
                        5.0 if pressing else 0.0)
                elif all(p is not None and p.effort is not None for p in sps):
                    f.effort[sl] = [p.effort for p in sps]

    def route(self) -> list[tuple[str, dict, str]]:
        """Requests that walk the whole sequence, each with the state it settles in."""
        s = self.sup
        out: list[tuple[str, dict, str]] = [("grasp", {}, "holding")]
        if self.name == "ruth":
            x, y, phi = MODELS["ruth"].pose(math.radians(120.0), math.radians(60.0))
            out.append(("move_to", {"pose": [x + 5.0, y + 5.0, math.degrees(phi)]}, "holding"))
        elif self.name == "srrs":
            out.append(("rotate", {"axis": [0, 0, 1], "angle_deg": 30.0}, "holding"))
        elif self.name == "tum":
            out.append(("move_to", {"offset_mm": [0.0, 0.0, -2.0]}, "holding"))
        out.append(("release", {}, "idle"))
        del s
        return out

    def reach(self, state: str) -> None:
        """Drive the sequence until it is in ``state`` (the plant then stops)."""
        s, f = self.sup, self.feed
        f.step(s, self.plant)
        if s.state == state:
            return
        for method, params, settle in self.route():
            s.request(method, params)
            for _ in range(20000):
                f.step(s, self.plant)
                if s.state == state:
                    return
                # settled: a transition into the settle state (a request that waits, e.g.
                # srrs's rotate while the grip settles, is an event without one)
                if s.state == settle and method != "release" and any(
                        e.target == settle for e in f.decisions[-1].events):
                    break
                if s.state == settle and method == "release":
                    break
        raise AssertionError(f"{self.name}: never reached {state}; at {s.state}")

    def happened(self, source: str, target: str) -> bool:
        """A transition source -> target was recorded; "active" stands for any sequence state."""
        def same(name: str, want: str) -> bool:
            return name == want or (want == "active" and self.sup.parent.get(name) == "active")
        return any(same(e.source, source) and same(e.target, target)
                   for e in self.feed.events() if e.target)


def sequence_edges(hand: str, events: tuple[str, ...]) -> list[tuple[str, str, str]]:
    sup = build(offline_hand(hand, MODELS[hand]))
    return [(hand, e.source, e.target, e.event) for e in sup.edges  # type: ignore[misc]
            if e.event in events and e.source not in FAULT_TOP and e.source != "active"]


CASES = [c for h in MODELS for c in sequence_edges(h, ("release", "halt"))]


@pytest.mark.parametrize(("hand", "source", "target", "event"), CASES)
def test_request_edges(hand, source, target, event, feed_class, follow_fn):
    rig = Rig(hand, feed_class, follow_fn)
    rig.reach(source)
    n = len(rig.feed.events())
    rig.sup.request("release" if event == "release" else "stop", {})
    rig.feed.step(rig.sup)
    new = [(e.source, e.target) for e in rig.feed.events()[n:]]
    assert (source, target) in new, new


def timeout_cases():
    out = []
    for hand in MODELS:
        sup = build(offline_hand(hand, MODELS[hand]))
        for phase in sup.phases.values():
            if phase.timeout and sup.parent.get(phase.id) == "active":
                for e in sup.edges:
                    if e.source == phase.id and e.event == phase.on_timeout:
                        out.append((hand, phase.id, e.target, phase.timeout))
    return out


@pytest.mark.parametrize(("hand", "source", "target", "timeout"), timeout_cases())
def test_timeout_edges(hand, source, target, timeout, feed_class, follow_fn):
    base = build(offline_hand(hand, MODELS[hand]))
    params = base.params
    shared = sum(p.timeout == timeout for p in base.phases.values())
    if hasattr(params, timeout) and shared == 1:   # shorten it so that it runs out first
        params = dataclasses.replace(params, **{timeout: 0.011})
    if (hand, source) == ("tum", "manipulating"):   # the stopped pistons count as not following
        params = dataclasses.replace(params, max_lead_m=1e-6)
    rig = Rig(hand, feed_class, follow_fn, params)
    rig.reach(source)
    if hand == "heidari":
        # open loop: its ramps end on time whatever the servos do; they run late only when
        # the observations come further apart than the ramp's dt cap (a slow loop)
        rig.feed.dt_s = 10 * rig.sup.max_dt_s  # (the cap is two periods of the profile's rate)
    n = len(rig.feed.events())
    for _ in range(4000):               # the joints stop where they are
        rig.feed.step(rig.sup)
        if rig.sup.state != source:
            break
    new = [e for e in rig.feed.events()[n:]]
    assert (new[0].source, new[0].target) == (source, target), [e.message for e in new]
    assert "timeout" in new[0].message


@pytest.mark.parametrize("hand", list(MODELS))
def test_fault_part_edges(hand, feed_class, follow_fn):
    rig = Rig(hand, feed_class, follow_fn)
    s, f = rig.sup, rig.feed
    j = f.names[0]
    # disabled -> stopped (emergency_stop before anything), stopped -> active (rearm)
    s.request("emergency_stop", {})
    f.step(s)
    assert rig.happened("disabled", "stopped")
    s.request("release", {})
    f.step(s, rig.plant)
    assert rig.happened("stopped", "active") and s.top == "active"
    # active -> fault_hold (a bus is gone), fault_hold -> paused (thaw once clear)
    f.faults = [Fault(None, "transport", "gone")]
    f.step(s)
    assert rig.happened("active", "fault_hold")
    f.faults = []
    f.run(s, 100, until=lambda: s.top == "active")
    assert rig.happened("fault_hold", "active")
    # fault_hold -> releasing (a release request once the data are healthy again)
    f.faults = [Fault(None, "transport", "gone")]
    f.step(s)
    f.faults = []
    f.step(s)
    s.request("release", {})
    f.step(s, rig.plant)
    opening = {"tum": "vertical_opening"}.get(hand, "releasing")
    assert rig.happened("fault_hold", opening)
    f.run(s, 3000, rig.plant, until=lambda: s.state == "idle")
    # fault_hold -> stopped (emergency stop while held)
    f.faults = [Fault(None, "transport", "gone")]
    f.step(s)
    s.request("emergency_stop", {})
    f.step(s)
    assert rig.happened("fault_hold", "stopped")
    f.faults = []
    f.step(s)
    s.request("release", {})
    f.step(s, rig.plant)
    f.run(s, 3000, rig.plant, until=lambda: s.state == "idle")
    # active -> safe (a loop half a second late), safe -> active (rearm), safe -> stopped
    f.lateness_s = 0.6
    f.step(s)
    assert rig.happened("active", "safe")
    f.lateness_s = 0.0
    f.step(s)
    s.request("release", {})
    f.step(s, rig.plant)
    assert rig.happened("safe", "active")
    f.run(s, 3000, rig.plant, until=lambda: s.state == "idle")
    f.lateness_s = 0.6
    f.step(s)
    f.lateness_s = 0.0
    s.request("emergency_stop", {})
    f.step(s)
    assert rig.happened("safe", "stopped")
    s.request("release", {})
    f.step(s, rig.plant)
    f.run(s, 3000, rig.plant, until=lambda: s.state == "idle")
    # safe -> recovering (reboot), recovering -> paused (recovered: idle resumes)
    f.faults = [Fault(j, "hardware", "overload", recoverable=True)]
    f.run(s, 200, until=lambda: s.top == "recovering")
    assert rig.happened("safe", "recovering")
    f.faults = []
    f.run(s, 100, until=lambda: s.top == "active")
    assert rig.happened("recovering", "active")
    # recovering -> stopped (the reboot brings no healthy data)
    f.faults = [Fault(j, "hardware", "overload", recoverable=True)]
    f.run(s, 1000, until=lambda: s.top == "stopped")
    assert rig.happened("recovering", "stopped")


@pytest.mark.parametrize("hand", list(MODELS))
def test_trip_from_disabled_and_a_held_grasp_lost_in_recovery(hand, feed_class, follow_fn):
    rig = Rig(hand, feed_class, follow_fn)
    s, f = rig.sup, rig.feed
    f.faults = [Fault(f.names[0], "hardware", "overload", recoverable=True)]
    f.step(s)
    assert rig.happened("disabled", "safe")
    f.faults = []
    f.run(s, 200, until=lambda: s.top == "active")
    rig.reach("holding")
    f.faults = [Fault(f.names[0], "hardware", "overload", recoverable=True)]
    f.run(s, 200, until=lambda: s.top == "recovering")
    f.faults = []
    f.effort[:] = 0.0                           # nothing presses any more
    f.run(s, 100, until=lambda: s.top == "active")
    opening = {"tum": "vertical_opening"}.get(hand, "releasing")
    assert rig.happened("recovering", opening)


@pytest.mark.parametrize("hand", ["ruth", "srrs", "tum"])
def test_slip_in_every_held_phase(hand, feed_class, follow_fn):
    sup = build(offline_hand(hand, MODELS[hand]))
    for source in [e.source for e in sup.edges if e.event == "slip"]:
        rig = Rig(hand, feed_class, follow_fn)
        rig.reach(source)
        rig.feed.effort[:] = 0.0                # the object is gone
        rig.feed.run(rig.sup, 200, until=lambda r=rig: r.sup.top == "fault_hold")
        assert rig.happened(source, "fault_hold"), (hand, source)
