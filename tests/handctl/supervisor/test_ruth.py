"""RUTH sequence, one observation at a time: every transition of its chart."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from handctl.actuator import Fault, Joint, Setpoint
from handctl.hands.base import Hand
from handctl.hands.ruth_model import RuthModel
from handctl.supervisor.offline import JOINT_TABLES, OfflineGroup, offline_hand
from handctl.supervisor.requests import RequestError
from handctl.supervisor.ruth import RuthSupervisor
from handctl.supervisor.ruth_chart import RuthParams

CONTACT = 2.0          # tendon angle where the object stops the fingers, rad
START = {"palm_left": math.radians(120.0), "palm_right": math.radians(60.0), "tendon": 0.3}

#: one model for the whole module (the manipulation map is built once)
MODEL = RuthModel()


@pytest.fixture
def rig(feed_class, follow_fn):
    hand = offline_hand("ruth", MODEL)
    sup = RuthSupervisor(hand)
    feed = feed_class(hand)
    feed.set(**START)

    def plant(d, blocked=CONTACT):
        follow_fn(feed, d, blocked={"tendon": blocked} if blocked is not None else None,
                  free_effort=0.05)
    return sup, feed, plant


def to_holding(sup, feed, plant, **grasp):
    feed.step(sup, plant)
    sup.request("grasp", grasp)
    feed.run(sup, 1000, plant, until=lambda: sup.state == "holding")
    assert sup.state == "holding", sup.status()


def transitions(feed):
    return [(e.source, e.target) for e in feed.events() if e.target]


def test_first_healthy_observation_enables_and_nothing_moves(rig):
    sup, feed, _plant = rig
    assert sup.state == "disabled"
    d = feed.step(sup)
    assert (sup.top, sup.state) == ("active", "idle")
    assert d.action == "enable" and d.setpoints == {} and d.severity == "ok"
    d = feed.step(sup)
    assert d.action == "none" and d.setpoints == {}


def test_full_sequence_grasp_check_move_release(rig, limits_fn):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    path = transitions(feed)
    assert path[:5] == [("disabled", "idle"), ("idle", "preshape"), ("preshape", "closing"),
                        ("closing", "checking"), ("checking", "holding")]
    contact = next(e for e in feed.events() if e.source == "closing")
    values = contact.values["contact_detected"]
    assert values["current_a"] >= values["threshold_a"]
    assert values["still_s"] >= values["dwell_s"]
    assert abs(values["tendon_rad"] - CONTACT) < 1e-12
    check = next(e for e in feed.events() if e.source == "checking").values["grasp_ok"]
    assert check["tests"]["edwards_stable"]["passed"]
    assert check["tests"]["force_closure"]["value"]["margin"] > 0.01
    hold = feed.last.setpoints["tendon"]
    assert hold.position == pytest.approx(CONTACT + sup.params.squeeze_rad)
    assert hold.effort == sup.params.grasp_current_a

    x, y, phi = MODEL.pose(START["palm_left"], START["palm_right"])
    reply = sup.request("move_to", {"pose": [x + 5.0, y + 5.0, math.degrees(phi) + 5.0]})
    assert reply["steps"] > 10 and max(abs(v) for v in reply["pose_error"][:2]) < 1.0
    feed.run(sup, 2000, plant, until=lambda: sup.state == "holding")
    assert sup.state == "holding"
    assert transitions(feed)[-2:] == [("holding", "manipulating"), ("manipulating", "holding")]
    here = MODEL.pose(feed.position[0], feed.position[1])
    assert here[:2] == pytest.approx(reply["planned_pose"][:2], abs=1.0)
    sup.request("release", {})
    feed.run(sup, 1000, plant, until=lambda: sup.state == "idle")
    assert transitions(feed)[-2:] == [("holding", "releasing"), ("releasing", "idle")]
    assert all(not limits_fn(sup.hand, d) for d in feed.decisions)


def test_manipulation_path_is_equal_steps_and_never_leads_the_palm(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    x, y, phi = MODEL.pose(START["palm_left"], START["palm_right"])
    sup.request("move_to", {"pose": [x - 6.0, y + 4.0, math.degrees(phi)]})
    feed.step(sup, plant)
    assert sup.state == "manipulating"
    path = sup.move.plan.path_rad
    steps = path[1:] - path[:-1]
    assert steps.max(axis=0) == pytest.approx(steps.min(axis=0))   # Algorithm 2
    # the palm stops: the setpoint may lead the measured palm by at most max_lead_rad
    frozen = feed.position[:2].copy()
    for _ in range(200):
        d = feed.step(sup)
        for k, j in enumerate(("palm_left", "palm_right")):
            if j in d.setpoints:
                lead = abs(d.setpoints[j].position - frozen[k])
                assert lead <= sup.params.max_lead_rad + sup.params.path_step_rad


def test_closing_without_contact_is_no_object(rig):
    sup, feed, plant = rig
    feed.step(sup, plant)
    sup.request("grasp", {})
    feed.run(sup, 2000, lambda d: plant(d, blocked=None), until=lambda: sup.state == "idle"
             and "releasing" in [s for s, _ in transitions(feed)])
    assert ("closing", "releasing") in transitions(feed)
    assert "no object" in sup.outcome


def test_closing_timeout_aborts_to_releasing(rig):
    sup, feed, plant = rig
    sup = RuthSupervisor(sup.hand, dataclasses.replace(RuthParams(), close_timeout_s=0.2))
    feed.step(sup, plant)
    sup.request("grasp", {})
    feed.run(sup, 400, plant, until=lambda: sup.state == "releasing")
    ev = [e for e in feed.events() if e.source == "closing"][-1]
    assert ev.target == "releasing" and "close_timeout_s" in ev.values
    assert "timeout" in sup.outcome


def test_unstable_grasp_is_rejected(rig):
    _sup, feed, plant = rig
    slippery = RuthSupervisor(offline_hand("ruth", dataclasses.replace(MODEL, mu=0.001)))
    feed.step(slippery, plant)
    slippery.request("grasp", {})
    feed.run(slippery, 1000, plant, until=lambda: slippery.state == "releasing")
    assert ("checking", "releasing") in transitions(feed)
    assert "grasp rejected" in slippery.outcome and "force_closure FAILED" in slippery.outcome


def test_slip_while_holding_holds_then_release_from_hold(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    feed.set(tendon_effort=0.05)                       # the object is gone: no current
    d = feed.run(sup, 100, until=lambda: sup.top == "fault_hold")
    assert sup.top == "fault_hold" and d.action == "hold" and d.severity == "hold"
    assert "slip" in sup.reason
    d = feed.run(sup, 100)                             # a sequence hold does not thaw
    assert sup.top == "fault_hold" and d.setpoints == {}
    sup.request("release", {})
    feed.run(sup, 1000, plant, until=lambda: sup.state == "idle")
    assert ("fault_hold", "releasing") in transitions(feed)


def test_stop_halts_motion_and_keeps_the_grasp(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    x, y, phi = MODEL.pose(START["palm_left"], START["palm_right"])
    sup.request("move_to", {"pose": [x + 5.0, y + 5.0, math.degrees(phi)]})
    feed.run(sup, 20, plant)
    assert sup.state == "manipulating"
    sup.request("stop", {})
    d = feed.step(sup, plant)
    assert sup.state == "holding" and d.setpoints["tendon"].effort == sup.params.grasp_current_a


def test_stop_while_closing_rests_in_idle(rig):
    sup, feed, plant = rig
    feed.step(sup, plant)
    sup.request("grasp", {})
    feed.run(sup, 200, plant, until=lambda: sup.state == "closing")
    sup.request("stop", {})
    feed.step(sup, plant)
    assert sup.state == "idle"


def test_requests_refused_before_anything_moves(rig):
    sup, feed, plant = rig
    feed.step(sup, plant)
    with pytest.raises(RequestError) as e:
        sup.request("move_to", {"pose": [30.0, 30.0, 0.0]})
    assert e.value.field is None and "no object" in str(e.value)
    with pytest.raises(RequestError) as e:
        sup.request("grasp", {"grasp_current_a": 9.0})
    assert e.value.field == "grasp_current_a"
    with pytest.raises(RequestError) as e:
        sup.request("grasp", {"palm_deg": [300.0, 60.0]})
    assert e.value.field == "palm_deg"
    with pytest.raises(RequestError) as e:
        sup.request("rotate", {"axis": [0, 0, 1], "angle_deg": 5})
    assert "not served by the ruth hand" in str(e.value)
    assert not sup._pending and feed.step(sup).setpoints == {}
    to_holding(sup, feed, plant)
    with pytest.raises(RequestError) as e:
        sup.request("move_to", {"pose": [500.0, 500.0, 0.0]})
    assert e.value.field == "pose" and "nearest reachable pose" in str(e.value)
    with pytest.raises(RequestError):
        sup.request("grasp", {})                        # busy holding


def test_a_plan_leaving_the_joint_limits_is_refused(feed_class, follow_fn):
    bus, joints = JOINT_TABLES["ruth"]
    narrow = tuple(dataclasses.replace(j, lower=math.radians(100.0), upper=math.radians(140.0))
                   if j.name == "palm_left" else j for j in joints)
    hand = Hand({bus: OfflineGroup(bus, narrow)}, loop_rate_hz=200.0, safe_state="hold",
                model=MODEL)
    hand.name = "ruth"
    sup = RuthSupervisor(hand)
    feed = feed_class(hand)
    feed.set(**START)
    plant = lambda d: follow_fn(feed, d, blocked={"tendon": CONTACT}, free_effort=0.05)  # noqa: E731
    to_holding(sup, feed, plant)
    target = MODEL.pose(math.radians(60.0), math.radians(80.0))
    with pytest.raises(RequestError) as e:
        sup.request("move_to", {"pose": [target[0], target[1], math.degrees(target[2])]})
    assert e.value.field == "pose" and "waypoint" in str(e.value) and "palm_left" in str(e.value)
    assert sup.move is None


def test_refused_setpoint_freezes_instead_of_sending(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    sup.act_holding = lambda: {"tendon": Setpoint(position=99.0, effort=0.5)}  # a broken law
    sup._act["holding"] = sup.act_holding
    d = feed.step(sup)
    assert d.setpoints == {} and d.action == "hold" and sup.top == "fault_hold"
    assert "setpoint refused" in sup.reason and "tendon" in sup.reason


def test_overloaded_servo_is_rebooted_and_the_grasp_resumes(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    feed.faults = [Fault("palm_left", "hardware", "overload", recoverable=True)]
    d = feed.step(sup, plant)
    assert sup.top == "safe" and d.action == "safe_stop" and d.severity == "safe"
    assert "overload" in sup.reason
    d = feed.run(sup, 100, until=lambda: sup.top == "recovering")
    assert d.action == "recover" and d.recover == ("palm_left",)
    feed.faults = []
    feed.set(tendon_effort=0.8)                          # the tendon kept pressing
    d = feed.run(sup, 50, until=lambda: sup.top == "active")
    assert sup.state == "holding" and d.action == "enable" and sup.recoveries == 1


def test_recovery_aborts_to_releasing_when_the_grasp_is_gone(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    feed.faults = [Fault("tendon", "hardware", "overload", recoverable=True)]
    feed.run(sup, 100, until=lambda: sup.top == "recovering")
    feed.faults = []
    feed.set(tendon_effort=0.0)
    feed.run(sup, 50, until=lambda: sup.top == "active")
    assert sup.state == "releasing" and "grasp lost during recovery" in sup.outcome


def test_recovery_that_brings_no_healthy_data_latches_a_stop(rig):
    sup, feed, plant = rig
    feed.step(sup, plant)
    feed.faults = [Fault("tendon", "hardware", "overheating", recoverable=True)]
    d = feed.run(sup, 1000, until=lambda: sup.top == "stopped")
    assert sup.top == "stopped" and d.severity == "stop" and d.action == "safe_stop"
    assert "not cleared" not in sup.reason and "recover_timeout_s" in feed.events("fault")[-1]\
        .values


def test_reboots_are_limited_per_sequence(rig):
    sup, feed, plant = rig
    feed.step(sup, plant)
    for _ in range(sup.faults.max_recoveries):
        feed.faults = [Fault("tendon", "hardware", "overload", recoverable=True)]
        feed.run(sup, 100, until=lambda: sup.top == "recovering")
        feed.faults = []
        feed.run(sup, 50, until=lambda: sup.top == "active")
    feed.faults = [Fault("tendon", "hardware", "overload", recoverable=True)]
    feed.run(sup, 200)
    assert sup.top == "safe" and sup.recoveries == sup.faults.max_recoveries


def test_unrecoverable_fault_latches_stop_until_a_request(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    feed.faults = [Fault("tendon", "hardware", "electrical shock", recoverable=False)]
    d = feed.step(sup, plant)
    assert sup.top == "stopped" and d.action == "safe_stop"
    with pytest.raises(RequestError):
        sup.request("grasp", {})                        # the fault is still there
    feed.faults = []
    feed.step(sup)
    sup.request("release", {})
    d = feed.step(sup, plant)
    assert d.action == "enable" and sup.state == "releasing"


def test_emergency_stop_latches_and_a_new_request_rearms(rig):
    sup, feed, plant = rig
    feed.step(sup, plant)
    sup.request("grasp", {})
    feed.run(sup, 100, plant, until=lambda: sup.state == "closing")
    sup.request("emergency_stop", {})
    d = feed.step(sup, plant)
    assert sup.top == "stopped" and d.action == "safe_stop" and d.setpoints == {}
    d = feed.run(sup, 50)
    assert sup.top == "stopped" and d.severity == "stop"
    sup.request("grasp", {})
    d = feed.step(sup, plant)
    assert d.action == "enable" and sup.top == "active"
    assert [(e.source, e.target) for e in d.events][:2] == [("stopped", "idle"),
                                                             ("idle", "preshape")]


def test_stale_data_degrades_in_stages(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    last_stamp = feed.t_s - feed.dt_s      # the tendon's newest data
    feed.frozen = {"tendon"}
    seen = {}
    for _ in range(int(2.2 / feed.dt_s)):
        t_obs = feed.t_s
        d = feed.step(sup)
        seen.setdefault(d.severity, (t_obs - last_stamp, sup.top, d.action))
    assert list(seen) == ["warn", "hold", "safe", "stop"]
    assert seen["hold"][1:] == ("fault_hold", "hold")
    assert seen["safe"][1:] == ("safe", "safe_stop")
    assert seen["stop"][1:] == ("stopped", "safe_stop")
    f = sup.faults
    assert seen["warn"][0] <= f.stale_warn_s       # not fresh: a warning at once
    for level, limit in (("hold", f.stale_hold_s), ("safe", f.stale_safe_s),
                         ("stop", f.stale_stop_s)):
        assert limit <= seen[level][0] < limit + feed.dt_s + 1e-9   # data age when it came


def test_a_cleared_hold_resumes_where_it_paused(rig):
    sup, feed, plant = rig
    feed.step(sup, plant)
    sup.request("grasp", {})
    feed.run(sup, 200, plant, until=lambda: sup.state == "closing")
    feed.run(sup, 20, plant)
    feed.frozen = {"palm_left"}
    feed.run(sup, 40, until=lambda: sup.top == "fault_hold")
    assert sup.top == "fault_hold" and sup.hold_cause == "monitor"
    feed.frozen = set()
    before = feed.position[2]
    d = feed.run(sup, 100, plant, until=lambda: sup.top == "active")
    assert sup.state == "closing" and d.action == "none"
    # bumpless: the ramp restarts from where the tendon is
    assert abs(d.setpoints["tendon"].position - before) <= \
        sup.params.tendon_close_speed_rad_s * sup.max_dt_s + 1e-9
    feed.run(sup, 1000, plant, until=lambda: sup.state == "holding")
    assert sup.state == "holding"


def test_a_hold_that_does_not_clear_escalates_to_safe(rig):
    sup, feed, plant = rig
    sup = RuthSupervisor(sup.hand, faults=dataclasses.replace(sup.faults, hold_escalate_s=0.3,
                                                                 stale_safe_s=10.0,
                                                                 stale_stop_s=20.0))
    feed.step(sup, plant)
    feed.frozen = {"tendon"}
    feed.run(sup, 200, until=lambda: sup.top == "safe")
    assert sup.top == "safe" and "not cleared after 0.3 s" in sup.reason


@pytest.mark.parametrize(("lateness_s", "skipped", "level"),
                         [(0.006, 0, "warn"), (0.06, 0, "hold"), (0.6, 0, "safe"),
                          (0.0, 1, "warn"), (0.0, 10, "hold")])
def test_a_loop_that_falls_behind(rig, lateness_s, skipped, level):
    sup, feed, plant = rig
    feed.step(sup, plant)
    feed.lateness_s, feed.skipped = lateness_s, skipped
    d = feed.step(sup, plant)
    assert d.severity == level
    assert {"warn": "active", "hold": "fault_hold", "safe": "safe"}[level] == sup.top
    assert "late" in d.status or "skipped" in d.status or "skipped" in sup.reason \
        or "late" in sup.reason


def test_a_bus_that_is_gone_holds_at_once(rig):
    sup, feed, plant = rig
    feed.step(sup, plant)
    feed.faults = [Fault(None, "transport", "dxl: port closed")]
    d = feed.step(sup, plant)
    assert sup.top == "fault_hold" and d.action == "hold" and "port closed" in sup.reason


def test_single_bad_read_only_warns(rig):
    sup, feed, plant = rig
    feed.step(sup, plant)
    feed.faults = [Fault("tendon", "corrupt", "CRC mismatch")]
    d = feed.step(sup, plant)
    assert d.severity == "warn" and sup.top == "active"
    assert feed.events("warning") and "CRC mismatch" in feed.events("warning")[-1].message
    feed.faults = []
    assert feed.step(sup, plant).severity == "ok"


def test_not_fresh_joint_gets_no_new_command(rig):
    sup, feed, plant = rig
    feed.step(sup, plant)
    sup.request("grasp", {})
    feed.run(sup, 5, plant)
    feed.not_fresh = {"tendon"}
    d = feed.step(sup, plant)
    assert d.setpoints == {} and d.severity == "warn"


def test_status_and_graph(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    st = sup.status()
    assert st["state"] == "holding" and st["severity"] == "ok"
    assert st["progress"]["grasp"]["passed"] and st["events"]
    assert st["params"]["contact_current_a"] == sup.params.contact_current_a
    text = sup.graph("mermaid")
    for phase in ("preshape", "closing", "checking", "holding", "manipulating", "releasing"):
        assert f" as {phase}" in text
    assert "close_timeout_s = 6 s" in text


def test_missing_joint_or_bad_model_is_refused_at_construction():
    bus, joints = JOINT_TABLES["ruth"]
    hand = Hand({bus: OfflineGroup(bus, joints[:2])}, loop_rate_hz=200.0, safe_state="hold")
    hand.name = "ruth"
    with pytest.raises(ValueError, match="tendon"):
        RuthSupervisor(hand)
    short = tuple(Joint("tendon", "rad", 0.0, 1.0, effort_unit="A", effort_limit=1.5)
                  if j.name == "tendon" else j for j in joints)
    hand = Hand({bus: OfflineGroup(bus, short)}, loop_rate_hz=200.0, safe_state="hold",
                model=MODEL)
    hand.name = "ruth"
    with pytest.raises(ValueError, match="tendon_closed_rad"):
        RuthSupervisor(hand)


def test_palm_not_read_in_the_contact_cycle_checks_on_the_held_palm(rig):
    """A sync read that stops at a silent palm servo leaves NaN for the palm in a cycle
    whose tendon reading completes the contact: the check uses where the palm is held
    (it does not move while closing) and never hands NaN to the five-bar kinematics."""
    sup, feed, plant = rig
    feed.step(sup, plant)
    sup.request("grasp", {})
    feed.run(sup, 1000, plant, until=lambda: sup.state == "closing")

    def palm_silent_near_contact(d):
        plant(d)
        tendon = feed.position[feed.i("tendon")]
        nan = math.nan if abs(tendon - CONTACT) < 1e-9 else None
        for j in ("palm_left", "palm_right"):
            feed.position[feed.i(j)] = nan if nan is not None else START[j]

    feed.run(sup, 1000, palm_silent_near_contact, until=lambda: sup.state != "closing")
    assert sup.state == "checking", sup.status()
    feed.run(sup, 200, plant, until=lambda: sup.state == "holding")
    assert sup.state == "holding", sup.status()
    assert sup.grasp is not None and math.isfinite(sup.grasp.radius_mm)
    assert not [e for e in feed.events() if e.kind == "fault"]


def test_a_resume_whose_read_missed_the_palm_keeps_the_waypoint(rig):
    """Found by the demo under load: the manipulation resumed after a hold on a cycle
    whose read did not reach the palm, and argmin over NaN sent it back to the start."""
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    x, y, phi = MODEL.pose(START["palm_left"], START["palm_right"])
    sup.request("move_to", {"pose": [x - 6.0, y + 4.0, math.degrees(phi)]})
    feed.run(sup, 2000, plant, until=lambda: sup.state == "manipulating"
             and sup.path_index >= 10)
    assert sup.path_index >= 10
    paused_at = sup.path_index
    feed.frozen = {"palm_left"}
    feed.run(sup, 40, until=lambda: sup.top == "fault_hold")
    assert sup.top == "fault_hold"
    feed.frozen = set()
    kept = feed.position[:2].copy()
    feed.position[:2] = np.nan            # this cycle's read did not reach the palm
    d = feed.run(sup, 100, until=lambda: sup.top == "active")
    assert sup.state == "manipulating"
    assert sup.path_index >= paused_at - 1
    start = sup.move.plan.path_rad[0]
    assert d.setpoints["palm_right"].position != pytest.approx(start[1], abs=1e-6)
    feed.position[:2] = kept
    feed.run(sup, 2000, plant, until=lambda: sup.state == "holding")
    assert sup.state == "holding"


def _hold_and_clear(sup, feed, plant, clear_steps):
    """One transient hold (a palm servo's data stops), then ``clear_steps`` cycles clear."""
    feed.frozen = {"palm_left"}
    feed.run(sup, 40, until=lambda: sup.top == "fault_hold")
    assert sup.top == "fault_hold" and sup.hold_cause == "monitor"
    feed.frozen = set()
    feed.run(sup, 100, plant, until=lambda: sup.top == "active")
    assert sup.top == "active"
    feed.run(sup, clear_steps, plant)


def test_holds_repeating_faster_than_the_dwell_do_not_hide_the_contact(rig):
    sup, feed, plant = rig
    feed.step(sup, plant)
    sup.request("grasp", {})
    feed.run(sup, 2000, plant, until=lambda: sup.state == "closing")
    # close until the tendon stalls on the object with the current at its limit
    feed.run(sup, 2000, plant, until=lambda: sup.stall.since_s is not None)
    assert sup.state == "closing"
    dwell_steps = int(sup.params.contact_dwell_s / feed.dt_s)
    for _ in range(4):           # each window of stall is shorter than the dwell
        if sup.state != "closing":
            break
        _hold_and_clear(sup, feed, plant, dwell_steps // 2)
    assert any(e.source == "closing" and e.target == "checking" for e in feed.events()), \
        [(e.source, e.target, e.message) for e in feed.events()][-8:]
    contact = next(e for e in feed.events() if e.source == "closing" and e.target == "checking")
    values = contact.values["contact_detected"]
    assert values["still_s"] >= values["dwell_s"] and values["current_a"] >= \
        values["threshold_a"]


def test_a_slip_is_seen_through_holds_that_repeat_faster_than_its_dwell(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    dwell_steps = int(sup.params.slip_dwell_s / feed.dt_s)

    def slipping(d):  # the object is gone: the tendon pushes on nothing
        plant(d, blocked=None)

    feed.run(sup, dwell_steps // 2, slipping)
    for _ in range(4):
        if sup.top != "active":
            break
        feed.frozen = {"palm_left"}
        feed.run(sup, 40, until=lambda: sup.top == "fault_hold")
        feed.frozen = set()
        feed.run(sup, 100, slipping, until=lambda: sup.top == "active")
        feed.run(sup, dwell_steps // 2, slipping, until=lambda: sup.top != "active")
    assert any(e.message.startswith("slip") or "slip" in e.message for e in feed.events()
               if e.target == "fault_hold"), [e.message for e in feed.events()][-6:]
    assert sup.hold_cause == "sequence"


def test_a_request_accepted_just_before_a_transient_hold_waits_for_it(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    x, y, phi = MODEL.pose(START["palm_left"], START["palm_right"])
    sup.request("move_to", {"pose": [x + 3.0, y + 3.0, math.degrees(phi)]})
    feed.late_step(sup, plant)      # the next cycle is late: the monitor holds first
    assert sup.top == "fault_hold"
    assert any("move_to waits" in e.message for e in feed.events("request"))
    feed.run(sup, 200, plant, until=lambda: sup.state == "manipulating")
    assert sup.state == "manipulating"
    feed.run(sup, 3000, plant, until=lambda: sup.state == "holding")
    assert sup.state == "holding" and not any("dropped" in e.message
                                               for e in feed.events("request"))


def test_a_waiting_request_is_dropped_by_stop_or_by_the_safe_state(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    x, y, phi = MODEL.pose(START["palm_left"], START["palm_right"])
    pose = {"pose": [x + 3.0, y + 3.0, math.degrees(phi)]}

    def late_step():  # the next cycle is late: the monitor holds before the request applies
        feed.late_step(sup, plant)
        assert sup.top == "fault_hold"

    sup.request("move_to", pose)
    late_step()
    sup.request("stop", {})
    feed.step(sup)
    assert any("move_to dropped: stop requested" in e.message
               for e in feed.events("request"))
    feed.run(sup, 100, plant, until=lambda: sup.top == "active")
    feed.run(sup, 20, plant)
    assert sup.state == "holding"

    sup.request("move_to", pose)
    late_step()
    feed.frozen = {"palm_left"}     # and then the data stops: the hold escalates
    feed.run(sup, 400, until=lambda: sup.top == "safe")
    assert sup.top == "safe"
    assert any(e.message.startswith("move_to dropped: the hand went to safe")
               for e in feed.events("request"))


def test_a_hold_during_the_check_resumes_with_the_grasp_found_before_it(rig):
    """Found by tools/soak_hands.py: a thaw into checking on a cycle whose read missed the
    tendon recomputed the grasp from NaN, the holding goal was NaN, the setpoint was
    refused and the hand froze for good (hold -> safe state)."""
    sup, feed, plant = rig
    feed.step(sup, plant)
    sup.request("grasp", {})
    feed.run(sup, 2000, plant, until=lambda: sup.state == "checking")
    assert sup.state == "checking" and sup.grasp is not None
    goal = sup.grasp.goal_rad
    feed.late_step(sup, plant)
    assert sup.top == "fault_hold"
    k = feed.i("tendon")
    saved = feed.position[k]
    feed.position[k] = math.nan          # the tendon's reads miss while the hold clears
    feed.faults = [Fault("tendon", "timeout", "no reply")]
    d = feed.run(sup, 100, until=lambda: sup.top == "active")
    assert sup.state == "checking" and sup.grasp is not None and sup.grasp.goal_rad == goal
    assert "tendon" not in d.setpoints or math.isfinite(d.setpoints["tendon"].position)
    feed.position[k], feed.faults = saved, []
    feed.run(sup, 200, plant, until=lambda: sup.state == "holding")
    assert sup.state == "holding", sup.status()["reason"]


def test_requests_sent_during_a_transient_hold_are_taken_and_wait_for_it(rig):
    """A user's grasp or move_to that arrives while the monitor holds the hand on a late
    cycle is accepted and applied when the hold clears (it was refused as "busy" or "no
    object is held", and tools/soak_hands.py counted a failed cycle)."""
    sup, feed, plant = rig
    feed.step(sup, plant)
    feed.late_step(sup, plant)
    assert sup.top == "fault_hold" and sup.resting_state == "idle"
    assert sup.request("grasp", {})["accepted"]
    feed.run(sup, 2000, plant, until=lambda: sup.state == "holding")
    assert sup.state == "holding"
    feed.late_step(sup, plant)
    x, y, phi = MODEL.pose(START["palm_left"], START["palm_right"])
    assert sup.request("move_to", {"pose": [x + 3.0, y + 3.0, math.degrees(phi)]})["accepted"]
    feed.run(sup, 200, plant, until=lambda: sup.state == "manipulating")
    assert sup.state == "manipulating"
    with pytest.raises(RequestError, match="busy"):
        sup.request("grasp", {})
