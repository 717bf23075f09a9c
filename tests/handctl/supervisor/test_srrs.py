"""3-RRS sequence: torque-mode closing, contact-triangle check, release-regrasp rotation."""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import Executor, Future

import numpy as np
import pytest

from handctl.hands.srrs_model import SrrsModel
from handctl.supervisor.offline import offline_hand
from handctl.supervisor.requests import RequestError
from handctl.supervisor.srrs import SrrsSupervisor
from handctl.supervisor.srrs_chart import FINGERS, SrrsParams

MODEL = SrrsModel()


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


@pytest.fixture
def rig(feed_class, follow_fn):
    hand = offline_hand("srrs", MODEL)
    sup = SrrsSupervisor(hand)
    feed = feed_class(hand)
    feed.set(finger1=0.2, finger2=0.2, finger3=0.2)
    contact = {f: 0.0 for f in FINGERS}   # the design object: θ1 = 0 touches it

    def plant(d):
        # closing: the object stops each finger at its contact; held (checking, holding,
        # rotating): the rigid object keeps every finger squeeze_rad short of its goal
        if sup.state == "closing":
            blocked = contact
        elif sup.state in ("checking", "holding", "rotating"):
            blocked = {f: sp.position - held_squeeze(sup) for f, sp in d.setpoints.items()}
        else:
            blocked = None
        follow_fn(feed, d, blocked=blocked, free_effort=0.02)
    return sup, feed, plant, contact


def to_holding(sup, feed, plant, settle=True):
    """Grasp and hold; ``settle``: also let the grip settle (a rotation waits for it)."""
    feed.step(sup, plant)
    sup.request("grasp", {"object_mass_kg": 0.1})
    feed.run(sup, 2000, plant, until=lambda: sup.state == "holding")
    assert sup.state == "holding", sup.status()
    if settle:
        feed.run(sup, int(sup.params.regrasp_settle_s / feed.dt_s) + 1, plant)


def test_a_rotation_waits_for_the_grip_to_settle(rig):
    """Turning while the holder (operator, socket) still lets go fights it: the fingers
    slipped at once in the demo; the request waits regrasp_settle_s in holding."""
    sup, feed, plant, _ = rig
    to_holding(sup, feed, plant, settle=False)
    t_held = feed.t_s
    sup.request("rotate", {"axis": [1.0, 0.0, 0.0], "angle_deg": 5.0})
    feed.step(sup, plant)
    assert sup.state == "holding"
    assert any("rotate waits: the grip settles" in e.message for e in feed.events("request"))
    feed.run(sup, 400, plant, until=lambda: sup.state == "rotating")
    assert sup.state == "rotating"
    assert feed.t_s - t_held >= sup.params.regrasp_settle_s


def edges(feed):
    return [(e.source, e.target) for e in feed.events() if e.target]


def test_grasp_estimates_the_contact_triangle_and_checks_it(rig):
    sup, feed, plant, _ = rig
    to_holding(sup, feed, plant)
    assert edges(feed)[:5] == [("disabled", "idle"), ("idle", "preshape"),
                               ("preshape", "closing"), ("closing", "checking"),
                               ("checking", "holding")]
    tips = np.asarray(sup.held.grasp.contacts_mm)
    assert np.linalg.norm(tips, axis=1) == pytest.approx(MODEL.design.r_sph_mm)
    assert tips == pytest.approx(MODEL.design.home_tips_mm, abs=1e-9)   # θ1 = 0: home triangle
    tests = next(e for e in feed.events() if e.source == "checking").values["grasp_ok"]["tests"]
    assert set(tests) == {"edwards_stable", "force_closure", "friction_cone"}
    cone = tests["friction_cone"]["value"]
    assert cone["min_margin_n"] > 0 and cone["torque_nm"] == pytest.approx(
        MODEL.torque_per_amp_nm * sup.params.grasp_current_a)
    for f in FINGERS:
        sp = feed.last.setpoints[f]
        assert sp.position == pytest.approx(sup.params.squeeze_rad)
        assert sp.effort == sup.params.grasp_current_a


def test_large_rotation_by_release_regrasp_cycles(rig, limits_fn):
    sup, feed, plant, _ = rig
    to_holding(sup, feed, plant)
    reply = sup.request("rotate", {"axis": [0.0, 0.0, 1.0], "angle_deg": 45.0})
    assert reply["cycles"] == 3 and reply["cycle_deg"] == pytest.approx([20.0, 20.0, 5.0])
    feed.run(sup, 20000, plant, until=lambda: sup.state == "holding"
             and ("rotating", "holding") in edges(feed))
    path = [e for e in edges(feed) if e[0] in ("rotating", "regrasp_opening", "checking")]
    assert path[-7:] == [("rotating", "regrasp_opening"), ("regrasp_opening", "closing"),
                         ("checking", "rotating"), ("rotating", "regrasp_opening"),
                         ("regrasp_opening", "closing"), ("checking", "rotating"),
                         ("rotating", "holding")]
    assert sup.rotated_rad == pytest.approx(math.radians(45.0))
    assert "rotated 45.0°" in sup.outcome and "open loop" in sup.outcome
    assert all(not limits_fn(sup.hand, d) for d in feed.decisions)


def test_the_rotation_commands_the_open_loop_ik(rig):
    sup, feed, plant, _ = rig
    to_holding(sup, feed, plant)
    sup.request("rotate", {"axis": [1.0, 0.0, 0.0], "angle_deg": 10.0})
    feed.run(sup, 5000, plant, until=lambda: sup.state == "holding"
             and ("rotating", "holding") in edges(feed))
    from handctl.kinematics.srrs import hand_forward
    rot = hand_forward(MODEL.design, sup.held.grasp.contacts_mm, MODEL.theta(feed.position))
    angle = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(rot) - 1) / 2))))
    assert angle == pytest.approx(10.0, abs=0.05)   # the commanded angles realise the turn


class NextCycle(Executor):
    """A worker whose jobs finish between two cycles (deterministic: the daemon's thread,
    whose results arrive cycles after they were submitted)."""

    def __init__(self) -> None:
        self.jobs: list[tuple[Future, object, tuple, dict]] = []

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[override]
        future: Future = Future()
        self.jobs.append((future, fn, args, kwargs))
        return future

    def run_pending(self) -> None:
        jobs, self.jobs = self.jobs, []
        for future, fn, args, kwargs in jobs:
            future.set_result(fn(*args, **kwargs))


@pytest.mark.parametrize("worker", [False, True], ids=["in-step", "worker"])
def test_a_regrasp_that_lands_elsewhere_plans_the_next_cycle_from_there(rig, worker):
    """Was: a regrasp further than 0.05 rad from the planned grasp stopped the rotation
    (the light-bulb task's regrasps always land a few hundredths off). Now the next cycle
    is planned from the grasp the regrasp found, for what is left of the rotation — also
    on the daemon's worker, whose plan arrives in a later cycle (that path once raised
    UnboundLocalError through the daemon)."""
    sup, feed, step_plant, contact = rig
    plant = step_plant
    if worker:
        pool = NextCycle()
        sup.use_worker(pool)

        def plant(d):
            step_plant(d)
            pool.run_pending()      # what was submitted this cycle is done by the next
    to_holding(sup, feed, plant)
    sup.request("rotate", {"axis": [0.0, 0.0, 1.0], "angle_deg": 30.0})
    feed.run(sup, 10000, plant, until=lambda: sup.state == "regrasp_opening")
    for f in FINGERS:
        contact[f] = 0.2                    # the object moved: a different grasp
    feed.run(sup, 10000, plant, until=lambda: sup.state == "rotating")
    assert sup.task is not None
    assert sup.task.grasp_theta == pytest.approx(MODEL.theta([0.2, 0.2, 0.2]))
    # the second cycle's IK path starts at the new grasp and turns what is left
    assert sup.task.paths[1][0] == pytest.approx(MODEL.theta([0.2, 0.2, 0.2]), abs=1e-9)
    assert sup.task.segments[1] == pytest.approx(math.radians(10.0))
    feed.run(sup, 10000, plant, until=lambda: sup.state == "holding")
    assert sup.task is None and "rotated 30.0° in 2 cycle(s)" in sup.outcome, sup.outcome
    # the rigid model cannot estimate a regrasp's turn: the report says so
    assert "1 not estimated" in sup.outcome


def test_a_regrasp_that_fails_its_check_ends_the_rotation_with_the_reason(rig):
    sup, feed, plant, contact = rig
    to_holding(sup, feed, plant)
    sup.request("rotate", {"axis": [0.0, 0.0, 1.0], "angle_deg": 30.0})
    feed.run(sup, 10000, plant, until=lambda: sup.state == "regrasp_opening")
    contact.update(finger1=0.6, finger2=-0.3, finger3=-0.3)   # a lopsided grasp
    feed.run(sup, 10000, plant, until=lambda: sup.state in ("releasing", "holding"))
    assert sup.state == "releasing", sup.status()
    assert sup.outcome.startswith("grasp rejected") and "regrasp of cycle 2" in sup.outcome


def test_rotate_requests_are_refused_before_anything_moves(rig):
    sup, feed, plant, _ = rig
    feed.step(sup, plant)
    with pytest.raises(RequestError, match="no object is held"):
        sup.request("rotate", {"axis": [0, 0, 1], "angle_deg": 10})
    to_holding(sup, feed, plant)
    with pytest.raises(RequestError) as e:
        sup.request("rotate", {"axis": [0, 0, 0], "angle_deg": 10})
    assert e.value.field == "axis"
    with pytest.raises(RequestError) as e:
        sup.request("rotate", {"axis": [0, 0, 1]})
    assert e.value.field == "angle_deg" and "required" in str(e.value)
    few = SrrsSupervisor(sup.hand, dataclasses.replace(SrrsParams(), max_cycles=2))
    few.held, few._leaf, few.obs = sup.held, "holding", sup.obs
    with pytest.raises(RequestError, match="max_cycles"):
        few.request("rotate", {"axis": [0, 0, 1], "angle_deg": 90})
    with pytest.raises(RequestError, match="move_to"):
        sup.request("move_to", {"pose": [0, 0, 0]})


def test_a_finger_that_closes_fully_finds_no_object(rig):
    sup, feed, plant, contact = rig
    contact["finger2"] = 10.0               # nothing in finger 2's way
    feed.step(sup, plant)
    sup.request("grasp", {})
    feed.run(sup, 3000, plant, until=lambda: sup.state == "releasing")
    assert ("closing", "releasing") in edges(feed) and "finger 2" in sup.outcome


def test_slip_while_rotating(rig):
    sup, feed, plant, _ = rig
    to_holding(sup, feed, plant)
    sup.request("rotate", {"axis": [0, 0, 1], "angle_deg": 10})
    feed.run(sup, 5, plant)
    assert sup.state == "rotating"
    feed.run(sup, 100, lambda d: feed.set(finger3_effort=0.0),
             until=lambda: sup.top == "fault_hold")
    assert sup.top == "fault_hold" and "slip" in sup.reason


def test_recovery_resumes_a_grasp_that_still_presses(rig):
    from handctl.actuator import Fault
    sup, feed, plant, _ = rig
    to_holding(sup, feed, plant)
    feed.faults = [Fault("finger1", "hardware", "overload", recoverable=True)]
    feed.run(sup, 100, until=lambda: sup.top == "recovering")
    feed.faults = []
    d = feed.run(sup, 50, until=lambda: sup.top == "active")
    assert sup.state == "holding" and d.action == "enable"


def test_an_object_too_heavy_for_the_grasp_torque_is_rejected(rig):
    sup, feed, plant, _ = rig
    feed.step(sup, plant)
    sup.request("grasp", {"object_mass_kg": 5.0})
    feed.run(sup, 2000, plant, until=lambda: sup.state == "releasing")
    assert ("checking", "releasing") in edges(feed)
    assert "friction_cone FAILED" in sup.outcome and "min_margin_n" in sup.outcome


def test_a_read_that_misses_a_finger_does_not_end_the_closing(rig):
    """Was: a timed-out read of one finger (NaN) in the cycle the last contact was
    confirmed went into the grasp estimate; the supervisor raised and latched the safe
    state ("supervisor error ... restart the daemon")."""
    sup, feed, plant, contact = rig
    contact["finger1"] = -0.1            # finger 1 touches first
    missed = feed.i("finger1")

    def plant_missing(d):
        plant(d)
        if sup.in_contact[0]:            # from then on finger 1's reads fail
            feed.position[missed] = np.nan
            feed.effort[missed] = np.nan

    feed.step(sup, plant)
    sup.request("grasp", {"object_mass_kg": 0.1})
    feed.run(sup, 3000, plant_missing, until=lambda: (sup.in_contact[1] and sup.in_contact[2])
             or sup.state not in ("idle", "preshape", "closing"))
    feed.run(sup, 100, plant_missing)
    assert sup.state == "closing", sup.status()["status"]
    assert all(sup.in_contact) and "error" not in sup.status()["status"]
    feed.run(sup, 2000, plant, until=lambda: sup.state == "holding")   # the reads come back
    assert sup.state == "holding", sup.status()["status"]
    assert np.all(np.isfinite(sup.held.contact_rad))


def test_a_hold_during_the_check_resumes_with_the_grasp_found_before_it(rig):
    """As RUTH's (found by the soak): a thaw into checking on a cycle whose read missed a
    finger rebuilt the grasp from a NaN contact angle."""
    from handctl.actuator import Fault

    sup, feed, plant, _ = rig
    feed.step(sup, plant)
    sup.request("grasp", {"object_mass_kg": 0.1})
    feed.run(sup, 2000, plant, until=lambda: sup.state == "checking")
    assert sup.state == "checking" and sup.held is not None
    contact = sup.held.contact_rad.copy()
    feed.late_step(sup, plant)
    assert sup.top == "fault_hold"
    k = feed.i("finger2")
    saved = feed.position[k]
    feed.position[k] = math.nan
    feed.faults = [Fault("finger2", "timeout", "no reply")]
    feed.run(sup, 100, until=lambda: sup.top == "active")
    assert sup.state == "checking"
    assert np.array_equal(sup.held.contact_rad, contact) and np.isfinite(contact).all()
    feed.position[k], feed.faults = saved, []
    feed.run(sup, 400, plant, until=lambda: sup.state == "holding")
    assert sup.state == "holding", sup.status()["reason"]


def test_a_rotation_planned_in_one_grasp_never_opens_the_hand(rig, monkeypatch):
    """Its reply asked for no socket: even if the fingers' estimate falls short of the
    request (a cycle that ended short), the hand holds instead of regrasping for the
    rest (without a socket an opened hand drops the object)."""
    import handctl.supervisor.srrs_rotating as rotating

    sup, feed, plant, _ = rig
    to_holding(sup, feed, plant)
    monkeypatch.setattr(rotating, "estimated_turn", lambda *a: np.radians([5.0, 0.0, 0.0]))
    reply = sup.request("rotate", {"axis": [1.0, 0.0, 0.0], "angle_deg": 10.0})
    assert reply["cycles"] == 1 and "regrasps" not in reply
    feed.run(sup, 5000, plant, until=lambda: sup.state == "holding"
             and ("rotating", "holding") in edges(feed))
    assert ("rotating", "regrasp_opening") not in edges(feed)
    assert sup.task is None and "rotated 5.0° in 1 cycle(s)" in sup.outcome, sup.outcome
