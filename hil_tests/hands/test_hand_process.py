"""``python -m firmware_sim hand`` as a child process, reached only through what READY names.

The way the demo and the HIL suite of issue 14 start a hand: handctl's
``SimulatorProcess`` reads the READY line, the drivers open the printed
endpoints (real time, wire timing on), the backdoor is the owner-only Unix
socket. Pulling the bus cable (backdoor ``fault unplug``) silences every servo
while the port stays open, as a cable pulled between the USB adapter and the
hand does; putting it back brings them back with their state.
"""

from __future__ import annotations

import math
import os
import stat
import time

import numpy as np
import pytest

from handctl.actuator import Setpoint
from handctl.backdoor import SimulatorBackdoor
from handctl.drivers.dynamixel import DynamixelBus
from handctl.drivers.dynamixel.actuators import DynamixelActuators
from handctl.simlaunch import SimulatorProcess
from protocols.endpoint import Endpoint


@pytest.mark.backdoor("dynamixel")
def test_the_ruth_hand_as_a_child_process_and_its_bus_pulled_and_put_back(hand_kit) -> None:
    with SimulatorProcess(["hand", "--profile", str(hand_kit.profile_path("ruth"))]) as sim:
        assert set(sim.endpoints) == {"dxl", "backdoor"}
        dxl = Endpoint.parse(sim.endpoints["dxl"])
        assert dxl.scheme == "serial" and dxl.int_param("baud") == 1_000_000
        socket_path = Endpoint.parse(sim.endpoints["backdoor"]).address
        assert stat.S_IMODE(os.stat(socket_path).st_mode) == 0o600
        door = SimulatorBackdoor(sim.endpoints["backdoor"])
        try:
            info = door.call("hand")
            assert info["hand"] == "ruth" and info["realtime"] is True
            assert info["roles"] == {"palm_left": "theta1", "palm_right": "theta2",
                                     "tendon": "tendon"}
            with DynamixelBus(sim.endpoints["dxl"], return_delay_s=0.0,
                              host_latency_s=0.01) as bus:
                act = DynamixelActuators(bus, hand_kit.dynamixel_joints("ruth"))
                assert act.verify() == []  # models and modes as the profile says
                act.enable()
                home = act.read(time.monotonic() + 0.2).position
                assert home == pytest.approx(np.radians([90.0, 90.0, 0.0]), abs=1e-3)
                door.call("fault", fault="unplug", bus="dxl")
                sample = act.read(time.monotonic() + 0.2)
                assert {f.kind for f in sample.faults} == {"timeout"}
                assert np.isnan(sample.position).all()
                assert door.call("faults")["unplugged"] == ["dxl"]
                door.call("fault", fault="replug", bus="dxl")
                act.command({"palm_left": Setpoint(position=math.radians(100.0))})
                time.sleep(0.5)
                sample = act.read(time.monotonic() + 0.2)
                assert not sample.faults
                assert sample.position[0] == pytest.approx(math.radians(100.0), abs=0.01)
                truth = door.call("truth")["truth"]
                assert truth["mechanism"]["theta1_rad"] == pytest.approx(math.radians(100.0),
                                                                        abs=0.01)
            stats = door.call("stats")
            assert stats["sim_per_wall"] > 0.9  # the world keeps up with the wall clock
        finally:
            door.close()
