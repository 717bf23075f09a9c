"""A client of hand daemons on zenoh, for planners (and ``handctl ctl --zenoh``).

::

    from handctl.fleet.client import FleetClient

    with FleetClient("configs/zenoh/planner.json5") as fleet:
        fleet.on_alive(lambda hand, alive: print(hand, "up" if alive else "GONE"))
        fleet.on_state(lambda hand, msg: print(hand, msg["lifecycle"], msg["cycle"]))
        ruth = fleet.hand("ruth")
        ruth.call("grasp")
        ruth.call("move_to", pose=[40, 120, 10])   # refused? ApiError with .code, .field

A refusal is :class:`handctl.daemon.client.ApiError` with the daemon's code, message and
``data`` — the same object the Unix-socket client raises — since both come from the
daemon's one validation. No reply at all (no such hand on the network, its daemon gone)
is :class:`~handctl.daemon.client.ConnectionFailed`.
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from handctl.daemon.client import ApiError, ConnectionFailed
from handctl.fleet import config as zconfig
from handctl.fleet import keys, messages

StateCallback = Callable[[str, dict[str, Any]], None]
AliveCallback = Callable[[str, bool], None]


class FleetClient:
    """One zenoh session to any number of hands (each ``hands/<name>``)."""

    def __init__(self, config: str | Path | Any, *, timeout_s: float = 5.0) -> None:
        import zenoh

        self._zenoh = zenoh
        if isinstance(config, str | Path):
            config = zconfig.load(config)
        else:
            zconfig.check(config, "zenoh config")
        self.timeout_s = timeout_s
        from handctl.fleet.bridge import open_session

        self.session = open_session(config, "zenoh client")
        self._subscribers: list[Any] = []
        self._lock = threading.Lock()

    # -- requests ---------------------------------------------------------------------------
    def call(self, hand: str, method: str, params: dict[str, Any] | None = None, *,
             timeout_s: float | None = None) -> Any:
        """The result of ``method`` on ``hand``; ApiError when the daemon refused it.

        Params are encoded as :class:`~handctl.daemon.client.DaemonClient` encodes them
        (``json.dumps``: a NaN goes out as ``NaN`` and the daemon's strict parser refuses
        it, -32700), so a request is refused over zenoh exactly as over the socket."""
        z = self._zenoh
        timeout = self.timeout_s if timeout_s is None else timeout_s
        urgent = method == "emergency_stop"
        t0 = time.monotonic()
        replies = self.session.get(
            keys.rpc(hand, method), payload=json.dumps(params or {}).encode(),
            encoding=messages.ENCODING, timeout=timeout,
            priority=z.Priority.REAL_TIME if urgent else z.Priority.INTERACTIVE_HIGH,
            congestion_control=z.CongestionControl.BLOCK, express=urgent)
        for reply in replies:
            if reply.ok is not None:
                body = messages.decode(reply.ok.payload.to_bytes())
                return body.get("result") if isinstance(body, dict) else body
            err = reply.err
            assert err is not None
            try:
                body = messages.decode(err.payload.to_bytes())
            except Exception:
                body = None
            if isinstance(body, dict) and "code" in body:
                raise ApiError(method, body)
            # an error from zenoh itself (e.g. the query timed out), not from a daemon
            raise ConnectionFailed(f"{keys.rpc(hand, method)}: "
                                   f"{err.payload.to_string()}")
        waited = time.monotonic() - t0
        why = (f"no reply within {timeout:g} s" if waited >= 0.9 * timeout
               else "nothing on the network serves it")
        raise ConnectionFailed(f"{keys.rpc(hand, method)}: {why} (is its daemon running "
                               "with --zenoh, and reachable through this config's connect "
                               "endpoints?)")

    def hand(self, name: str) -> HandHandle:
        return HandHandle(self, keys.check_name(name))

    def alive(self, timeout_s: float = 1.0) -> set[str]:
        """The hands whose liveliness token is on the network now."""
        out = set()
        for reply in self.session.liveliness().get(keys.ALL_ALIVE, timeout=timeout_s):
            if reply.ok is not None:
                out.add(keys.hand_of(str(reply.ok.key_expr)))
        return out

    def wait_for(self, hands: set[str] | list[str], timeout_s: float = 10.0) -> set[str]:
        """Wait until every hand in ``hands`` is alive on the network (the session
        connects in the background); returns the ones alive. ConnectionFailed naming the
        missing ones after ``timeout_s``."""
        want = set(hands)
        deadline = time.monotonic() + timeout_s
        while True:
            up = self.alive(timeout_s=0.5)
            if want <= up:
                return up
            if time.monotonic() > deadline:
                raise ConnectionFailed(f"not on the network after {timeout_s:g} s: "
                                       f"{', '.join(sorted(want - up))}")
            time.sleep(0.05)

    # -- streams ----------------------------------------------------------------------------
    def on_state(self, callback: StateCallback, hand: str = "*") -> None:
        """``callback(hand, message)`` for every state sample (zenoh's thread: be quick)."""
        key = keys.ALL_STATES if hand == "*" else keys.state(hand)
        self._keep(self.session.declare_subscriber(key, self._json(callback)))

    def on_events(self, callback: StateCallback, hand: str = "*") -> None:
        key = keys.ALL_EVENTS if hand == "*" else keys.events(hand)
        self._keep(self.session.declare_subscriber(key, self._json(callback)))

    def on_alive(self, callback: AliveCallback, hand: str = "*") -> None:
        """``callback(hand, True)`` for every hand up now and each that appears,
        ``callback(hand, False)`` when one disappears (daemon stopped, killed or cut off)."""
        z = self._zenoh
        key = keys.ALL_ALIVE if hand == "*" else keys.alive(hand)

        def on_sample(sample: Any) -> None:
            callback(keys.hand_of(str(sample.key_expr)), sample.kind == z.SampleKind.PUT)

        self._keep(self.session.liveliness().declare_subscriber(key, on_sample, history=True))

    @staticmethod
    def _json(callback: StateCallback) -> Callable[[Any], None]:
        def on_sample(sample: Any) -> None:
            callback(keys.hand_of(str(sample.key_expr)),
                     messages.decode(sample.payload.to_bytes()))
        return on_sample

    def _keep(self, sub: Any) -> None:
        with self._lock:
            self._subscribers.append(sub)

    def close(self) -> None:
        with self._lock:
            subs, self._subscribers = self._subscribers, []
        for sub in subs:
            with contextlib.suppress(Exception):
                sub.undeclare()
        self.session.close()

    def __enter__(self) -> FleetClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class HandHandle:
    """One hand of a :class:`FleetClient`: ``call(method, **params)``."""

    def __init__(self, client: FleetClient, name: str) -> None:
        self.client = client
        self.name = name

    def call(self, method: str, *, timeout_s: float | None = None, **params: Any) -> Any:
        return self.client.call(self.name, method, params, timeout_s=timeout_s)


__all__ = ["ApiError", "ConnectionFailed", "FleetClient", "HandHandle"]
