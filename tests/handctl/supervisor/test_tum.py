"""TUM sequence: Fig. 6.10's pattern, forces from the distribution, force control on estimates."""

from __future__ import annotations

import numpy as np
import pytest

from handctl.hands.tum_model import DRIVES, TumModel
from handctl.supervisor.offline import offline_hand
from handctl.supervisor.requests import RequestError
from handctl.supervisor.tum import TumSupervisor

MODEL = TumModel()
CENTRE = np.array([0.0, 0.0, 0.075])    # a sphere of 30 mm radius above the palm
RADIUS = 0.03


@pytest.fixture(scope="module")
def hand():
    return offline_hand("tum", MODEL)


@pytest.fixture
def rig(hand, feed_class):
    sup = TumSupervisor(hand)
    feed = feed_class(hand)
    feed.position[:] = 0.003

    def plant(d):
        """Fingers follow position goals unless the sphere is in the way (the tip stops
        there and the force estimate rises); force goals are tracked exactly."""
        for k in range(4):
            sl = slice(3 * k, 3 * k + 3)
            sps = [d.setpoints.get(n) for n in DRIVES[sl]]
            if all(s is not None and s.position is not None for s in sps):
                x = np.array([s.position for s in sps])
                a = MODEL.angles(x)
                tip = MODEL.tip(k, (a.flexion_rad, a.abduction_rad, a.middle_rad))
                pressing = np.linalg.norm(tip - CENTRE) < RADIUS
                if not pressing:
                    feed.position[sl] = x
                efforts = [s.effort for s in sps]
                feed.effort[sl] = (efforts if all(e is not None for e in efforts)
                                   else 5.0 if pressing else 0.0)
            elif all(s is not None and s.effort is not None for s in sps):
                feed.effort[sl] = [s.effort for s in sps]
    return sup, feed, plant


def edges(feed):
    return [(e.source, e.target) for e in feed.events() if e.target]


def to_holding(sup, feed, plant, **grasp):
    feed.step(sup, plant)
    sup.request("grasp", grasp)
    feed.run(sup, 3000, plant, until=lambda: sup.state in ("holding", "vertical_opening"))


def test_grasp_pattern_of_fig_6_10(rig, limits_fn):
    sup, feed, plant = rig
    to_holding(sup, feed, plant, object_mass_kg=0.195)
    assert edges(feed)[1:6] == [("idle", "positioning"), ("positioning", "closing"),
                                ("closing", "vertical_closing"),
                                ("vertical_closing", "checking"), ("checking", "holding")]
    tests = next(e for e in feed.events() if e.source == "checking").values["grasp_ok"]["tests"]
    assert list(tests) == ["edwards_stable", "force_closure", "force_distribution"]
    d = feed.last
    assert set(d.setpoints) == set(DRIVES)
    assert all(sp.position is None and sp.effort is not None for sp in d.setpoints.values())
    forces = np.array([d.setpoints[n].effort for n in DRIVES])
    assert (forces >= 0).all() and (forces <= 30.0).all()
    # the piston forces realise the distributed tip forces: they hold the weight up,
    # against gravity along +z in the hand frame (palm down; it was -z: they pushed it down)
    tips = sup.held.tip_forces_n
    assert tips.sum(axis=0) == pytest.approx([0.0, 0.0, -0.195 * 9.80665], abs=1e-4)
    for k in range(4):
        f = MODEL.cylinder_forces(k, sup.held.q[k], tips[k])
        assert forces[3 * k:3 * k + 3] == pytest.approx(f)
    # the forces reached (this plant tracks them exactly): every drive stands still, the
    # hold's dead band (supervisor/tum_hold.py); a drive pushed off its force by more than
    # the resume band is force-controlled again, the others stay still
    d = feed.step(sup, plant)
    assert all(sp.velocity == 0.0 and sp.effort is None for sp in d.setpoints.values())
    assert sup.progress()["hold"]["resting"] == list(DRIVES)
    feed.effort[5] += 1.5 * sup.params.hold_resume_band_n
    d = feed.step(sup, plant)
    assert [n for n, sp in d.setpoints.items() if sp.effort is not None] == [DRIVES[5]]
    assert d.setpoints[DRIVES[5]].effort == pytest.approx(forces[5])
    sup.request("release", {})
    feed.run(sup, 3000, plant, until=lambda: sup.state == "idle")
    assert edges(feed)[-3:] == [("holding", "vertical_opening"), ("vertical_opening", "opening"),
                                ("opening", "idle")]
    assert all(not limits_fn(sup.hand, d) for d in feed.decisions)


def test_an_object_too_heavy_for_the_fingers_is_rejected(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant, object_mass_kg=5.0)
    assert sup.state == "vertical_opening" and ("checking", "vertical_opening") in edges(feed)
    assert "force_distribution FAILED" in sup.outcome


def test_manipulation_translates_the_grasp(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    before = sup.held.tips_m.copy()
    # towards the palm (up, against gravity: palm down); away from it the tips would have
    # to reach further than the curled fingers do
    reply = sup.request("move_to", {"offset_mm": [0.0, 0.0, -2.0]})
    assert reply["steps"] == 4
    feed.step(sup, plant)
    assert sup.state == "manipulating"
    sp = feed.last.setpoints[DRIVES[0]]
    assert sp.position is not None and sp.effort is not None   # force-limited position
    feed.run(sup, 500, plant, until=lambda: sup.state == "holding")
    assert sup.held.tips_m - before == pytest.approx(np.tile([0.0, 0.0, -0.002], (4, 1)))
    # the move's end reports the translation the fingertips measure (from the pistons'
    # estimates through the finger kinematics) next to the command
    arrived = next(e for e in reversed(feed.events()) if e.source == "manipulating")
    done = arrived.values["path_done"]
    assert done["commanded_mm"] == pytest.approx([0.0, 0.0, -2.0])
    assert len(done["achieved_mm"]) == 3 and np.all(np.isfinite(done["achieved_mm"]))
    with pytest.raises(RequestError) as e:
        sup.request("move_to", {"offset_mm": [0.0, 0.0, 30.0]})
    assert e.value.field == "offset_mm" and "step" in str(e.value)


def test_lost_contact_and_force_tracking(rig):
    sup, feed, plant = rig
    to_holding(sup, feed, plant)
    feed.effort[0:3] += 5.0                  # finger 1 presses 5 N more than it is told
    d = feed.step(sup)
    assert d.severity == "warn" and "f1_" in d.status and sup.top == "active"
    feed.effort[:] = 0.0                     # every finger has lost the object
    feed.run(sup, 100, until=lambda: sup.top == "fault_hold")
    assert sup.top == "fault_hold" and "slip" in sup.reason


def test_a_finger_that_flexes_fully_finds_no_object(rig):
    sup, feed, plant = rig
    global CENTRE
    saved, CENTRE = CENTRE, np.array([0.0, 0.0, 1.0])   # nothing between the fingers
    try:
        to_holding(sup, feed, plant)
    finally:
        CENTRE = saved
    assert ("vertical_closing", "vertical_opening") in edges(feed)
    assert "no object" in sup.outcome
