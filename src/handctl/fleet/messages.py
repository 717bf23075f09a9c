"""What the bridge puts on the zenoh network, encoded and decoded in one place.

Everything is JSON (UTF-8, zenoh encoding ``application/json``), NaN as ``null`` — the
same conversion as the daemon's socket API and recordings (``handctl.daemon.board``).

``hands/<name>/state``::

    {"hand": "ruth1", "seq": 812,           # the bridge's publication count (gaps: dropped)
     "cycle": 40211,                        # the loop's cycle counter
     "t_sample_s": 12345.678,               # CLOCK_MONOTONIC of the cycle's read (the loop's)
     "t_sample_wall_s": 1.79e9,             # the same instant on the wall clock (UTC epoch)
     "t_pub_s": 12345.681,                  # CLOCK_MONOTONIC when the bridge published it
     "lifecycle": "active", "severity": "ok", "status": "ruth: Holding ...",
     "state": {... as `status` section "state": t_s, feedback, joints, faults, estimates},
     "sent": {"tendon": {"position": 1.2}}, "action": "none"}

Monotonic times compare across processes on one machine only; between machines use
``t_sample_wall_s`` with synchronised clocks (PTP/NTP), and say how well they agree.

``hands/<name>/events``: one event per sample, as the daemon's event ring holds it
(``seq``, ``t_s``, ``kind``, ``message`` and values) plus ``"hand"``; when the bridge
fell behind the ring: ``{"hand":..., "kind": "lost", "count": n}``.

``hands/<name>/rpc/<method>``: the query payload is the method's params object (empty
payload: ``{}``), parsed exactly as the socket parses a request's ``params``. A reply is
``{"result": ...}`` (``Query.reply``) or the JSON-RPC error object ``{"code", "message",
"data"}`` (``Query.reply_err``) — the same code, message and ``data.field`` as the socket.
"""

from __future__ import annotations

import json
import time
from typing import Any

import msgspec

from handctl.daemon.board import ENCODER, Snapshot, setpoints
from handctl.daemon.rpc import RpcError, parse

ENCODING = "application/json"


def state_message(hand: str, seq: int, snap: Snapshot) -> bytes:
    """The ``state`` sample for one snapshot of the loop."""
    now_m = time.monotonic()
    now_w = time.time()
    msg = {"hand": hand, "seq": seq, "cycle": snap.cycle, "t_sample_s": snap.t_s,
           "t_sample_wall_s": now_w - (now_m - snap.t_s), "t_pub_s": now_m,
           "lifecycle": snap.lifecycle, "severity": snap.severity,
           "status": snap.status_line, "state": snap.state_dict(),
           "sent": setpoints(snap.sent), "action": snap.action}
    return ENCODER.encode(msg)


def event_message(hand: str, event: dict[str, Any]) -> bytes:
    return ENCODER.encode({"hand": hand, **event})


def lost_message(hand: str, count: int) -> bytes:
    return ENCODER.encode({"hand": hand, "kind": "lost", "count": count})


def request_params(method: str, payload: bytes | None) -> dict[str, Any]:
    """The params of an rpc query, parsed by the socket API's own parser
    (:func:`handctl.daemon.rpc.parse`: strict JSON, no NaN/Infinity, integers within 64
    bits, size bound, params must be an object); RpcError as the socket would answer."""
    if not payload or not payload.strip():
        return {}
    try:
        msgspec.json.decode(payload)  # one JSON value, nothing spliced after it
    except (msgspec.DecodeError, RecursionError):
        pass  # parse() below reports it with the socket's own message
    else:
        envelope = (b'{"jsonrpc":"2.0","id":0,"method":' + json.dumps(method).encode()
                    + b',"params":' + payload + b"}")
        items, _ = parse(envelope)
        item = items[0]
        if isinstance(item, tuple):
            raise item[1]
        return item.params
    items, _ = parse(payload)  # not JSON: the socket's parse error
    item = items[0]
    if isinstance(item, tuple):
        raise item[1]
    raise RpcError.invalid_params(method, None, "params must be an object (named "
                                                "parameters)")  # pragma: no cover


def result_payload(result: Any) -> bytes:
    return ENCODER.encode({"result": result})


def error_payload(err: RpcError) -> bytes:
    return ENCODER.encode(err.as_dict())


def decode(payload: bytes) -> Any:
    return msgspec.json.decode(payload)



def encode(obj: Any) -> bytes:
    """``obj`` as JSON bytes (the daemon's encoder: numpy arrays, NaN -> null)."""
    return ENCODER.encode(obj)
