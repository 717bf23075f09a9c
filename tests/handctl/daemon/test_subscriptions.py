"""Subscriptions send only what changed since the client was last sent; skipped ticks
coalesce, never lose a change; events are numbered and losses reported."""

from __future__ import annotations

from handctl.daemon.board import EventLog
from handctl.daemon.subscriptions import Subscription, flatten, unflatten


def test_flatten_round_trip() -> None:
    obj = {"state": {"joints": {"a": {"position": 1.0, "fresh": True}}, "faults": []},
           "loop": {"cycles": 3}}
    assert unflatten(flatten(obj)) == obj


def test_first_delta_is_everything_then_only_changes() -> None:
    sub = Subscription(["state"], 10.0, EventLog())
    cur = {"state": {"joints": {"a": {"position": 1.0}, "b": {"position": 2.0}}}}
    first = sub.delta(0.0, cur)
    assert first is not None and first["changes"] == cur and first["seq"] == 1
    assert sub.delta(0.1, cur) is None  # nothing changed: nothing sent
    cur2 = {"state": {"joints": {"a": {"position": 1.5}, "b": {"position": 2.0}}}}
    d = sub.delta(0.2, cur2)
    assert d is not None and d["changes"] == {"state": {"joints": {"a": {"position": 1.5}}}}


def test_skipped_ticks_coalesce_every_change() -> None:
    sub = Subscription(["state"], 10.0, EventLog())
    sub.delta(0.0, {"state": {"a": 1, "b": 1, "c": 1}})
    # the client is slow for two ticks: a then b change, then a changes back... c changes
    sub.skip(0.1)
    sub.skip(0.2)
    d = sub.delta(0.3, {"state": {"a": 1, "b": 2, "c": 3}})
    assert d is not None
    assert d["changes"] == {"state": {"b": 2, "c": 3}}
    assert d["coalesced"] == 2 and sub.coalesced == 2


def test_removed_keys_are_sent_as_null() -> None:
    sub = Subscription(["state"], 10.0, EventLog())
    sub.delta(0.0, {"state": {"a": 1, "b": 2}})
    d = sub.delta(0.1, {"state": {"a": 1}})
    assert d is not None and d["changes"] == {"state": {"b": None}}


def test_events_stream_and_losses() -> None:
    log = EventLog(size=4)
    sub = Subscription(["events"], 10.0, log)
    log.add({"kind": "info", "message": "one"})
    d = sub.delta(0.0, {})
    assert d is not None and [e["message"] for e in d["events"]] == ["one"]
    for i in range(10):
        log.add({"kind": "info", "message": f"m{i}"})
    d = sub.delta(0.1, {})
    assert d is not None
    assert [e["message"] for e in d["events"]] == ["m6", "m7", "m8", "m9"]
    assert d["events_lost"] == 6


def test_due_follows_the_rate() -> None:
    sub = Subscription(["state"], 4.0, EventLog())
    assert sub.due(0.0)
    sub.delta(0.0, {"state": {"a": 1}})
    assert not sub.due(0.2) and sub.due(0.25)
