"""The simulated TUM hand through its real buses: HydraulicActuators on the slcan pty.

The scripted grasp closes every drive at a set rack speed until its pressure
reaches the closing pressure (basic cylinders 8 bar, middle 12 bar: the world's
own test), then holds (velocity 0, re-sent on every sample). The world's
backdoor says where the object is and what touches it; the drives' frames say
what the host can know.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest

from handctl.actuator import Setpoint

CLOSE_BAR = {"basic_1": 8.0, "basic_2": 8.0, "middle": 12.0}
SPEED_M_S = {"basic_1": 0.002, "basic_2": 0.002, "middle": 0.004}


def _cylinder(joint: str) -> str:
    return joint.split("_", 1)[1]


def _grasp(rig: Any, seconds: float = 2.0) -> None:
    """Close to the closing pressures, holding each drive once it gets there."""
    names = [j.name for j in rig.driver.joints]
    for _ in range(round(seconds / rig.extra["period_s"])):
        sample = rig.driver.read(time.monotonic() + 0.5)
        p = sample.extra["pressure_bar"]
        rig.driver.command({j: Setpoint(velocity=SPEED_M_S[_cylinder(j)]
                                        if p[k] < CLOSE_BAR[_cylinder(j)] else 0.0)
                            for k, j in enumerate(names)})
        rig.advance(rig.extra["period_s"])


def _fingers(truth: dict[str, Any]) -> set[int]:
    return {c["finger"] for c in truth["contacts"]}


@pytest.mark.backdoor("can")
def test_a_scripted_grasp_closes_four_fingers_on_the_seeds_cuboid(tum_hand) -> None:
    rig = tum_hand()
    assert not rig.truth()["contacts"]
    _grasp(rig)
    truth = rig.truth()
    assert _fingers(truth) == {1, 2, 3, 4}
    assert not truth["object"]["supported"] and not truth["object"]["dropped"]
    assert np.linalg.norm(truth["object"]["velocity_m_s"]) < 1e-3
    sample = rig.driver.read(time.monotonic() + 0.5)
    assert not sample.faults
    # the drives feel the grasp: every station pressure is up near its closing pressure
    for k, j in enumerate(sample.joints):
        assert sample.extra["pressure_bar"][k] > 0.6 * CLOSE_BAR[_cylinder(j)]


@pytest.mark.backdoor("can")
def test_pushing_with_one_finger_against_a_retreating_one_carries_the_object(tum_hand) -> None:
    """Fingers 2 and 4 open; finger 3 (azimuth 180°) extends while finger 1 (0°) retracts:
    the cuboid squeezed between their tips goes along +x with them."""
    rig = tum_hand()
    _grasp(rig)
    names = [j.name for j in rig.driver.joints]
    # fingers 2 and 4 let go first: their friction on the 25 mm faces would hold the
    # cuboid against the push (their tips meet the faces flexed 5-8°, pressing harder
    # at 8 bar than the nearly straight fingers of a 35 mm palm did)
    for _ in range(round(0.3 / rig.extra["period_s"])):
        rig.driver.command({j: Setpoint(velocity=-0.008 if j[:2] in ("f2", "f4") else 0.0)
                            for j in names})
        rig.advance(rig.extra["period_s"])
    rig.driver.command({j: Setpoint(velocity=0.0) for j in names})
    rig.advance(0.1)
    before = rig.truth()
    assert _fingers(before) == {1, 3}
    speed = {"f1": -0.002, "f3": 0.002}
    for _ in range(round(0.2 / rig.extra["period_s"])):
        rig.driver.command({j: Setpoint(velocity=speed.get(j[:2], 0.0)) for j in names})
        rig.advance(rig.extra["period_s"])
    rig.driver.command({j: Setpoint(velocity=0.0) for j in names})
    rig.advance(0.3)
    after = rig.truth()

    def tip_dx(finger: int) -> float:
        return (after["mechanism"]["fingers"][finger - 1]["tip_m"][0]
                - before["mechanism"]["fingers"][finger - 1]["tip_m"][0])

    moved = np.subtract(after["object"]["position_m"], before["object"]["position_m"])
    assert tip_dx(1) > 1e-3 and tip_dx(3) > 0.5e-3            # both tips went along +x
    # the object goes along with the pushing finger, less than its tip (the pads give;
    # held by two fingers only it also slides a few mm along the faces under its weight)
    assert 1e-3 < moved[0] < max(tip_dx(1), tip_dx(3)) + 1e-3, moved
    # sideways (y) it stays within 3 mm: held by two fingers only it may turn and slide
    # on their tips (measured 0.1-2.1 mm against 3-11 mm along x)
    assert abs(moved[1]) < 3e-3
    assert _fingers(after) == {1, 3} and not after["object"]["dropped"]


@pytest.mark.backdoor("can")
def test_a_box_wider_than_the_open_hand_is_not_grasped(tum_hand) -> None:
    rig = tum_hand(object_spec="box:100x100x40mm")
    assert "too large" in rig.truth()["object"]["placement"]
    _grasp(rig, seconds=1.0)
    truth = rig.truth()
    assert truth["object"]["supported"]           # never let go: the fingers close beside it
    assert len(_fingers(truth)) < 3


@pytest.mark.backdoor("can")
def test_a_stuck_drive_is_a_frozen_counter_and_a_muted_one_silence(tum_hand) -> None:
    rig = tum_hand()
    assert not rig.driver.read(time.monotonic() + 0.5).faults
    rig.sim.call("fault", fault="stuck", joint="f2_middle")
    rig.sim.call("fault", fault="mute", joint="f4_basic_1")
    rig.extra["silent"].add("f4_basic_1")
    rig.advance(0.05)
    rig.driver.read(time.monotonic() + 0.05)  # takes what was in flight before the fault
    rig.advance(rig.extra["period_s"])
    sample = rig.driver.read(time.monotonic() + 0.05)
    kinds = {f.joint: f.kind for f in sample.faults}
    assert kinds == {"f2_middle": "stale", "f4_basic_1": "timeout"}, sample.faults
    drive = rig.extra["drives"]["f2_middle"]
    assert drive.stale and drive.health.stale_frames >= 5
    for joint in ("f2_middle", "f4_basic_1"):
        assert np.isnan(sample.position[sample.joints.index(joint)])
    rig.advance(0.1)   # frozen for longer than hung_after_frames: hung, not a glitch
    sample = rig.driver.read(time.monotonic() + 0.05)
    hung = [f for f in sample.faults if f.joint == "f2_middle"]
    assert hung and hung[0].kind == "hardware" and hung[0].recoverable, sample.faults
    rig.sim.call("fault", fault="unstick", joint="f2_middle")
    rig.sim.call("fault", fault="unmute", joint="f4_basic_1")
    rig.extra["silent"].clear()
    rig.advance(0.05)
    # back (the node restarted): a recoverable fault until recover restores the node
    sample = rig.driver.read(time.monotonic() + 0.05)
    assert [(f.joint, f.kind) for f in sample.faults] == [("f2_middle", "hardware")], \
        sample.faults
    assert "holding where it is" in rig.driver.recover("f2_middle")
    rig.advance(0.05)
    assert not rig.driver.read(time.monotonic() + 0.05).faults


@pytest.mark.backdoor("can")
def test_the_can_cable_pulled_silences_every_drive_until_put_back(tum_hand) -> None:
    """Pulled at the adapter: no drive's frame reaches the host and no command a drive; the
    drives' own watchdogs then stop their motors (0.5 s without a command)."""
    rig = tum_hand()
    names = [j.name for j in rig.driver.joints]
    assert not rig.driver.read(time.monotonic() + 0.5).faults
    rig.sim.call("fault", fault="unplug", bus="can")
    rig.extra["silent"].update(names)
    rig.advance(0.6)
    rig.driver.read(time.monotonic() + 0.05)  # what was in flight before the cable went
    sample = rig.driver.read(time.monotonic() + 0.05)
    assert {f.kind for f in sample.faults} == {"timeout"} and len(sample.faults) == 12
    nodes = rig.sim.call("can.nodes")["nodes"]
    assert set(nodes.values()) == {"watchdog"}   # the hold commands never arrived
    rig.sim.call("fault", fault="replug", bus="can")
    rig.extra["silent"].clear()
    rig.driver.hold()
    rig.advance(0.05)
    rig.driver.read(time.monotonic() + 0.05)
    rig.advance(rig.extra["period_s"])
    assert not rig.driver.read(time.monotonic() + 0.5).faults
    assert set(rig.sim.call("can.nodes")["nodes"].values()) == {"enabled"}
