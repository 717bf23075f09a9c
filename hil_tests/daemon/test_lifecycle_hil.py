"""Lifecycle on the bus: inactive reads but never moves, active moves, an emergency stop
puts every servo in the safe state, recover needs no restart."""

from __future__ import annotations

import time

import pytest
from daemon_rig import wait_for

from handctl.daemon.client import ApiError


@pytest.mark.backdoor("dynamixel")
def test_inactive_reads_and_nothing_moves(make_daemon) -> None:
    rig = make_daemon(activate=False)
    c = rig.client()
    before = rig.goals()
    st = c.call("status")
    assert st["lifecycle"]["state"] == "inactive"
    assert "verified" in st["lifecycle"]["reason"]
    # the loop reads: positions arrive and are fresh
    wait_for(lambda: c.call("status", {"sections": ["state"]})["state"]["joints"]["j1"]
             ["fresh"], what="fresh feedback")
    with pytest.raises(ApiError) as info:
        c.call("move_to", {"pose": {"j1": 2.0}})
    assert info.value.code == -32000 and info.value.data["state"] == "inactive"
    assert not any(rig.torque().values())
    time.sleep(0.1)
    assert rig.goals() == before


@pytest.mark.backdoor("dynamixel")
def test_activate_move_stop_estop_recover(make_daemon) -> None:
    rig = make_daemon(activate=False)
    c = rig.client()
    out = c.call("activate")
    assert out["state"] == "active"
    armed = out["device_watchdog_s"]["dxl"]  # the 0.25 s asked for, in 20 ms units
    assert armed == pytest.approx(0.25, abs=0.02)
    assert all(rig.torque().values())
    assert all(rig.sim.servos[i].read_item("Bus Watchdog") == round(armed / 0.02)
               for i in (1, 2, 3))
    c.call("move_to", {"pose": {"j1": 2.0, "j2": 4.0}})
    table = rig.daemon.loop.plant.hand.groups["dxl"].bus.table(1)
    want = {1: table.to_raw("Goal Position", 2.0), 2: table.to_raw("Goal Position", 4.0)}
    wait_for(lambda: all(rig.goals()[i] == want[i] for i in want), what="goals on the bus")
    wait_for(lambda: c.call("status", {"sections": ["supervisor"]})["supervisor"]["status"]
             == "holding", timeout_s=10.0, what="target reached")
    assert rig.sim.servos[1].position_rad == pytest.approx(2.0, abs=0.03)

    out = c.call("emergency_stop", {"reason": "test"})
    assert out["state"] == "fault" and out["buses"] == {"dxl": "ok"}
    # torque_off (the rig's safe state) goes out in one SYNC_WRITE, which has no reply:
    # "ok" means sent; the simulator applies it once its thread has taken the bytes,
    # which on a loaded machine can be some ms later
    wait_for(lambda: not any(rig.torque().values()), timeout_s=1.0, what="torque off")
    st = c.call("status", {"sections": ["lifecycle"]})
    assert st["lifecycle"]["state"] == "fault" and "test" in st["lifecycle"]["reason"]
    with pytest.raises(ApiError) as info:
        c.call("move_to", {"pose": {"j1": 3.0}})
    assert info.value.code == -32000 and "fault" in info.value.error_message
    with pytest.raises(ApiError) as info:
        c.call("activate")
    assert info.value.data["allowed"] == ["cleanup", "fault", "recover", "shutdown"]

    assert c.call("recover")["state"] == "inactive"
    assert c.call("activate")["state"] == "active"
    c.call("move_to", {"pose": {"j3": 3.0}})
    wait_for(lambda: rig.goals()[3] == table.to_raw("Goal Position", 3.0), what="j3 goal")


@pytest.mark.backdoor("dynamixel")
def test_deactivate_holds_and_stops_stepping(rig) -> None:
    c = rig.client()
    assert c.call("deactivate")["state"] == "inactive"
    # the hold's SYNC_WRITE has no status reply: the host is done once its bytes are
    # written, the simulator applies them a little later (seen: +1 tick on every servo
    # when read at once, in 1 of ~4 CI runs); take the goals once they have settled
    before = rig.goals()
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        time.sleep(0.02)
        now = rig.goals()
        if now == before:
            break
        before = now
    # stop is always accepted; nothing moves while inactive
    assert c.call("stop")["note"].startswith("not active")
    time.sleep(0.1)
    assert rig.goals() == before


def test_status_has_every_section(rig) -> None:
    c = rig.client()
    st = c.call("status")
    for section in ("lifecycle", "hand", "state", "supervisor", "loop", "buses",
                    "device_watchdog", "events", "requests", "telemetry", "api", "systemd"):
        assert section in st, section
    assert st["hand"]["joints"][0]["name"] == "j1"
    assert st["loop"]["rate_hz"] == 200.0
    assert set(st["loop"]["stages"]) == {"read", "estimate", "step", "write"}
    assert st["telemetry"]["file"].endswith(".mcap")
    methods = c.call("list_methods")
    for m in ("grasp", "release", "move_to", "rotate", "status", "stop", "emergency_stop",
              "subscribe", "list_methods"):
        assert m in methods
