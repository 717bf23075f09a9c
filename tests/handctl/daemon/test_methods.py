"""The one validation every transport shares: names, unknown parameters and the
daemon's own parameter types are refused by field before anything reaches the loop."""

from __future__ import annotations

import pytest

from handctl.daemon.loop import ControlLoop
from handctl.daemon.methods import MAX_SUBSCRIBE_HZ, METHODS, SECTIONS, TOPICS, Dispatcher
from handctl.daemon.rpc import INVALID_PARAMS, METHOD_NOT_FOUND, NOT_ALLOWED, RpcError
from handctl.daemon.settings import LoopSettings
from handctl.supervisor.api import METHOD_PARAMS


def never(*args: object) -> object:
    raise AssertionError("the loop is never started in these tests")


@pytest.fixture
def dispatcher() -> Dispatcher:
    # a loop that is never started: validation needs only its settings and lifecycle
    return Dispatcher(ControlLoop(never, never, LoopSettings(rate_hz=200.0)))  # type: ignore[arg-type]


def refused(d: Dispatcher, method: str, params: dict) -> RpcError:
    with pytest.raises(RpcError) as info:
        d.submit(method, params)
    return info.value


def test_every_supervisor_method_is_served() -> None:
    for name in METHOD_PARAMS:
        assert name in METHODS
    for name in ("grasp", "release", "move_to", "rotate", "status", "stop", "emergency_stop",
                 "subscribe", "list_methods"):
        assert name in METHODS


def test_unknown_method_lists_the_known_ones(dispatcher: Dispatcher) -> None:
    e = refused(dispatcher, "fly", {})
    assert e.code == METHOD_NOT_FOUND and "move_to" in e.data["methods"]


def test_unknown_parameter_is_named(dispatcher: Dispatcher) -> None:
    e = refused(dispatcher, "move_to", {"pose": [1, 2, 3], "speed": 3})
    assert e.code == INVALID_PARAMS and e.data["field"] == "speed"
    assert "allowed: pose" in e.message


@pytest.mark.parametrize(("params", "field"), [
    ({"rate_hz": 0}, "rate_hz"), ({"rate_hz": -1}, "rate_hz"),
    ({"rate_hz": MAX_SUBSCRIBE_HZ + 1}, "rate_hz"), ({"rate_hz": True}, "rate_hz"),
    ({"rate_hz": "10"}, "rate_hz"), ({"topics": []}, "topics"), ({"topics": "state"}, "topics"),
    ({"topics": ["state", "x"]}, "topics"),
])
def test_subscribe_params(dispatcher: Dispatcher, params: dict, field: str) -> None:
    e = refused(dispatcher, "subscribe", params)
    assert e.code == INVALID_PARAMS and e.data["field"] == field


def test_subscribe_accepts_every_topic(dispatcher: Dispatcher) -> None:
    assert dispatcher.submit("subscribe", {"topics": list(TOPICS), "rate_hz": 5}) is None


def test_status_sections(dispatcher: Dispatcher) -> None:
    assert refused(dispatcher, "status", {"sections": ["nope"]}).data["field"] == "sections"
    assert refused(dispatcher, "status", {"sections": "state"}).data["field"] == "sections"
    out = dispatcher.submit("status", {"sections": list(SECTIONS)})
    assert out["lifecycle"]["state"] == "unconfigured" and out["hand"] is None


def test_emergency_stop_reason(dispatcher: Dispatcher) -> None:
    assert refused(dispatcher, "emergency_stop", {"reason": 5}).data["field"] == "reason"
    assert refused(dispatcher, "emergency_stop", {"reason": "x" * 300}).data["field"] == "reason"


def test_motion_needs_active_and_stop_is_always_accepted(dispatcher: Dispatcher) -> None:
    e = refused(dispatcher, "move_to", {"pose": [1, 2, 3]})
    assert e.code == NOT_ALLOWED and e.data["state"] == "unconfigured"
    assert dispatcher.submit("stop", {})["note"].startswith("not active")


def test_lifecycle_not_allowed_names_state_and_allowed(dispatcher: Dispatcher) -> None:
    e = refused(dispatcher, "activate", {})
    assert e.code == NOT_ALLOWED
    assert e.data == {"state": "unconfigured", "allowed": ["configure", "fault", "shutdown"]}


def test_every_request_is_remembered_bounded(dispatcher: Dispatcher) -> None:
    for _ in range(40):
        dispatcher.submit("list_methods", {})
    assert len(dispatcher.recent) == 16 and dispatcher.recent[-1]["method"] == "list_methods"
