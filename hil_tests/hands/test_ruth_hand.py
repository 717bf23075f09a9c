"""The simulated RUTH gripper through its real bus: DynamixelActuators on the hand's pty.

A scripted grasp the way the supervisor will run it (seed 003; issue 14 §1):
close the tendon in current-based position mode towards a goal beyond any
object, detect the grasp when the tendon stops with its current at the limit,
then hold where it stopped. Everything the test knows about the object comes
from the world's backdoor; everything about the servos from the bus.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from handctl.actuator import Sample, Setpoint

SQUEEZE_A = 0.6             # tendon current limit while closing (profile max: 1.5 A)
# Current bound of the hold. Closing at speed onto the object locks in a tendon tension
# above k_t·SQUEEZE_A (the MX-64 gear train's static friction keeps the shaft from backing
# off, motors.toml); held at the stop the shaft backs off until the P loop carries that
# tension, which at SQUEEZE_A's band (179 units / KPP 6.6 = 27 ticks) ends clipped, i.e.
# saturated while stalled (Overload after 1 s). A hold bound with headroom leaves the loop
# unclipped; the current that flows is what the tension asks for.
HOLD_A = 1.0
CLOSE_GOAL = math.radians(150.0)   # tendon goal beyond any object (joint 0 = open)


def _grasp(rig: Any) -> Sample:
    """Close until the tendon stalls at its current limit, then hold there (grasp detected)."""
    act = rig.driver
    act.command({"tendon": Setpoint(position=CLOSE_GOAL, effort=SQUEEZE_A)})
    k = act.joints.index(next(j for j in act.joints if j.name == "tendon"))

    def stalled(s: Sample) -> bool:
        return (abs(s.velocity[k]) < 0.05 and s.effort[k] > 0.8 * SQUEEZE_A
                and s.position[k] > math.radians(5.0))

    sample = rig.settle_until(stalled, timeout_s=3.0)
    act.command({"tendon": Setpoint(position=float(sample.position[k]), effort=HOLD_A)})
    return sample


@pytest.mark.backdoor("dynamixel")
def test_a_scripted_grasp_closes_on_the_default_object_and_holds_it(dxl_hand) -> None:
    rig = dxl_hand("ruth")
    assert not rig.truth()["contacts"]
    _grasp(rig)
    rig.run(1.5)  # the arm lifts once the tendon is still (world: 0.3 s), then holds
    truth = rig.truth()
    fingers = {c["finger"] for c in truth["contacts"]}
    assert fingers == {"P2", "P3", "P4"}, truth["contacts"]
    assert not truth["object"]["supported"] and not truth["object"]["dropped"]
    assert any(e["kind"] == "lift" for e in truth["events"])
    # held at the present position the tendon sits below its limit: no Overload alert
    sample = rig.read()
    assert not sample.faults, sample.faults
    assert 0.0 < sample.effort[rig.row(sample, "tendon")] < HOLD_A


@pytest.mark.backdoor("dynamixel")
def test_moving_the_palm_carries_the_object_as_the_five_bar_moves(dxl_hand) -> None:
    """Seed §3.3: the grasped object follows the centroid of P2 P3 P4 and turns with φ,
    where the world's own (numerical) five-bar puts them; the servos report the crank
    angles the world sees."""
    rig = dxl_hand("ruth", object_spec="cylinder:r=25mm,h=150mm")
    _grasp(rig)
    rig.run(1.0)
    before = rig.truth()
    assert not before["object"]["supported"]
    target = {"palm_left": math.radians(110.0), "palm_right": math.radians(100.0)}
    rig.driver.command({j: Setpoint(position=q, velocity=math.radians(20.0))
                        for j, q in target.items()})
    rig.run(2.0)
    after = rig.truth()
    sample = rig.read()
    mech = after["mechanism"]
    for joint, key in (("palm_left", "theta1_rad"), ("palm_right", "theta2_rad")):
        assert sample.position[rig.row(sample, joint)] == pytest.approx(target[joint],
                                                                          abs=0.01)
        assert mech[key] == pytest.approx(target[joint], abs=0.01)
    moved = np.subtract(after["object"]["position_m"][:2], before["object"]["position_m"][:2])
    centroid = np.subtract(mech["centroid_m"], before["mechanism"]["centroid_m"])
    assert np.linalg.norm(centroid) > 0.005               # the move is not trivial
    assert np.linalg.norm(moved - centroid) < 0.003       # docs/world_ruth.md: < 3 mm here
    turned = after["object"]["yaw_rad"] - before["object"]["yaw_rad"]
    assert turned == pytest.approx(mech["phi_rad"] - before["mechanism"]["phi_rad"],
                                   abs=math.radians(0.5))
    assert not after["object"]["dropped"]


@pytest.mark.backdoor("dynamixel")
def test_an_object_too_large_for_the_open_hand_is_not_grasped(dxl_hand) -> None:
    """A Ø 90 mm cylinder overlaps the open fingers: it stays beyond the fingertips and the
    tendon closes all the way without a stall (docs/world_ruth.md)."""
    rig = dxl_hand("ruth", object_spec="cylinder:r=45mm,h=120mm")
    assert "too large" in rig.truth()["object"]["placement"]
    goal = math.radians(60.0)
    rig.driver.command({"tendon": Setpoint(position=goal, effort=SQUEEZE_A)})
    rig.run(2.0)
    sample = rig.read()
    assert sample.position[rig.row(sample, "tendon")] == pytest.approx(goal, abs=0.02)
    truth = rig.truth()
    assert not truth["contacts"] and truth["object"]["supported"]


@pytest.mark.backdoor("dynamixel")
def test_an_injected_overload_is_the_alert_bit_on_the_bus_until_recovered(dxl_hand) -> None:
    """The hand's servos ship with Overload off the Shutdown mask (a held grasp is a
    stall at the current limit): an overload is the Alert bit with torque on, so the
    host reads on and warns; Overheating is in the mask and shuts the servo down."""
    rig = dxl_hand("ruth", realtime=True)  # the reboot of the recovery takes real time
    assert rig.sim is not None
    bus = rig.driver.bus
    rig.sim.call("fault", fault="overload", joint="palm_right")
    sample = rig.read()
    assert [(f.joint, f.kind) for f in sample.faults] == [("palm_right", "status")]
    assert "overload" in sample.faults[0].message
    assert "torque stays on" in sample.faults[0].message
    assert np.isfinite(sample.position).all()
    # on the wire: the status ERR byte carries the Alert bit, Hardware Error Status bit 5
    assert bus.read(2, "Hardware Error Status") & 0x20
    assert 2 in bus.alerts
    assert bus.read(2, "Torque Enable") == 1
    report = rig.driver.recover("palm_right")
    assert "overload" in report
    assert not rig.read().faults

    rig.sim.call("fault", fault="overheat", joint="palm_right")
    sample = rig.read()
    assert [(f.joint, f.kind) for f in sample.faults] == [("palm_right", "hardware")]
    assert "overheating" in sample.faults[0].message.lower()
    assert np.isnan(sample.position[rig.driver.joints.index(
        next(j for j in rig.driver.joints if j.name == "palm_right"))])
    assert bus.read(2, "Torque Enable") == 0
    assert "overheating" in rig.driver.recover("palm_right").lower()
    assert not rig.read().faults
