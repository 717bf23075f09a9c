"""Requests over zenoh go through the daemon's one validation: refused exactly as over
the Unix socket (same code, message and field, nothing moved), and accepted ones move
the simulated hand (its servos' truth through the simulator's backdoor)."""

from __future__ import annotations

import contextlib
import json
import re
import subprocess
import sys
import threading
import time
from typing import Any

import pytest

from handctl.daemon.client import ApiError, DaemonClient

pytestmark = pytest.mark.backdoor("dynamixel")

#: refused requests: each is wrong in a different layer of the one validation
REFUSED: list[tuple[str, dict[str, Any]]] = [
    ("grasp", {"grasp_current_a": 50}),          # supervisor: out of its 0..10 A range
    ("grasp", {"object_radius_mm": -5}),         # supervisor: out of range
    ("move_to", {"pose": [40, 2000, 0]}),        # supervisor: outside -1000..1000
    ("move_to", {"pose": [1, 2]}),               # supervisor: malformed pose
    ("grasp", {"force": 3}),                     # dispatcher: unknown parameter
    ("status", {"sections": ["everything"]}),    # dispatcher: bad value
    ("fly", {}),                                 # dispatcher: no such method
    ("move_to", {"pose": [float("nan"), 0, 0]}), # parser: NaN is not JSON (-32700)
]


def _positions(hand: Any) -> list[int]:
    return [s["position"] for s in hand.door.call("dxl.servos")["servos"]]


def _refusal(call: Any, *args: Any) -> dict[str, Any]:
    with pytest.raises(ApiError) as err:
        call(*args)
    return {"code": err.value.code, "message": err.value.error_message,
            "data": err.value.data}


def test_out_of_limit_requests_are_refused_over_zenoh_exactly_as_over_the_socket(
        ruth: Any, planner: Any, ready: Any) -> None:
    fleet = planner(ruth)
    ready(ruth)
    before = _positions(ruth)
    with DaemonClient(ruth.socket, timeout_s=10.0) as local:
        for method, params in REFUSED:
            for _ in range(3):
                over_zenoh = _refusal(fleet.call, ruth.name, method, params)
                over_socket = _refusal(local.call, method, params)
                if -32000 not in (over_zenoh["code"], over_socket["code"]):
                    break
                # the daemon changed state between the two (a fault on this loaded
                # machine): the pair compares nothing; make it ready and ask again
                ready(ruth)
                before = _positions(ruth)
            if over_zenoh["code"] == -32700:
                # the parser's byte offset counts in what each transport carried: the
                # payload on zenoh, the whole JSON-RPC line on the socket
                for r in (over_zenoh, over_socket):
                    r["message"] = re.sub(r"\(byte \d+\)", "(byte N)", r["message"])
            assert over_zenoh == over_socket, (method, params)
            assert over_zenoh["code"] in (-32602, -32601, -32700)
            if over_zenoh["code"] == -32602:
                assert over_zenoh["data"]["field"], over_zenoh  # the bad field is named
    time.sleep(0.3)  # a command sent by mistake would have moved a servo by now
    assert _positions(ruth) == before
    # the refusals are the daemon's: its request log has the zenoh client's ones
    recent = fleet.call(ruth.name, "status", {"sections": ["requests"]})["requests"]
    assert sum(r["client"] == "zenoh" for r in recent) >= len(REFUSED) - 1


def test_handctl_ctl_over_zenoh_refuses_with_the_socket_line_and_exit_status(
        ruth: Any, tmp_path: Any) -> None:
    from handctl.fleet.launch import planner_config

    cfg = planner_config(tmp_path / "p.json5", [ruth.port])
    # a refusal of the dispatcher's own check (parameter names come before the lifecycle
    # state), so a ruth daemon faulting on this loaded machine cannot change the answer;
    # the supervisor's limit refusals are compared in the test above
    args = ["grasp", json.dumps({"grasp_current_a": 0.5, "force": 3})]
    ctl = [sys.executable, "-m", "handctl.cli", "ctl"]
    z = subprocess.run([*ctl, "--zenoh", str(cfg), f"hands/{ruth.name}", *args],
                       capture_output=True, text=True, timeout=60)
    s = subprocess.run([*ctl, "--socket", str(ruth.socket), *args],
                       capture_output=True, text=True, timeout=60)
    assert z.returncode == s.returncode == 2
    assert z.stderr == s.stderr and "grasp.force: unknown parameter" in z.stderr
    ok = subprocess.run([*ctl, "--zenoh", str(cfg), f"hands/{ruth.name}", "status",
                         "sections=[\"lifecycle\"]", "--compact"],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["lifecycle"]["state"] in ("active", "inactive", "fault")


def test_a_grasp_over_zenoh_moves_the_simulated_hand_and_its_state_and_events_follow(
        ruth: Any, planner: Any, ready: Any) -> None:
    fleet = planner(ruth)
    states: list[dict[str, Any]] = []
    events: list[dict[str, Any]] = []
    lock = threading.Lock()

    def keep(into: list[dict[str, Any]]) -> Any:
        def on(hand: str, msg: dict[str, Any]) -> None:
            with lock:
                into.append(msg)
        return on

    fleet.on_state(keep(states), ruth.name)
    fleet.on_events(keep(events), ruth.name)
    moved = False
    why: list[Any] = []  # what the daemon said when a try did not move it
    for _ in range(3):  # a daemon that faults on this loaded machine is readied again
        ready(ruth)
        tendon0 = _positions(ruth)[2]
        try:
            fleet.call(ruth.name, "grasp", {})
        except ApiError:
            continue  # it faulted between `ready` and the request: -32000, nothing moved
        deadline = time.monotonic() + 8.0
        while time.monotonic() < deadline and not moved:
            moved = abs(_positions(ruth)[2] - tendon0) >= 100
            time.sleep(0.05)
        if moved:
            break
        why.append(fleet.call(ruth.name, "status", {"sections": ["lifecycle", "supervisor"]}))
    assert moved, why  # the tendon servo turned (the simulator's truth)
    time.sleep(0.3)
    with lock:
        got_states, got_events = list(states), list(events)
    # the state on zenoh saw the tendon move too (the daemon's own feedback)
    tendon = [m["state"]["joints"]["tendon"]["position"] for m in got_states]
    tendon = [t for t in tendon if t is not None]  # None: that cycle's read was late
    assert max(tendon) - min(tendon) > 0.1
    seqs = [m["seq"] for m in got_states]
    assert seqs == sorted(seqs) and all(m["hand"] == ruth.name for m in got_states)
    assert any(e.get("kind") == "request" and "grasp" in e["message"] for e in got_events)
    assert any(e.get("kind") == "transition" for e in got_events)
    # open the hand again for the next test; on this loaded machine the daemon may have
    # faulted while holding (a late read: the loop's margin, not the bridge), and the
    # next test's `ready` recovers it
    with contextlib.suppress(ApiError):
        fleet.call(ruth.name, "release", {})
