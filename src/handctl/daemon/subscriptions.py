"""``subscribe``: what changed since the client was last told (Klipper's subscriptions).

A subscription names topics (``state``, ``supervisor``, ``loop``, ``lifecycle``,
``buses``: sections of ``status``; ``events``: the event stream) and a rate.
At each tick its :meth:`Subscription.delta` compares the current values with
what *this client was last sent* and returns only the leaves that differ, as
a nested partial object. Because the comparison is against what was sent, a
tick skipped for a slow client loses nothing: the next delta carries every
change since (intermediate values are coalesced, which is the right thing for
state). Events are a stream, numbered: a client that falls more than the
event ring behind is told how many it lost.
"""

from __future__ import annotations

import math
from typing import Any

from handctl.daemon.board import EventLog

Path = tuple[str, ...]

#: sections of ``status`` that are streamed as deltas
STATE_TOPICS: tuple[str, ...] = ("state", "supervisor", "loop", "lifecycle", "buses")


def flatten(obj: Any, prefix: Path = ()) -> dict[Path, Any]:
    """Leaves of nested dicts by path (lists and scalars are leaves)."""
    if isinstance(obj, dict) and obj:
        out: dict[Path, Any] = {}
        for k, v in obj.items():
            out.update(flatten(v, (*prefix, str(k))))
        return out
    return {prefix: obj}


def unflatten(leaves: dict[Path, Any]) -> dict[str, Any]:
    """The nested partial object of ``leaves``."""
    out: dict[str, Any] = {}
    for path, value in leaves.items():
        node = out
        for key in path[:-1]:
            nxt = node.get(key)
            if not isinstance(nxt, dict):
                nxt = node[key] = {}
            node = nxt
        if path:
            node[path[-1]] = value
    return out


class Subscription:
    """One client's subscription (used only on the API thread)."""

    def __init__(self, topics: list[str], rate_hz: float, events: EventLog) -> None:
        self.topics = topics
        self.period_s = 1.0 / rate_hz
        self.next_due_s = -math.inf
        self._sent: dict[Path, Any] = {}
        self._events = events
        self._event_seq = events.next_seq - 1
        self.seq = 0
        #: ticks not sent because the client was not reading (their changes coalesced)
        self.coalesced = 0
        self._coalesced_since = 0

    def due(self, now_s: float) -> bool:
        return now_s >= self.next_due_s

    def skip(self, now_s: float) -> None:
        """The client is too slow this tick: send nothing, keep what was last sent."""
        self.coalesced += 1
        self._coalesced_since += 1
        self.next_due_s = now_s + self.period_s

    def delta(self, now_s: float, current: dict[str, Any]) -> dict[str, Any] | None:
        """The notification params for this tick, or None when nothing changed."""
        self.next_due_s = now_s + self.period_s
        leaves = flatten({t: current[t] for t in self.topics if t in current})
        changed = {p: v for p, v in leaves.items() if self._sent.get(p, _MISSING) != v}
        for gone in set(self._sent) - set(leaves):
            changed[gone] = None
        params: dict[str, Any] = {}
        if changed:
            params["changes"] = unflatten(changed)
            self._sent = leaves
        if "events" in self.topics:
            events, lost = self._events.since(self._event_seq)
            if events:
                self._event_seq = events[-1]["seq"]
                params["events"] = events
            if lost:
                params["events_lost"] = lost
        if not params:
            return None
        self.seq += 1
        params["seq"] = self.seq
        if self._coalesced_since:
            params["coalesced"] = self._coalesced_since
            self._coalesced_since = 0
        return params


_MISSING = object()
