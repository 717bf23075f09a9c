"""The shared-code fixes the per-profile runs needed, each on its own (simulator only).

* A Dynamixel servo whose Bus Watchdog fired (the host went silent: a pulled cable, a
  dead daemon) refuses every Goal write with a Data Range Error until the watchdog is
  cleared; ``DynamixelActuators.enable`` now clears it (the daemon's ``activate`` after
  ``recover`` failed with "WRITE 102: Data Range Error" before).
"""

from __future__ import annotations

import time

import pytest
from daemon_rig import dxl_group

from firmware_sim.devices.dynamixel import SimulatedDynamixelBus
from handctl.actuator import Setpoint
from handctl.errors import DeviceError

pytestmark = pytest.mark.backdoor("dynamixel")


def test_enable_after_a_fired_bus_watchdog_clears_it() -> None:
    sim = SimulatedDynamixelBus(model="XM430-W350", ids=[1, 2, 3], baud=1_000_000)
    try:
        act = dxl_group(sim.path)
        try:
            act.enable()
            assert act.arm_watchdog(0.1) is not None
            time.sleep(0.5)                              # silence: the watchdog fires
            assert sim.servos[1].read_item("Bus Watchdog") != 0
            act.enable()                                 # was: StatusError, Data Range Error
            assert all(sim.servos[i].read_item("Bus Watchdog") == 0 for i in (1, 2, 3))
            act.command({"j1": Setpoint(position=1.0)})  # goals are taken again
            act.read(time.monotonic() + 0.5)
            assert sim.servos[1].read_item("Goal Position") != 0
        finally:
            act.close()
    finally:
        sim.close()


def test_a_hold_with_a_servo_that_does_not_answer_holds_the_others() -> None:
    """The servos read hold at their present position, the silent one keeps its last
    goal, and the caller is told which one was not read (the daemon turns that into a
    warning: hil_tests/daemon/test_hold_action_hil.py)."""
    sim = SimulatedDynamixelBus(model="XM430-W350", ids=[1, 2, 3], baud=1_000_000)
    try:
        act = dxl_group(sim.path)
        try:
            act.enable()
            act.command({"j1": Setpoint(position=1.0), "j2": Setpoint(position=1.0),
                         "j3": Setpoint(position=1.0)})
            time.sleep(0.3)
            goal2 = sim.servos[2].read_item("Goal Position")
            sim.servos[2].muted = True
            with pytest.raises(DeviceError, match="servo 2"):
                act.hold()
            act.read(time.monotonic() + 0.5)
            for i in (1, 3):
                servo = sim.servos[i]
                assert abs(servo.read_item("Goal Position")
                           - servo.read_item("Present Position")) <= 40
            assert sim.servos[2].read_item("Goal Position") == goal2
        finally:
            act.close()
    finally:
        sim.close()
