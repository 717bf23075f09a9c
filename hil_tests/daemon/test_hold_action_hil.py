"""A supervisor's ``hold`` that one servo does not answer is a warning, not a fault.

``DynamixelActuators.hold`` reads the joints it freezes; a servo that does not reply
(a lost reply on a loaded bus) keeps its last goal and the adapter raises. The daemon
used to turn that into a lifecycle fault, which bypassed the supervisor's staged
degradation (its monitor escalates hold -> safe -> stop while the feedback stays
stale, and the stale backstop faults the daemon after ``--stale-fault``): found by
``handctl demo`` under load, where a late cycle's hold met a late reply. Here the
servo is muted on purpose, the hold still freezes the servos that answer, the
daemon stays active and says what happened. The same for a safe stop whose policy is
hold (RUTH's), after one retry.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Mapping
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from daemon_rig import IDS, build, load_profile, profile_file

from handctl.daemon.client import DaemonClient
from handctl.daemon.service import Daemon, DaemonConfig
from handctl.daemon.telemetry import TelemetrySettings
from handctl.supervisor.api import Decision, Observation

#: the rig with the hold safe-state policy (RUTH's): its safe stop is a hold
HOLD_RIG = SimpleNamespace(load_profile=lambda p: {**load_profile(p), "safe_state": "hold"},
                           build=build)


class ActionOnRequest:
    """``stop`` -> one ``hold`` action on the next step, ``release`` -> one ``safe_stop``.

    ``request`` runs on the daemon's slow-work thread and ``step`` on the loop thread:
    the actions pass through a queue (a shared attribute read and reset by ``step``
    could lose one that arrived in between)."""

    def __init__(self, hand: Any) -> None:
        self.pending: queue.SimpleQueue[str] = queue.SimpleQueue()

    def request(self, method: str, params: Mapping[str, Any]) -> dict[str, Any]:
        action = {"stop": "hold", "release": "safe_stop"}.get(method, "none")
        self.pending.put(action)
        return {"action": action}

    def step(self, obs: Observation) -> Decision:
        try:
            action = self.pending.get_nowait()
        except queue.Empty:
            action = "none"
        return Decision(action=action)  # type: ignore[arg-type]

    def status(self) -> dict[str, Any]:
        return {"state": "test"}

    def graph(self, fmt: str = "mermaid") -> str:
        return "stateDiagram-v2"


@pytest.fixture
def daemon_over_sim(tmp_path: Path):
    from firmware_sim.devices.dynamixel import SimulatedDynamixelBus

    sim = SimulatedDynamixelBus(model="XM430-W350", ids=list(IDS), baud=1_000_000)
    config = DaemonConfig(profile=profile_file(tmp_path), socket=tmp_path / "d.sock",
                          endpoints={"dynamixel": sim.path},
                          record=TelemetrySettings(None), activate=True,
                          supervisor="daemon_rig:JointSupervisor",  # replaced below
                          stale_fault_s=30.0)  # the backstop is not what this is about
    daemon = Daemon(config, module=HOLD_RIG, name="rig")  # type: ignore[arg-type]
    daemon.supervisor_factory = ActionOnRequest
    daemon.start()
    try:
        yield daemon, sim, DaemonClient(config.socket, timeout_s=10.0)
    finally:
        daemon.shutdown("test over")
        sim.close()


def _events(client: DaemonClient) -> list[dict[str, Any]]:
    return client.call("status", {"sections": ["events"]})["events"]


@pytest.mark.backdoor("dynamixel")
@pytest.mark.parametrize("method,action", [("stop", "hold"), ("release", "safe_stop")])
def test_a_hold_one_servo_does_not_answer_warns_and_holds_the_others(
        daemon_over_sim, method: str, action: str) -> None:
    _daemon, sim, client = daemon_over_sim
    # servos 1 and 3 on their way to a far goal: the hold must replace it with where
    # they are (the goal written here is the simulator's truth, not through the daemon)
    far = {i: sim.servos[i].read_item("Present Position") + 1500 for i in (1, 3)}
    for i, goal in far.items():
        sim.servos[i].write_item("Goal Position", goal)
    sim.servos[2].muted = True
    client.call(method)
    deadline = time.monotonic() + 5.0
    warning = None
    while warning is None and time.monotonic() < deadline:
        warning = next((e for e in _events(client)
                        if f"{action} incomplete" in e["message"]), None)
        time.sleep(0.05)
    assert warning is not None, _events(client)
    assert "not read" in warning["message"] and "servo 2" in warning["message"]
    assert client.call("status", {"sections": ["lifecycle"]})["lifecycle"]["state"] == "active"
    time.sleep(0.3)
    for i in (1, 3):  # the servos that answered were stopped short of the far goal
        servo = sim.servos[i]
        goal = servo.read_item("Goal Position")
        assert goal < far[i] - 100, (i, goal, far[i])
        assert abs(goal - servo.read_item("Present Position")) <= 5
    sim.servos[2].muted = False

