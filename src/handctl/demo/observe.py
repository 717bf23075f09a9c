"""What the demo watches while the user program runs: the daemon's events and the truth.

* :class:`EventWatcher`: a second API connection subscribed to the daemon's event
  stream (``subscribe {"topics": ["events"]}``), read on its own thread, so every
  supervisor transition, request, fault and lifecycle change is seen in order —
  ``status`` shows only the last ten. The user program waits on it
  (:meth:`EventWatcher.wait_for`).
* :class:`TruthSampler`: the simulator's ground truth (backdoor ``truth``) sampled
  at a fixed rate on its own thread and connection, for the plot and the
  planned-vs-achieved comparison. Ground truth is the simulator's; on real
  hardware there is none (the demo runs only against its own simulator).
* :func:`object_pose`: one shape for every hand's object pose in the truth
  (position in mm, a rotation angle in degrees).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from handctl.backdoor import SimulatorBackdoor
from handctl.daemon.client import ConnectionFailed, DaemonClient
from handctl.errors import HandctlError

Event = dict[str, Any]


class EventWatcher:
    """The daemon's event stream, collected on a background thread."""

    def __init__(self, socket: Path, rate_hz: float = 20.0) -> None:
        self.client = DaemonClient(socket, timeout_s=10.0)
        self.client.call("subscribe", {"topics": ["events"], "rate_hz": rate_hz})
        self.events: list[Event] = []
        self.lost = 0
        self.error = ""
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="demo-events", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.client.read_message(timeout_s=0.5)
            except TimeoutError:
                continue
            except (ConnectionFailed, OSError, ValueError) as exc:
                if not self._stop.is_set():
                    self.error = str(exc)
                break
            params = msg.get("params") or {}
            with self._cond:
                self.events.extend(params.get("events") or [])
                self.lost += int(params.get("events_lost") or 0)
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    @property
    def last_seq(self) -> int:
        """The number of the newest event seen (0 before any)."""
        with self._cond:
            return int(self.events[-1]["seq"]) if self.events else 0

    def snapshot(self) -> list[Event]:
        """Every event seen so far, oldest first."""
        with self._cond:
            return list(self.events)

    def wait_for(self, match: Callable[[Event], bool], *, after_seq: int,
                 timeout_s: float) -> Event | None:
        """The first event numbered above ``after_seq`` for which ``match`` is true,
        waiting up to ``timeout_s``; None on timeout (or when the stream broke)."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for ev in self.events:
                    if int(ev.get("seq", 0)) > after_seq and match(ev):
                        return ev
                remaining = deadline - time.monotonic()
                if remaining <= 0 or not self._thread.is_alive():
                    return None
                self._cond.wait(min(remaining, 0.2))

    def close(self) -> None:
        """Stop the thread and close the connection."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.client.close()


@dataclass
class TruthSample:
    """One backdoor ``truth`` reply, stamped with the demo's monotonic time (s)."""

    t_s: float
    truth: dict[str, Any]


@dataclass
class TruthSampler:
    """The simulator's truth every ``period_s`` on a background thread."""

    backdoor: str
    period_s: float = 0.05
    samples: list[TruthSample] = field(default_factory=list)
    error: str = ""

    def __post_init__(self) -> None:
        self._door = SimulatorBackdoor(self.backdoor, timeout_s=5.0)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="demo-truth", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_s = time.monotonic()
        while not self._stop.is_set():
            try:
                truth = self._door.call("truth")["truth"]
            except HandctlError as exc:
                self.error = str(exc)
                return
            with self._lock:
                self.samples.append(TruthSample(time.monotonic(), truth))
            next_s += self.period_s
            self._stop.wait(max(0.0, next_s - time.monotonic()))

    def latest(self, timeout_s: float = 2.0) -> dict[str, Any]:
        """A truth taken after this call (waits for the next sample)."""
        t0 = time.monotonic()
        deadline = t0 + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if self.samples and self.samples[-1].t_s > t0:
                    return self.samples[-1].truth
            if not self._thread.is_alive():
                break
            time.sleep(self.period_s / 2)
        raise HandctlError(f"no ground truth from the simulator's backdoor"
                           f"{': ' + self.error if self.error else ''}")

    def snapshot(self) -> list[TruthSample]:
        """Every sample so far."""
        with self._lock:
            return list(self.samples)

    def close(self) -> None:
        """Stop sampling and close the backdoor connection."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._door.close()


def _rotation_deg(rotation_vector: list[float] | None) -> float:
    if not rotation_vector:
        return math.nan
    return math.degrees(math.sqrt(sum(float(v) ** 2 for v in rotation_vector)))


def object_pose(hand: str, truth: dict[str, Any]) -> dict[str, Any]:
    """The object's pose in one shape: ``position_mm`` [x, y, z] (heidari: the
    planar centre [x, y]), ``angle_deg`` (ruth: yaw about the palm normal; srrs, tum:
    the rotation angle |rotation vector|; heidari: none, NaN), ``held`` (not dropped)."""
    obj = truth.get("object") or {}
    pos = obj.get("position_m") or obj.get("centre_m") or []
    pose: dict[str, Any] = {"position_mm": [1e3 * float(v) for v in pos]}
    if hand == "ruth":
        pose["angle_deg"] = math.degrees(float(obj.get("yaw_rad", math.nan)))
    else:
        pose["angle_deg"] = _rotation_deg(obj.get("rotation_vector_rad"))
    if hand == "srrs":
        pose["rotation_vector_deg"] = [math.degrees(float(v))
                                       for v in obj.get("rotation_vector_rad") or []]
    pose["dropped"] = bool(obj.get("dropped", False)) or obj.get("phase") == "dropped"
    return pose
