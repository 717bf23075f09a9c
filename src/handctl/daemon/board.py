"""What the loop publishes for everyone else: the latest :class:`Snapshot` and a
numbered ring of events.

The loop thread never waits for a reader. Each cycle it replaces
:attr:`Board.snapshot` with a new immutable object (one reference assignment)
and appends events to a fixed-size ring; the API thread, subscribers and
telemetry read whatever is latest, at their own pace. A reader that falls
more than the ring's length behind learns how many events it lost (the
sequence numbers have a gap) instead of making the loop keep them.

:func:`plain` and :data:`ENCODER` turn snapshots into JSON for the API and
telemetry: numpy arrays become lists and NaN (not measured) becomes ``null``.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import msgspec
import numpy as np

from handctl.actuator import Setpoint
from handctl.hands.base import HandState
from handctl.supervisor.api import Event

log = logging.getLogger("handctl.daemon.loop")  # events are the loop's

def _enc_hook(obj: Any) -> Any:
    if isinstance(obj, np.ndarray | np.generic):
        return obj.tolist()
    if hasattr(obj, "value") and isinstance(obj.value, str):  # enums
        return obj.value
    return str(obj)


#: JSON encoder for everything the daemon sends or records (NaN/inf -> null)
ENCODER = msgspec.json.Encoder(enc_hook=_enc_hook)


def setpoints(sps: dict[str, Setpoint]) -> dict[str, dict[str, float]]:
    """Setpoints as ``{joint: {"position": ..}}`` with only the commanded fields."""
    return {name: {k: v for k, v in (("position", sp.position), ("velocity", sp.velocity),
                                     ("effort", sp.effort)) if v is not None}
            for name, sp in sps.items()}


def plain(obj: Any) -> Any:
    """``obj`` as JSON-ready plain data (the same conversion as :data:`ENCODER`)."""
    return msgspec.json.decode(ENCODER.encode(obj))


def event_dict(ev: Event) -> dict[str, Any]:
    """A supervisor event as plain data."""
    out: dict[str, Any] = {"t_s": ev.t_s, "kind": ev.kind, "message": ev.message}
    if ev.source or ev.target:
        out["from"] = ev.source
        out["to"] = ev.target
    if ev.values:
        out["values"] = ev.values
    return out


@dataclass(frozen=True)
class Snapshot:
    """The loop's view at the end of one cycle (never mutated after publishing)."""

    t_s: float
    #: cycles run since the daemon started
    cycle: int
    lifecycle: str
    state: HandState | None
    fresh: np.ndarray | None
    age_s: np.ndarray | None
    #: setpoints actually sent this cycle (after the stale-feedback guard)
    sent: dict[str, Setpoint] = field(default_factory=dict)
    action: str = "none"
    severity: str = "ok"
    status_line: str = ""
    supervisor: dict[str, Any] = field(default_factory=dict)
    #: slot of the schedule this cycle ran in (restarts at 0 after a pause)
    slot: int = 0

    def state_dict(self) -> dict[str, Any]:
        """Joint values, freshness, faults and estimates as plain data."""
        st = self.state
        if st is None:
            return {}
        s = st.sample
        joints = {}
        for i, name in enumerate(s.joints):
            joints[name] = {"position": s.position[i], "velocity": s.velocity[i],
                            "effort": s.effort[i],
                            "fresh": bool(self.fresh[i]) if self.fresh is not None else None,
                            "age_s": self.age_s[i] if self.age_s is not None else None}
            for key, arr in s.extra.items():
                joints[name][key] = arr[i]
        return plain({"t_s": st.t_s, "feedback": st.feedback, "joints": joints,
                      "faults": [{"joint": f.joint, "kind": f.kind, "message": f.message,
                                  "recoverable": f.recoverable} for f in st.faults],
                      "estimates": st.estimates})


class EventLog:
    """Numbered events in a ring of ``size`` (constant memory, thread-safe)."""

    def __init__(self, size: int = 256) -> None:
        self._ring: deque[tuple[int, dict[str, Any]]] = deque(maxlen=size)
        self._lock = threading.Lock()
        self.next_seq = 1

    def add(self, event: dict[str, Any]) -> int:
        """Append one event (plain data); returns its sequence number."""
        with self._lock:
            seq = self.next_seq
            self.next_seq += 1
            self._ring.append((seq, {"seq": seq, **event}))
            return seq

    def since(self, seq: int) -> tuple[list[dict[str, Any]], int]:
        """Events after ``seq`` and how many of those the ring no longer holds."""
        with self._lock:
            events = [e for s, e in self._ring if s > seq]
            oldest = self._ring[0][0] if self._ring else self.next_seq
        lost = max(0, oldest - seq - 1)
        return events, lost

    def last(self, n: int) -> list[dict[str, Any]]:
        with self._lock:
            return [e for _, e in list(self._ring)[-n:]]


class Board:
    """The latest snapshot and the event ring."""

    def __init__(self) -> None:
        self.snapshot = Snapshot(0.0, 0, "unconfigured", None, None, None)
        self.events = EventLog()

    def publish(self, snap: Snapshot) -> None:
        self.snapshot = snap


class EventSink:
    """Records an event in the ring, in the recording and in the log.

    ``throttle``: at most once a second per message (or per the key given), for
    conditions that repeat every cycle.
    """

    def __init__(self, board: Board, recorder: Any) -> None:
        self.board = board
        self.recorder = recorder
        self._last: dict[str, float] = {}

    def __call__(self, kind: str, message: str, *, throttle: bool | str = False,
                 **values: Any) -> None:
        now = time.monotonic()
        if throttle:
            key = throttle if isinstance(throttle, str) else message
            if now - self._last.get(key, -math.inf) < 1.0:
                return
            self._last[key] = now
        ev = {"t_s": now, "kind": kind, "message": message, **values}
        self.board.events.add(ev)
        self.recorder.put("event", ev, now)
        level = logging.WARNING if kind in ("fault", "warning") else logging.INFO
        log.log(level, "%s: %s", kind, message, extra={"event": ev})
