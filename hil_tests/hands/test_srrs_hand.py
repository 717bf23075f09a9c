"""The simulated 3-RRS hand through its real bus: DynamixelActuators on the hand's pty.

The grasp the seed runs (seed 002 §V.A, issue 14 §1): the three fingers close in
current-based position mode (Goal Current the torque bound) until they stop on
the object, then hold where they stopped; the operator lets go and the fingers
alone hold it. Turning the motors then turns the object about the fixed centre O,
carrying the contact points with it (the world's own RRS mechanism and pads).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from handctl.actuator import Sample, Setpoint

SQUEEZE_A = 0.27          # 100 × 2.69 mA: about 0.5 N·m at the XM430's k_t
CLOSE_GOAL = math.radians(35.0)   # inside the ±40° gear sector, beyond any object


def _close(rig: Any) -> dict[str, Setpoint]:
    goals = {j.name: Setpoint(position=CLOSE_GOAL, effort=SQUEEZE_A) for j in rig.driver.joints}
    rig.driver.command(goals)
    return goals


def _grasp(rig: Any) -> Sample:
    """Close until every finger has stopped at its current limit, then hold there."""
    _close(rig)

    def stalled(s: Sample) -> bool:
        return bool(np.all(np.abs(s.velocity) < 0.05) and np.all(s.effort > 0.8 * SQUEEZE_A))

    sample = rig.settle_until(stalled, timeout_s=3.0)
    rig.driver.command({j: Setpoint(position=float(sample.position[k]), effort=SQUEEZE_A)
                        for k, j in enumerate(sample.joints)})
    return sample


@pytest.mark.backdoor("dynamixel")
def test_a_scripted_grasp_closes_on_the_default_sphere_and_the_fingers_hold_it(
        dxl_hand) -> None:
    rig = dxl_hand("srrs")
    assert not rig.truth()["contacts"]
    _grasp(rig)
    rig.run(1.0)
    truth = rig.truth()
    assert {c["finger"] for c in truth["contacts"]} == {1, 2, 3}
    assert truth["object"]["phase"] == "released"     # the operator has let go
    assert any(e["kind"] == "let_go" for e in truth["events"])
    assert np.linalg.norm(truth["object"]["velocity_m_s"]) < 1e-3
    sample = rig.read()
    assert not sample.faults and np.all(sample.effort < SQUEEZE_A)


@pytest.mark.backdoor("dynamixel")
def test_turning_the_motors_turns_the_object_about_the_fixed_centre(dxl_hand) -> None:
    rig = dxl_hand("srrs")
    q = _grasp(rig).position
    rig.run(1.0)
    before = rig.truth()
    turn = math.radians(10.0)
    names = [j.name for j in rig.driver.joints]
    rig.driver.command({j: Setpoint(position=float(q[k] + turn), effort=SQUEEZE_A)
                        for k, j in enumerate(names)})
    rig.run(1.0)
    after = rig.truth()
    assert {c["finger"] for c in after["contacts"]} == {1, 2, 3}
    turned = np.array(after["object"]["rotation"]) @ np.array(before["object"]["rotation"]).T
    angle = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(turned) - 1.0) / 2.0))))
    assert angle > 3.0                                 # the object did turn
    centre0, centre1 = (np.array(t["object"]["centre_m"]) for t in (before, after))
    # about O: the centre moves as a point of the rotated body, at its distance from O
    assert np.linalg.norm(turned @ centre0 - centre1) < 1e-3
    assert np.linalg.norm(centre1) == pytest.approx(np.linalg.norm(centre0), abs=1e-3)
    # the fingertips move with the object (pad compliance allows ~1 mm)
    tips0, tips1 = (np.array(t["mechanism"]["tips_m"]) for t in (before, after))
    assert np.linalg.norm((turned @ tips0.T).T - tips1, axis=1).max() < 2e-3


@pytest.mark.backdoor("dynamixel")
def test_a_sphere_too_large_for_the_open_hand_rests_on_the_fingertips(dxl_hand) -> None:
    """A 200 mm sphere overlaps the open fingertips (docs/world_srrs.md): put down on them,
    its weight pushes the closing fingers back to their open stops; it is not grasped."""
    rig = dxl_hand("srrs", object_spec="sphere:r=100mm")
    assert "too large" in rig.truth()["object"]["placement"]
    start = rig.read().position
    _close(rig)
    rig.run(1.5)
    sample = rig.read()
    # commanded to close, every finger stands farther open than where it started
    assert np.all(sample.position < start - math.radians(1.0)), np.degrees(sample.position)
    truth = rig.truth()
    centre_z = truth["object"]["centre_m"][2]
    assert truth["contacts"]
    assert all(c["position_m"][2] < centre_z - 0.02 for c in truth["contacts"])


@pytest.mark.backdoor("dynamixel")
def test_a_muted_servo_is_a_timeout_and_the_rest_still_read(dxl_hand) -> None:
    rig = dxl_hand("srrs")
    assert rig.sim is not None
    rig.sim.call("fault", fault="mute", joint="finger2")
    sample = rig.read()
    assert [(f.joint, f.kind) for f in sample.faults] == [("finger2", "timeout")]
    assert np.isnan(sample.position[1]) and np.isfinite(sample.position[[0, 2]]).all()
    assert rig.sim.call("faults")["faults"] == [{"fault": "mute", "joint": "finger2",
                                                  "bus": None}]
    rig.sim.call("fault", fault="unmute", joint="finger2")
    assert not rig.read().faults
