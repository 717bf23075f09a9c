"""The daemon with the real 3-RRS supervisor (handctl.supervisor.srrs) over three
simulated XM430-W350 in current-based position mode, built from configs/srrs.toml.

There is no world here (no object): this checks the boundary, not the grasp. The
supervisor's first cycle enables the hand; its requests are validated by field
through the daemon; a grasp closes the fingers; its transitions reach the recording
with their guard values; ``stop`` holds.
"""

from __future__ import annotations

import contextlib
import math
import time
from pathlib import Path

import pytest
from daemon_rig import SRRS_MODULE, SRRS_PROFILE, wait_for

from handctl.backdoor import SimulatorBackdoor
from handctl.daemon.client import ApiError, DaemonClient
from handctl.daemon.service import Daemon, DaemonConfig
from handctl.daemon.telemetry import TelemetrySettings, messages
from handctl.drivers.dynamixel import DynamixelBus
from handctl.simlaunch import SimulatorProcess

pytestmark = pytest.mark.backdoor("dynamixel")
HOME_DEG = 180.0 - 35.0  # shaft angle of the fingers' home (zero 180°, home -35°)


SRRS_LIMIT_DEG = 60.0


def edit_toml_copy(src: Path, dst: Path, limit_deg: float) -> None:
    import tomlkit

    doc = tomlkit.parse(src.read_text())
    for joint in doc["joint"].values():  # type: ignore[union-attr]
        joint["lower_deg"] = -limit_deg
        joint["upper_deg"] = limit_deg
    dst.write_text(tomlkit.dumps(doc))



@pytest.fixture
def srrs(tmp_path: Path):
    with contextlib.ExitStack() as stack:  # the simulator stopped, whatever fails
        sim = SimulatorProcess(["dynamixel", "--ids", "1-3", "--baud", "1000000"])
        stack.callback(sim.stop)
        sim.start()
        endpoint = sim.endpoints["dynamixel"]
        home(endpoint)
        # configs/srrs.toml (a draft) gives the fingers ±40°, but the SrrsSupervisor's
        # default model travels -20°..+52°, and it refuses a hand whose limits do not hold
        # that: the test widens the copy's limits (SRRS_LIMIT_DEG) until the two agree.
        profile = tmp_path / "srrs.toml"
        edit_toml_copy(SRRS_PROFILE, profile, SRRS_LIMIT_DEG)
        config = DaemonConfig(profile=profile, socket=tmp_path / "srrs.sock",
                              endpoints={"dxl": endpoint},
                              record=TelemetrySettings(tmp_path / "rec", flush_s=0.2),
                              activate=True, loop={"stale_fault_s": 5.0})
        daemon = Daemon(config, module=SRRS_MODULE, name="srrs")  # type: ignore[arg-type]
        stack.callback(daemon.shutdown, "test over")
        daemon.start()
        c = DaemonClient(config.socket, timeout_s=10)
        stack.callback(c.close)
        yield daemon, sim, c


def home(endpoint: str) -> None:
    """Put the fingers at home first, as a person would before starting the hand: a
    fresh simulated servo rests at shaft 0, outside the fingers' sector."""
    with DynamixelBus(endpoint, 1_000_000, 2, host_latency_s=0.05, retries=2) as bus:
        table = bus.table(1)
        goal = table.to_raw("Goal Position", math.radians(HOME_DEG))
        for i in (1, 2, 3):
            bus.write(i, "Torque Enable", 1)
            bus.write(i, "Goal Position", goal)
        wait_for(lambda: all(abs(table.from_raw("Present Position", bus.read(
            i, "Present Position")) - math.radians(HOME_DEG)) < 0.02 for i in (1, 2, 3)),
            what="fingers at home")
        for i in (1, 2, 3):
            bus.write(i, "Torque Enable", 0)
            # DynamixelActuators.verify lists a servo in another Operating Mode as a
            # problem (though enable() would set it), and the daemon refuses to configure
            # on any problem: the hand's servos are set to the profile's mode 5 here.
            bus.write(i, "Operating Mode", 5)


def test_real_supervisor_through_the_daemon(srrs) -> None:
    daemon, sim, c = srrs
    try:
        check_the_boundary(daemon, sim, c)
    except ApiError as exc:  # say why the hand stopped
        raise AssertionError(f"{exc}: {c.call('status', {'sections': ['lifecycle']})}") \
            from None


def check_the_boundary(daemon, sim, c) -> None:
    # the registered supervisor was found for the hand named srrs
    assert type(daemon.loop.supervisor).__name__ == "SrrsSupervisor"
    methods = c.call("list_methods")
    assert "rotate" in methods and "grasp_current_a" in methods["grasp"]["params"]
    assert "palm_deg" not in methods["grasp"]["params"]  # a RUTH parameter
    # refused by field, by the supervisor's own validation, through the daemon
    st = c.call("status", {"sections": ["lifecycle", "supervisor", "events"]})
    assert st["lifecycle"]["state"] == "active", st
    with pytest.raises(ApiError) as info:
        c.call("grasp", {"grasp_current_a": 5.0})
    if info.value.code == -32000:
        raise AssertionError(c.call("status", {"sections": ["lifecycle", "events"]}))
    assert info.value.code == -32602 and info.value.field == "grasp_current_a"
    st = c.call("status", {"sections": ["lifecycle", "supervisor", "events"]})
    assert st["lifecycle"]["state"] == "active", st
    with pytest.raises(ApiError) as info:
        c.call("rotate", {"axis": [0, 0, 1], "angle_deg": 10})
    assert info.value.code == -32602 and "no object is held" in info.value.error_message
    with pytest.raises(ApiError) as info:
        c.call("grasp", {"palm_deg": [1, 2]})
    if info.value.code == -32000:
        raise AssertionError(c.call("status", {"sections": ["lifecycle", "events"]}))
    assert info.value.field == "palm_deg"
    door = SimulatorBackdoor(sim.endpoints["backdoor"])
    try:
        servos = door.call("servos")["servos"]
        assert all(s["torque"] and s["mode"] == 5 for s in servos)  # enabled, mode 5
        start = [s["position_rad"] for s in servos]
        out = c.call("grasp", {"grasp_current_a": 0.4})
        assert out["accepted"] is True
        # the fingers close (goal ramps towards closed at 0.8 rad/s)
        wait_for(lambda: all(s["position_rad"] > p + 0.1 for s, p in
                             zip(door.call("servos")["servos"], start, strict=True)),
                 what="fingers closing")
        assert c.call("stop")["accepted"] is True
        t_stop = time.monotonic()
        # "stop halts the motion and holds" (docs/supervisor.md): closing goes back to
        # idle and the supervisor sends no new goals (checked in the recording below)
        wait_for(lambda: c.call("status", {"sections": ["supervisor"]})["supervisor"]
                 ["detail"]["state"] == "idle", what="the sequence halted")
        time.sleep(0.3)
    finally:
        door.close()
    st = c.call("status", {"sections": ["supervisor", "lifecycle"]})
    assert st["lifecycle"]["state"] == "active"
    assert st["supervisor"]["detail"]["state"]
    path = daemon.telemetry.path
    daemon.shutdown("checked")
    commands = list(messages(path, "/hand/command"))
    closing = [m for m in commands if m["setpoints"] and m["t_s"] < t_stop]
    assert closing and all(set(m["setpoints"]) <= {"finger1", "finger2", "finger3"}
                           for m in closing)
    assert all("effort" in sp for m in closing for sp in m["setpoints"].values())  # mode 5
    late = [m for m in commands if m["setpoints"] and m["t_s"] > t_stop + 0.1]
    assert not late, late[:3]  # nothing new after the stop took effect
    transitions = [e for e in messages(path, "/supervisor/events")
                   if e["kind"] == "transition" and e.get("origin") == "supervisor"]
    assert transitions, "the supervisor's transitions are recorded"
    assert any(e.get("values") for e in transitions)  # with the guard values


def test_the_supervisors_enable_is_a_pause_not_a_missed_deadline(srrs) -> None:
    """The supervisor's first step enables the hand (mode, gains, limits, torque: a few
    dozen transactions, longer than a 5 ms period). That is activation work: the schedule
    re-phases after it and counts a pause, as after the lifecycle's own operations."""
    _daemon, _sim, c = srrs
    wait_for(lambda: c.call("status", {"sections": ["supervisor"]})["supervisor"]["detail"]
             .get("state") == "idle", what="the supervisor's first step (enable)")
    st = c.call("status", {"sections": ["lifecycle", "loop"]})
    operations = len(st["lifecycle"]["history"])  # configure, activate: one pause each
    assert [h["event"] for h in st["lifecycle"]["history"]] == ["configure", "activate"]
    assert st["loop"]["pauses"] == operations + 1, st["loop"]
