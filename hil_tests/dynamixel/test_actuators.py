"""The actuator contract over a Dynamixel bus, through the simulator's pty (or hardware)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import pytest

from handctl.actuator import Actuators, Setpoint
from handctl.drivers.dynamixel import HardwareError, StatusError
from handctl.drivers.dynamixel.actuators import DynamixelActuators, DynamixelJoint
from handctl.errors import LimitError

from .conftest import DxlRig, sim_only

TICK = 2 * math.pi / 4096


def _joints(ids: tuple[int, ...], mode: int = 3, **extra: object) -> list[DynamixelJoint]:
    # joint zero at the servo's mid position (pi), +-1.2 rad of travel
    return [DynamixelJoint(f"j{i}", i, -1.2, 1.2, mode=mode, zero=math.pi,
                           effort_limit=1.0 if mode == 5 else None, velocity_limit=4.0,
                           model="XM430-W350", **extra)  # type: ignore[arg-type]
            for i in ids]


@pytest.fixture
def dxl(make_dxl: Callable[..., DxlRig]) -> DxlRig:
    """The default rig with room for a simulator late by its physics catch-up on a
    loaded host (a reply is due after the servo has integrated the time passed)."""
    return make_dxl(host_latency_s=0.1)


def _centre(target: DxlRig) -> None:
    """Put every servo near its mid position (inside the joints' limits)."""
    bus = target.driver
    for i in target.ids:
        bus.write(i, "Torque Enable", 0)
        bus.write(i, "Operating Mode", 3)
        bus.write(i, "Profile Velocity", 0)
        bus.write(i, "Torque Enable", 1)
        bus.write(i, "Goal Position", 2048)
    for _ in range(100):
        if all(abs(bus.read(i, "Present Position") - 2048) < 20 for i in target.ids):
            break
        target.advance(0.05)
    for i in target.ids:
        bus.write(i, "Torque Enable", 0)
        bus.write(i, "Goal Position", 2048 + 600)  # a stale goal, far from where it stands
    target.advance(0.3)  # coast to rest


def _wait_until(rig: DxlRig, act: DynamixelActuators, done: Callable[[np.ndarray], bool],
                seconds: float = 5.0) -> np.ndarray:
    position = act.read(time.monotonic() + 0.1).position
    for _ in range(round(seconds / 0.02)):
        if done(position):
            break
        rig.advance(0.02)
        position = act.read(time.monotonic() + 0.1).position
    return position


def test_contract_verify_enable_read(dxl: DxlRig) -> None:
    _centre(dxl)
    act = DynamixelActuators(dxl.driver, _joints(dxl.ids, mode=5))
    assert isinstance(act, Actuators)
    assert [j.unit_name for j in act.joints] == [f"servo {i}" for i in dxl.ids]
    assert any("Operating Mode 3, configured 5" in p for p in act.verify())
    before = act.read(time.monotonic() + 0.1)
    act.enable()
    assert act.verify() == []
    dxl.advance(0.3)
    after = act.read(time.monotonic() + 0.1)
    assert not after.faults and np.isfinite(after.position).all()
    # bumpless: torque came on where the joints were, not toward the stale goal (+0.92 rad)
    assert np.abs(after.position - before.position).max() < 0.1
    for k, i in enumerate(dxl.ids):
        goal = dxl.driver.read_value(i, "Goal Position") - math.pi
        assert goal == pytest.approx(after.position[k], abs=0.1)
    for i in dxl.ids:
        assert dxl.driver.read(i, "Torque Enable") == 1
        assert dxl.driver.read(i, "Goal Current") == round(1.0 / 0.00269)  # the effort limit


def test_verify_names_a_wrong_model(dxl: DxlRig) -> None:
    joints = [DynamixelJoint("a", dxl.ids[0], -1, 1, model="XC330-M288-T")]
    problems = DynamixelActuators(dxl.driver, joints).verify()
    assert len(problems) == 1 and "configured XC330-M288-T" in problems[0]


def test_command_moves_and_sets_current_limit_and_profile(dxl: DxlRig) -> None:
    _centre(dxl)
    act = DynamixelActuators(dxl.driver, _joints(dxl.ids, mode=5))
    act.enable()
    start = act.read(time.monotonic() + 0.1).position
    j = act.joints[0].name
    act.command({j: Setpoint(position=0.5, velocity=3.0, effort=0.4)})
    sid = dxl.ids[0]
    assert dxl.driver.read(sid, "Goal Current") == round(0.4 / 0.00269)
    assert dxl.driver.read_value(sid, "Profile Velocity") == pytest.approx(3.0, abs=0.03)
    position = _wait_until(dxl, act, lambda p: abs(p[0] - 0.5) < 0.02)
    assert position[0] == pytest.approx(0.5, abs=0.02)
    # the joints not commanded kept their goals (where they were at enable)
    assert np.abs(position[1:] - start[1:]).max() < 0.02


def test_out_of_limit_commands_are_refused_before_anything_is_sent(dxl: DxlRig) -> None:
    _centre(dxl)
    act = DynamixelActuators(dxl.driver, _joints(dxl.ids, mode=5))
    act.enable()
    sent = dxl.driver.stats.transactions
    a, b = act.joints[0].name, act.joints[1].name
    for bad in ({a: Setpoint(position=0.1), b: Setpoint(position=1.3)},  # b beyond 1.2
                {a: Setpoint(position=0.1, effort=1.5)},                  # above 1 A
                {a: Setpoint(position=math.nan)},
                {a: Setpoint(velocity=1.0)},                              # no position
                {"nope": Setpoint(position=0.0)}):
        with pytest.raises(LimitError):
            act.command(bad)
    assert dxl.driver.stats.transactions == sent


@pytest.mark.parametrize("fast", [False, True])
def test_a_silent_servo_reads_nan_with_a_fault_and_the_others_still_read(
        make_dxl: Callable[..., DxlRig], hil_target: object, fast: bool) -> None:
    sim_only(hil_target)
    target = make_dxl(ids=(1, 2, 3), retries=0)
    act = DynamixelActuators(target.driver, _joints(target.ids), fast=fast)
    act.read(time.monotonic() + 0.1)  # learn the tables while all answer
    assert target.sim is not None
    target.sim.servos[2].muted = True
    sample = act.read(time.monotonic() + 0.5)
    assert np.isnan(sample.position[1]) and np.isfinite(sample.position[[0, 2]]).all()
    assert [(f.joint, f.kind) for f in sample.faults] == [("j2", "timeout")]
    assert np.isfinite(sample.stamp_s[[0, 2]]).all() and np.isnan(sample.stamp_s[1])


@pytest.mark.backdoor("dynamixel")
def test_a_shut_down_servo_reads_as_a_hardware_fault_until_recovered(dxl: DxlRig) -> None:
    assert dxl.sim is not None
    _centre(dxl)
    act = DynamixelActuators(dxl.driver, _joints(dxl.ids))
    act.enable()
    dxl.sim.servos[dxl.ids[1]].inject_hardware_error(0x20)
    sample = act.read(time.monotonic() + 0.1)
    faults = [(f.joint, f.kind) for f in sample.faults]
    assert faults == [(act.joints[1].name, "hardware")] and "overload" in sample.faults[0].message
    assert np.isnan(sample.position[1])
    text = act.recover(act.joints[1].name)
    assert "overload" in text and "torque on" in text
    sample = act.read(time.monotonic() + 0.1)
    assert not sample.faults and dxl.driver.read(dxl.ids[1], "Torque Enable") == 1


@pytest.mark.backdoor("dynamixel")
def test_an_alert_outside_the_shutdown_mask_is_a_warning_with_valid_values(
        dxl: DxlRig) -> None:
    """Overload taken off Shutdown (as a hand that grasps by current sets it): the
    firmware keeps torque on, so the joint still reads and the fault is a warning."""
    assert dxl.sim is not None
    _centre(dxl)
    servo = dxl.ids[1]
    dxl.driver.write(servo, "Shutdown", 0x14)   # factory 0x34 without Overload (EEPROM)
    act = DynamixelActuators(dxl.driver, _joints(dxl.ids))
    act.enable()
    dxl.sim.servos[servo].inject_hardware_error(0x20)
    for _ in range(2):   # the second read uses the remembered verdict
        sample = act.read(time.monotonic() + 0.1)
        assert [(f.joint, f.kind) for f in sample.faults] == [(act.joints[1].name, "status")]
        assert "torque stays on" in sample.faults[0].message
        assert np.isfinite(sample.position).all()
    assert dxl.driver.read(servo, "Torque Enable") == 1
    act.recover(act.joints[1].name)   # only a reboot clears the latched bit
    dxl.driver.write(servo, "Torque Enable", 0)
    dxl.driver.write(servo, "Shutdown", 0x34)


@pytest.mark.backdoor("dynamixel")
def test_enable_with_an_alert_outside_the_shutdown_mask_is_taken(dxl: DxlRig) -> None:
    """A hand activated again while its tendon servo carries a latched Overload outside
    Shutdown (a held current-limited grasp, then a release): the firmware kept torque
    on, so the writes of ``enable`` are taken; they used to fail with HardwareError and
    the daemon refused to activate until a reboot (found by tools/soak_hands.py). With
    Overload in the mask the same writes still fail: that servo did shut down."""
    assert dxl.sim is not None
    _centre(dxl)
    servo = dxl.ids[1]
    dxl.driver.write(servo, "Torque Enable", 0)
    dxl.driver.write(servo, "Shutdown", 0x14)   # factory 0x34 without Overload (EEPROM)
    act = DynamixelActuators(dxl.driver, _joints(dxl.ids))
    act.enable()
    dxl.sim.servos[servo].inject_hardware_error(0x20)
    act.enable()
    assert dxl.driver.read(servo, "Torque Enable") == 1
    assert servo in dxl.driver.alerts
    act.recover(act.joints[1].name)
    dxl.driver.write(servo, "Torque Enable", 0)
    dxl.driver.write(servo, "Shutdown", 0x34)
    act.enable()
    dxl.sim.servos[servo].inject_hardware_error(0x20)
    with pytest.raises(HardwareError, match="overload"):
        act.enable()
    act.recover(act.joints[1].name)


@pytest.mark.backdoor("dynamixel")
def test_an_alert_whose_cause_got_no_reply_is_asked_again_not_torque_off(
        dxl: DxlRig) -> None:
    """The alert bit is in the status, but the reply to the Hardware Error Status read is
    lost (a loaded bus): no verdict, values valid this cycle, asked again next time. It
    used to be remembered as "unknown: torque off" for good: the joint read NaN while
    the servo still held, and a hand supervisor rebooted it, dropping its object
    (found by ``handctl demo`` under load)."""
    from protocols.dynamixel.packet2 import Instruction

    assert dxl.sim is not None
    _centre(dxl)
    servo = dxl.ids[1]
    dxl.driver.write(servo, "Shutdown", 0x14)   # Overload off the mask (a current grasp)
    act = DynamixelActuators(dxl.driver, _joints(dxl.ids))
    act.enable()
    dxl.sim.servos[servo].inject_hardware_error(0x20)
    interface = dxl.sim.firmware.interface2
    handle = interface.handle
    lost: list[object] = []
    losing = [True]

    def lose_cause_reads(packet, servos):  # the device side: those replies are lost
        if losing[0] and packet.instruction == Instruction.READ and packet.id == servo \
                and packet.params[:2] == bytes((70, 0)):
            lost.append(packet)
            return []
        return handle(packet, servos)

    interface.handle = lose_cause_reads
    try:
        sample = act.read(time.monotonic() + 0.1)  # every retry of the cause read lost
        losing[0] = False
        assert lost, "the Hardware Error Status read was not made"
        assert [(f.joint, f.kind) for f in sample.faults] == [(act.joints[1].name, "status")]
        assert "cause not read" in sample.faults[0].message
        assert np.isfinite(sample.position).all()
        sample = act.read(time.monotonic() + 0.1)   # asked again: now it answers
        assert [(f.joint, f.kind) for f in sample.faults] == [(act.joints[1].name, "status")]
        assert "overload" in sample.faults[0].message
        assert "torque stays on" in sample.faults[0].message
    finally:
        interface.handle = handle
    act.recover(act.joints[1].name)
    dxl.driver.write(servo, "Torque Enable", 0)
    dxl.driver.write(servo, "Shutdown", 0x34)


def _park_outside_the_limits(dxl: DxlRig) -> None:
    """The first servo about -105 deg from the joint's zero (limits ±1.2 rad), torque off."""
    bus, servo = dxl.driver, dxl.ids[0]
    _centre(dxl)
    bus.write(servo, "Torque Enable", 1)
    bus.write(servo, "Goal Position", 2048 - 1200)
    for _ in range(100):
        if abs(bus.read(servo, "Present Position") - (2048 - 1200)) < 20:
            break
        dxl.advance(0.05)
    bus.write(servo, "Torque Enable", 0)


def test_enable_outside_the_limits_aims_at_the_nearest_limit(dxl: DxlRig) -> None:
    """A joint that starts outside its limits (a tendon unwound past open) is not refused:
    its goal is the nearest limit, inside the range, and it comes back there."""
    bus, servo = dxl.driver, dxl.ids[0]
    _park_outside_the_limits(dxl)
    act = DynamixelActuators(bus, _joints(dxl.ids))   # limits -1.2..1.2 rad about 2048
    act.enable()
    goal = bus.read(servo, "Goal Position")
    low = bus.table(servo).to_raw("Goal Position", math.pi - 1.2)
    assert 0 <= goal - low <= 1
    position = _wait_until(dxl, act, lambda p: bool(abs(p[0] + 1.2) < 0.03))
    assert abs(position[0] + 1.2) < 0.03


def test_hold_of_a_joint_outside_its_limits_holds_at_the_nearest_limit(dxl: DxlRig) -> None:
    """The supervisor's hold while a joint is still outside its limits (just enabled, or a
    tendon past open after a release): the goal is the nearest limit, a pulse inside; the
    goal at the present position was refused (LimitError) and the joint was not held
    (found by tools/soak_hands.py: "hold incomplete ... outside 2048..6144")."""
    bus, servo = dxl.driver, dxl.ids[0]
    _park_outside_the_limits(dxl)
    act = DynamixelActuators(bus, _joints(dxl.ids))   # limits -1.2..1.2 rad about 2048
    act.enable()
    act.hold()                                        # the joint is still outside
    goal = bus.read(servo, "Goal Position")
    low = bus.table(servo).to_raw("Goal Position", math.pi - 1.2)
    assert 0 <= goal - low <= 2


def test_safe_stop_torque_off_and_hold(dxl: DxlRig) -> None:
    _centre(dxl)
    act = DynamixelActuators(dxl.driver, _joints(dxl.ids), safe_state="torque_off")
    act.enable()
    act.safe_stop()
    dxl.driver.read(dxl.ids[0], "Torque Enable")  # a round trip: the sync write has been applied
    assert [dxl.driver.read(i, "Torque Enable") for i in dxl.ids] == [0] * len(dxl.ids)
    act.enable()
    act.command({act.joints[0].name: Setpoint(position=0.8)})
    dxl.advance(0.1)
    act.hold()  # stops the move where it is
    goal = dxl.driver.read_value(dxl.ids[0], "Goal Position") - math.pi
    assert goal < 0.8 - 0.01
    later = _wait_until(dxl, act, lambda p: False, seconds=0.3)
    assert later[0] == pytest.approx(goal, abs=0.05)


def test_arm_watchdog_sets_the_bus_watchdog_and_silence_stops_the_servos(
        dxl: DxlRig) -> None:
    _centre(dxl)
    act = DynamixelActuators(dxl.driver, _joints(dxl.ids))
    act.enable()
    with pytest.raises(LimitError):
        act.arm_watchdog(3.0)  # more than 127 x 20 ms
    assert act.arm_watchdog(0.1) == pytest.approx(0.1)
    assert [dxl.driver.read(i, "Bus Watchdog") for i in dxl.ids] == [5] * len(dxl.ids)
    dxl.advance(0.3)  # the host says nothing to the servos for three periods
    # e-manual (Bus Watchdog): the servo stops, the item reads -1, goal writes are refused
    assert dxl.driver.read(dxl.ids[0], "Bus Watchdog") == -1
    with pytest.raises(StatusError):
        dxl.driver.write(dxl.ids[0], "Goal Position", 2048)
    assert act.arm_watchdog(0) == 0.0  # disarms and clears the fired watchdog
    dxl.driver.write(dxl.ids[0], "Goal Position", 2048)


def test_velocity_mode_needs_fresh_feedback_to_move_toward_a_limit(dxl: DxlRig) -> None:
    _centre(dxl)
    joints = [DynamixelJoint("v", dxl.ids[0], -1.2, 1.2, mode=1, zero=math.pi,
                             velocity_limit=2.0)]
    act = DynamixelActuators(dxl.driver, joints, max_feedback_age_s=0.5)
    act.enable()
    with pytest.raises(LimitError, match="no fresh position feedback"):
        act.command({"v": Setpoint(velocity=1.0)})
    act.read(time.monotonic() + 0.1)
    act.command({"v": Setpoint(velocity=1.0)})
    assert dxl.driver.read_value(dxl.ids[0], "Goal Velocity") == pytest.approx(1.0, abs=0.03)
    with pytest.raises(LimitError):
        act.command({"v": Setpoint(position=0.1)})
    act.command({"v": Setpoint(velocity=0.0)})
