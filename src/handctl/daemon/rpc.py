"""JSON-RPC 2.0 envelopes, sans I/O: bytes in, requests or error replies out.

The transport (:mod:`handctl.daemon.server`, one JSON text per line on a Unix
socket) hands each line to :func:`parse`; what the method *means* and whether
its parameters are acceptable is :mod:`handctl.daemon.methods`'s job, shared
with every other transport. Strict JSON only (``NaN``, ``Infinity``, numbers
out of double range and integers beyond 64 bits are a parse error, never a
non-finite value that reaches a limit check), named parameters only.

Error codes: the JSON-RPC 2.0 ones, plus the daemon's in the server range:

=========  ===================================================================
-32700     parse error (not JSON)
-32600     invalid request (not a JSON-RPC 2.0 request object; ``data.field``)
-32601     method not found (``data.methods`` lists the known ones)
-32602     invalid params: the bad one in ``data.field``, why in ``data.why``
           (malformed *and* out-of-limit requests: nothing moved)
-32603     internal error (a bug; logged with its traceback)
-32000     not allowed in the daemon's present lifecycle state (``data.state``)
-32001     a device or operation failed (``data.problems``)
-32002     the control loop did not answer in time
=========  ===================================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import msgspec

PARSE_ERROR = -32700
INVALID_REQUEST = -32600
METHOD_NOT_FOUND = -32601
INVALID_PARAMS = -32602
INTERNAL_ERROR = -32603
NOT_ALLOWED = -32000
DEVICE_ERROR = -32001
TIMEOUT = -32002

#: a longer request line is refused (no hand request needs more)
MAX_REQUEST_BYTES = 65536
#: a batch with more requests is refused whole
MAX_BATCH = 32

_decoder = msgspec.json.Decoder()


class RpcError(Exception):
    """A JSON-RPC error: ``code``, one-line ``message`` and structured ``data``."""

    def __init__(self, code: int, message: str, data: dict[str, Any] | None = None) -> None:
        self.code = code
        self.message = message
        self.data = data or {}
        super().__init__(message)

    @classmethod
    def invalid_params(cls, method: str, field: str | None, why: str) -> RpcError:
        where = f"{method}.{field}" if field else method
        return cls(INVALID_PARAMS, f"invalid params: {where}: {why}",
                   {"method": method, "field": field, "why": why})

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"code": self.code, "message": self.message}
        if self.data:
            out["data"] = self.data
        return out


@dataclass(frozen=True)
class Request:
    """One well-formed request. ``notification``: no id, so no reply is sent."""

    id: Any
    method: str
    params: dict[str, Any]
    notification: bool = False


def _bad(field: str, why: str) -> RpcError:
    return RpcError(INVALID_REQUEST, f"invalid request: {field}: {why}",
                    {"field": field, "why": why})


def parse(data: bytes) -> tuple[list[Request | tuple[Any, RpcError]], bool]:
    """Decode one request text; returns its items and whether it was a batch.

    Each item is a :class:`Request` or ``(id, RpcError)`` for an entry that is
    not a valid request (``id`` is None when it could not be read).
    """
    if len(data) > MAX_REQUEST_BYTES:
        return [(None, RpcError(INVALID_REQUEST, f"request longer than {MAX_REQUEST_BYTES} "
                                                 "bytes", {"field": None}))], False
    try:
        obj = _decoder.decode(data)
    except (msgspec.DecodeError, msgspec.ValidationError, RecursionError) as exc:
        return [(None, RpcError(PARSE_ERROR, f"parse error: {exc}"))], False
    if not _ints_in_range(obj):
        return [(None, RpcError(PARSE_ERROR, "parse error: an integer beyond 64 bits"))], False
    if isinstance(obj, list):
        if not obj:
            return [(None, _bad("batch", "empty batch"))], False
        if len(obj) > MAX_BATCH:
            return [(None, _bad("batch", f"more than {MAX_BATCH} requests"))], False
        return [_request(o) for o in obj], True
    return [_request(obj)], False


def _ints_in_range(obj: Any) -> bool:
    """No integer beyond 64 bits (it could not become a float for a limit check)."""
    stack = [obj]
    while stack:
        o = stack.pop()
        if isinstance(o, int) and not isinstance(o, bool):
            if not -2**63 <= o < 2**64:
                return False
        elif isinstance(o, dict):
            stack.extend(o.values())
        elif isinstance(o, list):
            stack.extend(o)
    return True


def _request(obj: Any) -> Request | tuple[Any, RpcError]:
    if not isinstance(obj, dict):
        return None, _bad("request", f"expected an object, got {type(obj).__name__}")
    has_id = "id" in obj
    rid = obj.get("id")
    if has_id and not (rid is None or isinstance(rid, str) or
                       (isinstance(rid, int | float) and not isinstance(rid, bool))):
        return None, _bad("id", "must be a string, a number or null")
    if obj.get("jsonrpc") != "2.0":
        return rid, _bad("jsonrpc", 'must be "2.0"')
    method = obj.get("method")
    if not isinstance(method, str) or not method:
        return rid, _bad("method", "must be a non-empty string")
    unknown = sorted(set(obj) - {"jsonrpc", "method", "params", "id"})
    if unknown:
        return rid, _bad(unknown[0], "not a JSON-RPC 2.0 member")
    params = obj.get("params", {})
    if params is None:
        params = {}
    if not isinstance(params, dict):
        return rid, RpcError.invalid_params(method, None, "params must be an object "
                                                          "(named parameters)")
    return Request(rid, method, params, notification=not has_id)


def result_reply(rid: Any, result: Any) -> dict[str, Any]:
    """The reply object for a result."""
    return {"jsonrpc": "2.0", "id": rid, "result": result}


def error_reply(rid: Any, err: RpcError) -> dict[str, Any]:
    """The reply object for an error."""
    return {"jsonrpc": "2.0", "id": rid, "error": err.as_dict()}


def notification(method: str, params: dict[str, Any]) -> dict[str, Any]:
    """A server-to-client notification (``subscribe`` deltas)."""
    return {"jsonrpc": "2.0", "method": method, "params": params}
