"""Two buses, two owner threads: the daemon over the three Dynamixel servos and three
TUM drive nodes on CAN (slcan), each simulator in its own process. Both buses are
read in parallel and recorded raw; a move goes to each bus its part; an emergency stop
reaches both; a CAN bus lost mid-run faults the hand while the Dynamixel bus is still
read and reported."""

from __future__ import annotations

import contextlib
from pathlib import Path

import pytest
from daemon_rig import CAN_JOINTS, TWO_BUS_MODULE, profile_file, wait_for

from handctl.backdoor import SimulatorBackdoor
from handctl.daemon.client import ApiError, DaemonClient
from handctl.daemon.service import Daemon, DaemonConfig
from handctl.daemon.telemetry import TelemetrySettings, messages, read_recording
from handctl.simlaunch import SimulatorProcess

pytestmark = [pytest.mark.backdoor("dynamixel"), pytest.mark.backdoor("can")]



@pytest.fixture
def two_bus(tmp_path: Path):
    with contextlib.ExitStack() as stack:  # every simulator stopped, whatever fails
        dxl = SimulatorProcess(["dynamixel", "--ids", "1-3", "--baud", "1000000"])
        stack.callback(dxl.stop)
        dxl.start()
        # 100 Hz (loop and status frames): the slcan pty at 200 Hz starves on a loaded
        # shared machine, and this test is about two buses, not about the rate
        hyd = SimulatorProcess(["hydraulic", "--drives", "3", "--rate-hz", "100"])
        stack.callback(hyd.stop)
        hyd.start()
        config = DaemonConfig(profile=profile_file(tmp_path, rate_hz=100.0),
                              socket=tmp_path / "two.sock",
                              # the stale-feedback backstop is tested on its own; a generous
                              # one here keeps a loaded run of the whole suite from faulting
                              loop={"settle_s": 3.0, "stale_fault_s": 5.0},
                              endpoints={"dynamixel": dxl.endpoints["dynamixel"],
                                         "can": hyd.endpoints["can"]},
                              record=TelemetrySettings(tmp_path / "rec", flush_s=0.2),
                              activate=False, supervisor="daemon_rig:JointSupervisor")
        daemon = Daemon(config, module=TWO_BUS_MODULE, name="rig")  # type: ignore[arg-type]
        stack.callback(daemon.shutdown, "test over")
        daemon.start()
        c = DaemonClient(config.socket, timeout_s=10)
        stack.callback(c.close)
        # The drive nodes acknowledge their watchdog setting within 500 ms or the
        # adapter gives up; on a loaded machine an operator would try again, and so do we.
        for attempt in range(3):
            try:
                c.call("activate")
                break
            except ApiError as exc:
                if attempt == 2 or "DriveConfigAck" not in str(exc):
                    raise
        yield daemon, dxl, hyd, c


def test_both_buses_read_move_and_stop(two_bus) -> None:
    daemon, dxl, hyd, c = two_bus
    st = c.call("status", {"sections": ["state", "buses", "device_watchdog", "hand"]})
    assert set(st["buses"]) == {"dxl", "can"}
    assert {j["bus"] for j in st["hand"]["joints"]} == {"dxl", "can"}
    assert st["device_watchdog"]["dxl"] == pytest.approx(0.25, abs=0.02)
    assert st["device_watchdog"]["can"] is not None  # the drive nodes' command watchdog
    joints = wait_for(lambda: (j := c.call("status", {"sections": ["state"]})["state"]
                               ["joints"]) and all(v["fresh"] for v in j.values()) and j,
                      what="fresh feedback on both buses")
    assert set(joints) == {"j1", "j2", "j3", *CAN_JOINTS}
    hyd_door = SimulatorBackdoor(hyd.endpoints["backdoor"])
    dxl_door = SimulatorBackdoor(dxl.endpoints["backdoor"])
    try:
        # one request, two buses: the servo goes to its target, the drive's piston moves
        # towards its own (how well the oil-model position law tracks is the hydraulic
        # tests' subject, not this one's)
        x_f0 = hyd_door.call("truth", node=3)["truth"]["x_f_m"]
        target = 0.004 if x_f0 > 0.006 else 0.010
        c.call("move_to", {"pose": {"j1": 2.0, "f1_middle": target}})
        try:
            wait_for(lambda: abs(next(s for s in dxl_door.call("servos")["servos"]
                                      if s["id"] == 1)["position_rad"] - 2.0) < 0.05,
                     timeout_s=15, what="the servo at its target")
        except AssertionError:
            raise AssertionError(c.call("status", {"sections": [
                "lifecycle", "supervisor", "buses", "events"]})) from None
        wait_for(lambda: (hyd_door.call("truth", node=3)["truth"]["x_f_m"] - x_f0)
                 * (target - x_f0) > 0.001 ** 2, timeout_s=15,
                 what="the piston moving towards its target")
        out = c.call("emergency_stop")
        assert out["buses"] == {"dxl": "ok", "can": "ok"}
        assert not any(s["torque"] for s in dxl_door.call("servos")["servos"])
        # the CAN group's safe state; the disable frames were sent when the stop returned
        nodes = wait_for(lambda: (n := hyd_door.call("nodes")) and set(
            n["nodes"].values()) == {"disabled"} and n, timeout_s=2.0, what="drives disabled")
        armed = st["device_watchdog"]["can"]
        assert all(w == pytest.approx(armed) for w in nodes["watchdog_s"].values())
    finally:
        hyd_door.close()
        dxl_door.close()
    path = daemon.telemetry.path
    daemon.shutdown("checked")
    topics = {r.topic for r in read_recording(path)[0]}
    assert {"/bus/dynamixel/raw", "/bus/can/raw"} <= topics
    can_raw = list(messages(path, "/bus/can/raw"))
    assert {m["dir"] for m in can_raw} == {"tx", "rx"}
    assert all(isinstance(m["frame_id"], int) for m in can_raw)


def test_a_lost_can_bus_faults_the_hand_and_the_other_bus_is_still_read(two_bus) -> None:
    _daemon, _dxl, hyd, c = two_bus
    wait_for(lambda: all(v["fresh"] for v in c.call("status", {"sections": ["state"]})
                         ["state"]["joints"].values()), what="fresh feedback")
    hyd.stop()
    st = wait_for(lambda: (s := c.call("status"))["lifecycle"]["state"] == "fault" and s,
                  what="fault")
    # The slcan adapter's death reaches the daemon either as a transport error (bus
    # lost) or, as HydraulicActuators reports it today, as the drives' feedback going
    # stale (the stale-feedback backstop, naming the first to pass it): either way the
    # fault names the CAN bus or its joints.
    reason = st["lifecycle"]["reason"]
    assert "can" in reason or any(j in reason for j in CAN_JOINTS), reason
    assert st["buses"]["dxl"]["dead"] is None
    joints = wait_for(lambda: (j := c.call("status", {"sections": ["state"]})["state"]
                               ["joints"]) and all(j[n]["fresh"] for n in ("j1", "j2", "j3"))
                      and j, what="the servos still read")
    assert not any(joints[j]["fresh"] for j in CAN_JOINTS)
