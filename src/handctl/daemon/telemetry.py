"""Telemetry: decoded state, commands, supervisor transitions and raw bus traffic to
rotating MCAP files (and optionally a live Foxglove view on 127.0.0.1).

Written with **foxglove-sdk** rather than the ``mcap`` writer directly: one
``Channel.log`` call feeds both the MCAP file and the live WebSocket server;
its writer is native code (measured here: 2.4 µs per message against 19 µs
for the pure-Python ``mcap`` writer, both JSON-encoded beforehand), which
matters because every microsecond this thread holds the GIL is one the
control loop may wait; and ``MCAPWriter.flush()`` closes the open chunk and
flushes the file, which is what bounds what a crash loses. The ``mcap``
package is used to *read* recordings (:func:`read_recording`), including
ones cut short by ``kill -9``.

The loop never waits for this: :meth:`Telemetry.put` appends to a bounded
deque (the oldest records are dropped and counted if this thread falls
behind), and the raw traffic comes from a :class:`~handctl.transports.tap.RingTap`.
The thread drains both every ``drain_s``, flushes the file every ``flush_s``
(< 1 s: a ``kill -9`` loses at most that, and the reader gets everything
before the last flush), and starts a new file when the present one passes
``rotate_bytes`` or ``rotate_s``.

Channels (JSON messages with JSON Schemas; log time is wall-clock ns, every
message also carries the daemon's monotonic ``t_s``):

==========================  =====================================================
``/hand/state``             every cycle: joint arrays, freshness, faults, estimates,
                            lifecycle, lateness and stage durations
``/hand/command``           setpoints actually sent, and the device action
``/supervisor/events``      transitions with the guard values that caused them,
                            faults, warnings, accepted requests
``/supervisor/status``      the status line and severity, when they change
``/daemon/lifecycle``       lifecycle transitions with their reasons
``/daemon/loop``            loop statistics, once a second
``/bus/<bus>/raw``          raw traffic: direction, hex bytes, CAN id
==========================  =====================================================
"""

from __future__ import annotations

import logging
import re
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import foxglove
from foxglove import Channel, Context
from foxglove.mcap import MCAPWriter

from handctl.daemon.board import ENCODER, Snapshot, plain, setpoints
from handctl.transports import tap as tap_module
from handctl.transports.tap import RingTap
from protocols.endpoint import Endpoint, EndpointError

log = logging.getLogger(__name__)

_NUM = {"type": ["number", "null"]}
SCHEMAS: dict[str, dict[str, Any]] = {
    "/hand/state": {"type": "object", "title": "handctl.HandState", "properties": {
        "t_s": {"type": "number"}, "cycle": {"type": "integer"},
        "slot": {"type": "integer"}, "lifecycle": {"type": "string"}, "joints": {"type": "array",
                                                    "items": {"type": "string"}},
        "position": {"type": "array", "items": _NUM}, "velocity": {"type": "array",
                                                                 "items": _NUM},
        "effort": {"type": "array", "items": _NUM}, "fresh": {"type": "array",
                                                             "items": {"type": "boolean"}},
        "age_s": {"type": "array", "items": _NUM}, "faults": {"type": "array"},
        "estimates": {"type": "object"}, "lateness_s": {"type": "number"},
        "missed": {"type": "boolean"}, "skipped": {"type": "integer"},
        "stages_s": {"type": "object"}}},
    "/hand/command": {"type": "object", "title": "handctl.Command", "properties": {
        "t_s": {"type": "number"}, "cycle": {"type": "integer"},
        "setpoints": {"type": "object"}, "action": {"type": "string"}}},
    "/supervisor/events": {"type": "object", "title": "handctl.Event", "properties": {
        "t_s": {"type": "number"}, "kind": {"type": "string"},
        "message": {"type": "string"}, "from": {"type": "string"},
        "to": {"type": "string"}, "values": {"type": "object"}}},
    "/supervisor/status": {"type": "object", "title": "handctl.SupervisorStatus",
                           "properties": {"t_s": {"type": "number"},
                                          "status": {"type": "string"},
                                          "severity": {"type": "string"}}},
    "/daemon/lifecycle": {"type": "object", "title": "handctl.Transition", "properties": {
        "t_s": {"type": "number"}, "from": {"type": "string"}, "to": {"type": "string"},
        "event": {"type": "string"}, "reason": {"type": "string"}}},
    "/daemon/loop": {"type": "object", "title": "handctl.LoopStats"},
}
RAW_SCHEMA: dict[str, Any] = {"type": "object", "title": "handctl.RawTraffic", "properties": {
    "t_s": {"type": "number"}, "dir": {"type": "string", "enum": ["tx", "rx"]},
    "hex": {"type": "string"}, "frame_id": {"type": ["integer", "null"]}}}


@dataclass(frozen=True)
class TelemetrySettings:
    """Where and how to record. Sizes in bytes, times in seconds."""

    directory: Path | None
    flush_s: float = 0.5
    drain_s: float = 0.02
    rotate_bytes: int = 256 * 1024 * 1024
    rotate_s: float = 3600.0
    #: keep at most this many recordings of this hand in the directory (None: all)
    keep: int | None = None
    #: serve a live Foxglove WebSocket on 127.0.0.1:PORT (None: no)
    live_port: int | None = None
    queue_size: int = 8192

    def __post_init__(self) -> None:
        if not 0 < self.flush_s <= 1.0:
            raise ValueError(f"flush interval {self.flush_s} s must be in (0, 1]")


class Telemetry:
    """The recorder thread (see the module docstring)."""

    def __init__(self, hand: str, settings: TelemetrySettings, *,
                 ports: Mapping[str, str] | None = None,
                 stats: Callable[[], dict[str, Any]] | None = None,
                 metadata: Mapping[str, str] | None = None,
                 attachments: Mapping[str, bytes] | None = None) -> None:
        self.hand = re.sub(r"[^A-Za-z0-9_.-]", "_", hand)
        self.settings = settings
        self._stats = stats
        self._metadata = dict(metadata or {})
        self._attachments = dict(attachments or {})
        self._ports = {self._port_key(k): v for k, v in (ports or {}).items()}
        #: port name -> bus topic name, memoised (a port's name never changes, and
        #: parsing an endpoint per raw record cost more than encoding the record)
        self._topic_of_port: dict[str, str] = {}
        self._queue: deque[tuple[str, Any, float]] = deque(maxlen=settings.queue_size)
        self.queued = 0
        self._taken = 0
        self.tap = RingTap()
        self.ctx = Context()
        self._channels: dict[str, Channel] = {
            topic: Channel(topic, schema=schema, context=self.ctx)
            for topic, schema in SCHEMAS.items()}
        self._writer: MCAPWriter | None = None
        self.path: Path | None = None
        self._opened_s = 0.0
        self.files: list[Path] = []
        self._seq = 0
        self.messages = 0
        self.flushes = 0
        self.errors = 0
        self._server: Any = None
        self._last_status: tuple[str, str] | None = None
        self._last_loop_s = 0.0
        # wall-clock ns = monotonic ns + offset (log times Foxglove shows as real time)
        self._offset_ns = time.time_ns() - time.monotonic_ns()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- the loop's side ---------------------------------------------------------------------
    def put(self, topic: str, payload: Any, t_s: float) -> None:
        """Queue one record (never blocks; the oldest is dropped when full)."""
        self._queue.append((topic, payload, t_s))
        self.queued += 1

    @property
    def dropped(self) -> int:
        """Records the loop queued that were dropped before they were written."""
        return max(0, self.queued - self._taken - len(self._queue))

    # -- life ----------------------------------------------------------------------------------
    def start(self) -> None:
        """Open the first file, attach the tap, start the live server and the thread."""
        if self.settings.directory is not None:
            self.settings.directory.mkdir(parents=True, exist_ok=True)
            self._open()
        if self.settings.live_port is not None:
            self._server = foxglove.start_server(name=f"handctl {self.hand}", host="127.0.0.1",
                                                 port=self.settings.live_port, context=self.ctx)
        tap_module.attach(self.tap)
        self._thread = threading.Thread(target=self._run, name="telemetry", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Write what is queued, finish the file (summary and footer), stop."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        tap_module.detach(self.tap)
        self._drain()
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._server is not None:
            self._server.stop()
            self._server = None

    def _run(self) -> None:
        last_flush = time.monotonic()
        while not self._stop.wait(self.settings.drain_s):
            try:
                self._drain()
                now = time.monotonic()
                if self._writer is not None and now - last_flush >= self.settings.flush_s:
                    self._writer.flush()
                    self.flushes += 1
                    last_flush = now
                    self._maybe_rotate(now)
            except Exception:  # a recording problem must never take the daemon down
                self.errors += 1
                if self.errors <= 3:
                    log.exception("telemetry")

    # -- files ---------------------------------------------------------------------------------
    def _open(self) -> None:
        directory = self.settings.directory
        assert directory is not None
        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
        while True:
            path = directory / f"{self.hand}-{stamp}-{self._seq:03d}.mcap"
            self._seq += 1
            if not path.exists():
                break
        self._writer = foxglove.open_mcap(path, context=self.ctx)
        self.path = path
        self.files.append(path)
        self._opened_s = time.monotonic()
        if self._metadata:
            self._writer.write_metadata("handctl", self._metadata)
        now_ns = time.time_ns()
        for name, data in self._attachments.items():
            self._writer.attach(log_time=now_ns, create_time=now_ns, name=name,
                                media_type="application/toml", data=data)
        self._prune()
        log.info("recording to %s", path)

    def _maybe_rotate(self, now_s: float) -> None:
        if self.path is None or self._writer is None:
            return
        size = self.path.stat().st_size
        if size >= self.settings.rotate_bytes or now_s - self._opened_s >= self.settings.rotate_s:
            self._writer.close()
            self._open()

    def _prune(self) -> None:
        keep = self.settings.keep
        directory = self.settings.directory
        if keep is None or directory is None:
            return
        mine = sorted(directory.glob(f"{self.hand}-*.mcap"),
                      key=lambda p: (p.stat().st_mtime, p.name))
        for old in mine[:max(0, len(mine) - keep)]:
            if old != self.path:
                try:
                    old.unlink()
                except OSError as exc:
                    log.warning("cannot remove old recording %s: %s", old, exc)

    # -- encoding ------------------------------------------------------------------------------
    def _log(self, topic: str, payload: Any, t_s: float) -> None:
        ch = self._channels.get(topic)
        if ch is None:
            ch = self._channels[topic] = Channel(topic, schema=RAW_SCHEMA, context=self.ctx)
        ch.base.log(ENCODER.encode(payload), int(t_s * 1e9) + self._offset_ns)
        self.messages += 1

    def _drain(self) -> None:
        q = self._queue
        while True:
            try:
                topic, payload, t_s = q.popleft()
            except IndexError:
                break
            self._taken += 1
            if topic == "cycle":
                self._cycle(payload, t_s)
            elif topic == "event":
                self._log("/supervisor/events", payload, t_s)
            elif topic == "lifecycle":
                self._log("/daemon/lifecycle", payload, t_s)
        for rec in self.tap.drain():
            bus = self._topic_of_port.get(rec.port)
            if bus is None:
                bus = self._topic_of_port[rec.port] = (
                    self._ports.get(self._port_key(rec.port))
                    or re.sub(r"[^A-Za-z0-9_.-]", "_", rec.port))
            msg: dict[str, Any] = {"t_s": rec.t_s, "dir": rec.direction, "hex": rec.data.hex()}
            if rec.frame_id is not None:
                msg["frame_id"] = rec.frame_id
            self._log(f"/bus/{bus}/raw", msg, rec.t_s)
        now = time.monotonic()
        if self._stats is not None and now - self._last_loop_s >= 1.0:
            self._last_loop_s = now
            self._log("/daemon/loop", {"t_s": now, **self._stats()}, now)

    def _cycle(self, payload: tuple[Snapshot, dict[str, tuple[float, float]], float, bool, int],
               t_s: float) -> None:
        snap, times, lateness, missed, skipped = payload
        st = snap.state
        msg: dict[str, Any] = {"t_s": t_s, "cycle": snap.cycle, "slot": snap.slot,
                               "lifecycle": snap.lifecycle,
                               "lateness_s": lateness, "missed": missed, "skipped": skipped,
                               "stages_s": {k: b - a for k, (a, b) in times.items()}}
        if st is not None:
            s = st.sample
            msg.update(joints=s.joints, position=s.position, velocity=s.velocity,
                       effort=s.effort, fresh=snap.fresh, age_s=snap.age_s,
                       faults=[{"joint": f.joint, "kind": f.kind, "message": f.message}
                               for f in st.faults],
                       estimates=st.estimates, extra=s.extra)
        self._log("/hand/state", msg, t_s)
        if snap.sent or snap.action != "none":
            self._log("/hand/command", {"t_s": t_s, "cycle": snap.cycle,
                                        "setpoints": setpoints(snap.sent),
                                        "action": snap.action}, t_s)
        status = (snap.status_line, snap.severity)
        if status != self._last_status:
            self._last_status = status
            self._log("/supervisor/status", {"t_s": t_s, "status": status[0],
                                             "severity": status[1]}, t_s)

    @staticmethod
    def _port_key(port: str) -> str:
        try:
            return Endpoint.parse(port).address
        except EndpointError:
            return port

    def as_dict(self) -> dict[str, Any]:
        """For ``status``."""
        return plain({"file": str(self.path) if self.path else None,
                      "files": len(self.files), "messages": self.messages,
                      "flushes": self.flushes, "flush_s": self.settings.flush_s,
                      "dropped": self.dropped, "raw_dropped": self.tap.dropped,
                      "live": (f"ws://127.0.0.1:{self.settings.live_port}"
                               if self._server is not None else None),
                      "errors": self.errors})


@dataclass(frozen=True)
class Recorded:
    """One message read back from a recording."""

    topic: str
    log_time_ns: int
    data: bytes

    def json(self) -> Any:
        import msgspec

        return msgspec.json.decode(self.data)


def read_recording(path: str | Path) -> tuple[list[Recorded], bool]:
    """Every message of an MCAP file, in file order, and whether the file was complete.

    A file cut short (``kill -9``, power loss) has no summary and ends inside a
    chunk that was never closed; the records before it are read and returned,
    and ``complete`` is False.
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel as ChannelRecord
    from mcap.records import Footer, Message
    from mcap.stream_reader import StreamReader

    topics: dict[int, str] = {}
    out: list[Recorded] = []
    complete = False
    with open(path, "rb") as fh:
        reader = StreamReader(fh, emit_chunks=False)
        try:
            for rec in reader.records:
                if isinstance(rec, ChannelRecord):
                    topics[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    out.append(Recorded(topics.get(rec.channel_id, "?"), rec.log_time, rec.data))
                elif isinstance(rec, Footer):
                    complete = True
        except (McapError, EOFError, ValueError, OSError) as exc:
            log.debug("%s: stops after %d messages: %s", path, len(out), exc)
    return out, complete


def messages(path: str | Path, topic: str) -> Iterator[Any]:
    """The decoded JSON messages of one topic (see :func:`read_recording`)."""
    for rec in read_recording(path)[0]:
        if rec.topic == topic:
            yield rec.json()

