"""The bridge as a transport, in-process over zenoh on 127.0.0.1: its queues, its
refusals of what is not an API method, state decimation, events and liveliness.

The daemon behind it is a stand-in with the Dispatcher's ``call`` contract: what the
real Dispatcher decides is tested through real daemons in hil_tests/fleet/.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from handctl.daemon.board import Board, Snapshot
from handctl.daemon.client import ApiError
from handctl.daemon.rpc import RpcError
from handctl.fleet import config
from handctl.fleet.bridge import Bridge, BridgeSettings
from handctl.fleet.client import FleetClient
from handctl.fleet.launch import free_port, hand_config, planner_config


class Api:
    """Stands in for ``Dispatcher.call``: records calls, refuses move_to, grasp waits."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, dict[str, Any], str]] = []
        self.release = threading.Event()

    def call(self, method: str, params: dict[str, Any], *, client: str = "") -> Any:
        self.calls.append((method, params, client))
        if method == "grasp":
            self.release.wait(10.0)
        if method == "move_to":
            raise RpcError.invalid_params("move_to", "pose", "outside the map")
        return {"done": method, "params": params}


def until(cond: Any, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.01)
    return False


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Any]:
    made: list[Any] = []

    def make(**settings: Any) -> tuple[Bridge, Api, Board, FleetClient]:
        port = free_port()
        api, board = Api(), Board()
        bridge = Bridge(api, board, config.load(hand_config(tmp_path / "h.json5", port)),
                        BridgeSettings(name="h1", **settings))
        bridge.start()
        client = FleetClient(planner_config(tmp_path / "p.json5", [port]), timeout_s=5.0)
        made.extend([api, client, bridge])
        client.wait_for({"h1"})
        return bridge, api, board, client

    yield make
    for obj in made:
        if isinstance(obj, Api):
            obj.release.set()
        else:
            obj.close()


def test_results_and_refusals_come_back_as_the_daemon_gave_them(rig: Any) -> None:
    _, api, _, client = rig()
    assert client.call("h1", "status", {"sections": ["loop"]}) == {
        "done": "status", "params": {"sections": ["loop"]}}
    with pytest.raises(ApiError) as err:
        client.call("h1", "move_to", {"pose": [1, 2, 3]})
    assert err.value.code == -32602 and err.value.field == "pose"
    assert [c[2] for c in api.calls] == ["zenoh", "zenoh"]


@pytest.mark.parametrize("method", ["subscribe", "unsubscribe", "fly"])
def test_what_is_not_an_api_method_over_zenoh_never_reaches_the_daemon(
        rig: Any, method: str) -> None:
    _, api, _, client = rig()
    with pytest.raises(ApiError) as err:
        client.call("h1", method)
    assert err.value.code == -32601
    assert api.calls == []


@pytest.mark.parametrize("key", ["hands/h1/rpc/*", "hands/h1/rpc/**", "hands/*/rpc/*"])
def test_a_wildcard_query_names_no_method_and_is_refused(rig: Any, key: str) -> None:
    from handctl.fleet import messages

    _, api, _, client = rig()
    replies = list(client.session.get(key, timeout=5.0))
    assert len(replies) == 1 and replies[0].err is not None
    assert messages.decode(replies[0].err.payload.to_bytes())["code"] == -32601
    assert api.calls == []


def test_a_full_queue_is_answered_at_once_and_an_emergency_stop_is_never_queued(
        rig: Any) -> None:
    _, api, _, client = rig(workers=1, queue_size=1)
    results: list[Any] = []
    threads = [threading.Thread(target=lambda: results.append(client.call("h1", "grasp")))
               for _ in range(2)]
    for t in threads:
        t.start()
        until(lambda: len(api.calls) >= 1)
    time.sleep(0.2)  # the first grasp holds the worker, the second waits in the queue
    t0 = time.monotonic()
    with pytest.raises(ApiError) as err:
        client.call("h1", "status")
    assert err.value.code == -32002 and err.value.data["why"] == "bridge busy"
    assert client.call("h1", "emergency_stop", {"reason": "test"})["done"] == "emergency_stop"
    assert time.monotonic() - t0 < 3.0  # answered while the worker is still blocked
    api.release.set()
    for t in threads:
        t.join(10.0)
    assert [r["done"] for r in results] == ["grasp", "grasp"]


def test_state_is_published_once_per_new_cycle_at_most_at_the_configured_rate(
        rig: Any) -> None:
    bridge, _, board, client = rig(state_hz=20.0)
    got: list[dict[str, Any]] = []
    client.on_state(lambda hand, msg: got.append(msg))
    time.sleep(0.2)
    assert got == []  # no cycle with state yet: nothing to publish
    def snap(cycle: int) -> Snapshot:
        return Snapshot(time.monotonic(), cycle, "active", _state(), None, None)

    board.publish(snap(1))
    assert until(lambda: len(got) == 1)
    time.sleep(0.3)
    assert len(got) == 1  # the same cycle is not sent again
    t0 = time.monotonic()
    stop = threading.Event()

    def loop() -> None:  # a 200 Hz loop
        c = 2
        while not stop.wait(0.005):
            board.publish(snap(c))
            c += 1

    th = threading.Thread(target=loop)
    th.start()
    time.sleep(1.0)
    stop.set()
    th.join()
    elapsed = time.monotonic() - t0
    # decimated: the bridge ticks on absolute deadlines at 20 Hz, so however fast the
    # loop ran it sent at most one sample per tick (an upper bound load cannot break)
    assert 1 <= len(got) - 1 <= 20.0 * elapsed + 2
    seqs = [m["seq"] for m in got]
    assert seqs == list(range(1, len(got) + 1))
    assert bridge.as_dict()["states"] == len(got)


def _state() -> Any:
    import numpy as np

    from handctl.actuator import Sample
    from handctl.hands.base import HandState

    now = time.monotonic()
    s = Sample(t_s=now, joints=("j",), position=np.array([0.5]), velocity=np.array([0.0]),
               effort=np.array([np.nan]), stamp_s=np.array([now]))
    return HandState(t_s=now, sample=s, feedback=True)


def test_events_are_forwarded_in_order_and_a_loss_is_reported(rig: Any) -> None:
    _, _, board, client = rig(events_poll_s=0.3)
    got: list[dict[str, Any]] = []
    client.on_events(lambda hand, msg: got.append(msg))
    time.sleep(0.4)
    for i in range(3):
        board.events.add({"t_s": 0.0, "kind": "transition", "message": f"e{i}"})
    assert until(lambda: len(got) == 3)
    assert [e["message"] for e in got] == ["e0", "e1", "e2"]
    for i in range(300):  # more than the ring holds between two polls
        board.events.add({"t_s": 0.0, "kind": "warning", "message": f"w{i}"})
    assert until(lambda: any(e["kind"] == "lost" for e in got))
    lost = next(e for e in got if e["kind"] == "lost")
    assert lost["count"] == 300 - 256
    assert until(lambda: got[-1].get("message") == "w299")


def test_the_liveliness_token_lives_as_long_as_the_bridge(rig: Any) -> None:
    bridge, _, _, client = rig()
    changes: list[tuple[str, bool]] = []
    client.on_alive(lambda hand, up: changes.append((hand, up)))
    assert until(lambda: changes == [("h1", True)])
    bridge.close()
    assert until(lambda: changes == [("h1", True), ("h1", False)], 2.0)
    assert client.alive() == set()


def test_a_query_naming_a_method_for_every_hand_is_answered_by_each(rig: Any) -> None:
    from handctl.fleet import messages

    _, api, _, client = rig()
    replies = list(client.session.get("hands/*/rpc/status", timeout=5.0))
    assert [str(r.ok.key_expr) for r in replies if r.ok] == ["hands/h1/rpc/status"]
    assert messages.decode(replies[0].ok.payload.to_bytes())["result"]["done"] == "status"
    assert [c[0] for c in api.calls] == ["status"]
