"""The zenoh bridge inside ``handctl daemon --zenoh CONFIG`` (docs/fleet.md).

It adds a transport, not an API. Every ``hands/<name>/rpc/<method>`` query goes
through the daemon's one :class:`~handctl.daemon.methods.Dispatcher` (method, parameter
names, types and ranges, lifecycle, then the supervisor's limit check on the loop
thread), its params parsed by the socket's own JSON-RPC parser, and a refusal comes
back with the socket's code, message and ``data.field``. Nothing here checks a value.

What runs where, so that the network never holds up the control loop:

* the loop only replaces ``Board.snapshot`` and appends to the event ring, as always;
* a **state thread** reads the latest snapshot ``state_hz`` times a second and puts it on
  ``hands/<name>/state`` when the loop has run a cycle since (congestion control *drop*,
  express: under congestion a sample is dropped, never queued or waited for);
* an **events thread** forwards the ring (reliable, congestion control *block*: an
  event is never dropped by the bridge; a blocked put blocks this thread only, and if
  it falls more than the ring behind, the loss is published as a ``lost`` event);
* queries arrive on zenoh's callback thread and go to a bounded queue served by
  ``workers`` threads (a full queue is answered at once with -32002, so a flood cannot
  pile up); ``emergency_stop`` is never queued: it runs on the callback thread at once
  (it only queues the buses' safe stops and returns);
* the liveliness token ``hands/<name>/alive`` lives as long as the session: a killed
  daemon's TCP connections close and the token is gone (docs/fleet.md has the times).
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
from dataclasses import dataclass
from typing import Any

from handctl.daemon.board import Board
from handctl.daemon.methods import METHODS, Dispatcher
from handctl.daemon.rpc import INTERNAL_ERROR, METHOD_NOT_FOUND, TIMEOUT, RpcError
from handctl.errors import HandctlError
from handctl.fleet import keys, messages

log = logging.getLogger(__name__)


class BridgeError(HandctlError):
    """The zenoh session could not be opened (a listen port in use, a bad TLS file)."""


def open_session(config: Any, what: str) -> Any:
    """``zenoh.open(config)``; zenoh's error as a one-line :class:`BridgeError` (its
    message up to the first source location, which says nothing to a user)."""
    import zenoh

    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        text = str(exc).split(" at /", 1)[0]
        raise BridgeError(f"{what}: cannot open the zenoh session: {text}") from None


@dataclass(frozen=True)
class BridgeSettings:
    """What ``--zenoh`` configures. ``state_hz``: state samples per second (at most
    the loop rate); ``name``: the key chunk ``hands/<name>`` (default: the hand's)."""

    name: str
    state_hz: float = 50.0
    workers: int = 2
    queue_size: int = 32
    events_poll_s: float = 0.02


class Bridge:
    """One daemon on zenoh. :meth:`start` opens the session, :meth:`close` ends it."""

    def __init__(self, dispatcher: Dispatcher, board: Board, config: Any,
                 settings: BridgeSettings) -> None:
        self.dispatcher = dispatcher
        self.board = board
        self.config = config
        self.settings = settings
        self.name = keys.check_name(settings.name)
        self._stop = threading.Event()
        self._queries: queue.Queue[Any] = queue.Queue(maxsize=settings.queue_size)
        self._threads: list[threading.Thread] = []
        self.session: Any = None
        self._entities: list[Any] = []
        self.counts = {"states": 0, "events": 0, "events_lost": 0, "queries": 0,
                       "refused_busy": 0, "errors": 0}

    # -- life -------------------------------------------------------------------------------
    def start(self) -> None:
        import zenoh

        self.session = open_session(self.config, f"zenoh bridge of {keys.prefix(self.name)}")
        s = self.session
        try:
            self._state_pub = s.declare_publisher(
                keys.state(self.name), encoding=messages.ENCODING,
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.DATA, express=True)
            self._events_pub = s.declare_publisher(
                keys.events(self.name), encoding=messages.ENCODING,
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.DATA_HIGH, reliability=zenoh.Reliability.RELIABLE)
            self._queryable = s.declare_queryable(keys.rpc_all(self.name), self._on_query)
            # last: a planner that sees the hand alive can call it at once
            self._token = s.liveliness().declare_token(keys.alive(self.name))
        except BaseException:
            s.close()
            raise
        self._entities = [self._token, self._queryable, self._events_pub, self._state_pub]
        for target, tname in ((self._state_loop, "zenoh-state"),
                              (self._events_loop, "zenoh-events"),
                              *[(self._worker, f"zenoh-rpc-{i}")
                                for i in range(self.settings.workers)]):
            t = threading.Thread(target=target, name=tname, daemon=True)
            t.start()
            self._threads.append(t)
        log.info("zenoh bridge up as %s (state %.4g Hz)", keys.prefix(self.name),
                 self.settings.state_hz)

    def close(self) -> None:
        """Token, queryable and publishers undeclared, session closed (idempotent)."""
        if self._stop.is_set():
            return
        self._stop.set()
        for _ in range(self.settings.workers):
            with contextlib.suppress(queue.Full):
                self._queries.put_nowait(None)
        for t in self._threads:
            t.join(timeout=3.0)
        for ent in self._entities:
            try:
                ent.undeclare()
            except Exception as exc:  # already gone with a closing session
                log.debug("undeclare: %s", exc)
        if self.session is not None:
            self.session.close()
        log.info("zenoh bridge closed")

    def as_dict(self) -> dict[str, Any]:
        return {"key": keys.prefix(self.name), "state_hz": self.settings.state_hz,
                **self.counts, "queued": self._queries.qsize()}

    # -- publishing ---------------------------------------------------------------------
    def _state_loop(self) -> None:
        period = 1.0 / self.settings.state_hz
        last_cycle = -1
        seq = 0
        due = time.monotonic()
        while not self._stop.is_set():
            snap = self.board.snapshot
            if snap.cycle != last_cycle and snap.state is not None:
                last_cycle = snap.cycle
                seq += 1
                try:
                    self._state_pub.put(messages.state_message(self.name, seq, snap))
                    self.counts["states"] += 1
                except Exception as exc:  # a closing session; never let it kill the thread
                    self.counts["errors"] += 1
                    log.warning("state publish failed: %s", exc)
            # absolute deadlines: the rate holds however long a put took; after a stall
            # resume at the next slot ahead (no burst of old states)
            due += period
            now = time.monotonic()
            if due < now:
                due = now + period
            self._stop.wait(due - now)

    def _events_loop(self) -> None:
        seq = self.board.events.next_seq - 1  # from now on: history is in `status`
        while not self._stop.wait(self.settings.events_poll_s):
            events, lost = self.board.events.since(seq)
            try:
                if lost:
                    self.counts["events_lost"] += lost
                    self._events_pub.put(messages.lost_message(self.name, lost))
                for ev in events:
                    self._events_pub.put(messages.event_message(self.name, ev))
                    self.counts["events"] += 1
                    seq = ev["seq"]
            except Exception as exc:
                self.counts["errors"] += 1
                log.warning("event publish failed: %s", exc)

    # -- queries ------------------------------------------------------------------------
    def _on_query(self, query: Any) -> None:
        """zenoh's callback thread: emergency stop at once, the rest to the workers."""
        method = str(query.key_expr).rsplit("/", 1)[-1]
        if method == "emergency_stop":
            self._answer(query, method)
            return
        try:
            self._queries.put_nowait((query, method))
        except queue.Full:
            self.counts["refused_busy"] += 1
            self._reply_error(query, RpcError(
                TIMEOUT, f"{method}: the zenoh bridge has {self.settings.queue_size} "
                "requests waiting; not served", {"method": method, "why": "bridge busy"}))

    def _worker(self) -> None:
        while True:
            item = self._queries.get()
            if item is None or self._stop.is_set():
                if item is not None:
                    self._reply_error(item[0], RpcError(TIMEOUT, "the daemon is shutting "
                                                                 "down"))
                return
            self._answer(*item)

    def _answer(self, query: Any, method: str) -> None:
        self.counts["queries"] += 1
        try:
            if any(c in method for c in "*$#?") or method not in METHODS:
                raise RpcError(METHOD_NOT_FOUND, f"method not found: {method!r}",
                               {"method": method, "methods": sorted(METHODS)})
            if METHODS[method].kind == "stream":
                raise RpcError(METHOD_NOT_FOUND, f"{method}: over zenoh, subscribe to "
                               f"{keys.state(self.name)} and {keys.events(self.name)}",
                               {"method": method, "methods": sorted(METHODS)})
            payload = query.payload.to_bytes() if query.payload is not None else None
            params = messages.request_params(method, payload)
            result = self.dispatcher.call(method, params, client="zenoh")
        except RpcError as err:
            self._reply_error(query, err)
            return
        except Exception as exc:  # a bug: answered, logged, the bridge carries on
            log.exception("zenoh %s failed", method)
            self._reply_error(query, RpcError(INTERNAL_ERROR, f"{method}: internal error: "
                                              f"{type(exc).__name__}: {exc}"))
            return
        try:
            with query:
                query.reply(keys.rpc(self.name, method), messages.result_payload(result),
                            encoding=messages.ENCODING)
        except Exception as exc:  # the querier gave up (timeout) or the session closed
            log.info("zenoh %s: reply not sent: %s", method, exc)

    def _reply_error(self, query: Any, err: RpcError) -> None:
        try:
            with query:
                query.reply_err(messages.error_payload(err), encoding=messages.ENCODING)
        except Exception as exc:
            log.info("zenoh error reply not sent: %s", exc)


@dataclass(frozen=True)
class ZenohSpec:
    """``handctl daemon --zenoh CONFIG [--zenoh-name NAME] [--zenoh-state-hz HZ]``, the
    config already loaded and checked (:func:`handctl.fleet.config.load`)."""

    path: str
    config: Any
    name: str | None = None
    state_hz: float | None = None

    @classmethod
    def load(cls, path: str, name: str | None = None,
             state_hz: float | None = None) -> ZenohSpec:
        from handctl.fleet import config as zconfig

        return cls(str(path), zconfig.load(path), name, state_hz)


#: state rate when none is given (the socket API's fastest subscription rate)
DEFAULT_STATE_HZ = 50.0


def start_bridge(spec: ZenohSpec, dispatcher: Dispatcher, board: Board, hand: str,
                 loop_rate_hz: float) -> Bridge:
    """The bridge of a daemon for ``hand``, started (ConfigError for a bad rate/name)."""
    from handctl.errors import ConfigError

    rate = spec.state_hz if spec.state_hz is not None else min(DEFAULT_STATE_HZ,
                                                               loop_rate_hz)
    if not 0.0 < rate <= loop_rate_hz:
        raise ConfigError("--zenoh-state-hz", "", f"{rate:g} Hz: must be > 0 and at most "
                          f"the loop rate ({loop_rate_hz:g} Hz)")
    try:
        name = keys.check_name(spec.name or hand)
    except ValueError as exc:
        raise ConfigError("--zenoh-name", "", str(exc)) from None
    bridge = Bridge(dispatcher, board, spec.config, BridgeSettings(name=name,
                                                                   state_hz=rate))
    bridge.start()
    return bridge
