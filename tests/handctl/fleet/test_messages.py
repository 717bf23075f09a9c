"""An rpc query's payload is parsed by the socket's own JSON-RPC parser: the same params,
the same refusals (code, field) as the same params in a socket request line."""

from __future__ import annotations

import json
import time
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from handctl.daemon.board import Snapshot
from handctl.daemon.rpc import RpcError, parse
from handctl.fleet import messages


def socket_params(method: str, payload: bytes) -> dict[str, Any] | RpcError:
    """What the Unix-socket API makes of the same params inside a request line."""
    line = b'{"jsonrpc": "2.0", "id": 7, "method": "' + method.encode() + b'", "params": ' \
        + payload + b"}"
    item = parse(line)[0][0]
    return item[1] if isinstance(item, tuple) else item.params


def zenoh_params(method: str, payload: bytes) -> dict[str, Any] | RpcError:
    try:
        return messages.request_params(method, payload)
    except RpcError as err:
        return err


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=False,
                                                                       allow_infinity=False)
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                max_size=4),
    max_leaves=12)


@given(st.dictionaries(st.text(max_size=8), json_values, max_size=5))
def test_any_params_object_is_parsed_as_the_socket_parses_it(params: dict[str, Any]) -> None:
    payload = json.dumps(params).encode()
    z, s = zenoh_params("move_to", payload), socket_params("move_to", payload)
    if isinstance(s, RpcError):  # e.g. an integer beyond 64 bits
        assert isinstance(z, RpcError) and (z.code, z.data) == (s.code, s.data)
    else:
        assert z == s == params


@pytest.mark.parametrize(("payload", "code"), [
    (b'{"pose": [NaN, 0, 0]}', -32700),        # not JSON: NaN
    (b'{"pose": [Infinity, 0, 0]}', -32700),
    (b'{"x": 1e400}', -32700),                 # outside double range
    (b'{"x": 123456789012345678901234567890}', -32700),  # beyond 64 bits
    (b'[1, 2]', -32602),                       # params must be an object
    (b'"text"', -32602),
    (b'{"pose": [1, 2, 3]}, "id": 5', -32700),  # nothing spliced after the object
    (b'{', -32700),
])
def test_bad_payloads_are_refused_with_the_socket_code(payload: bytes, code: int) -> None:
    z = zenoh_params("move_to", payload)
    assert isinstance(z, RpcError) and z.code == code
    s = socket_params("move_to", payload)
    if code == -32602:
        assert isinstance(s, RpcError) and (s.code, s.data) == (z.code, z.data)


def test_an_empty_payload_is_no_params() -> None:
    assert messages.request_params("status", None) == {}
    assert messages.request_params("status", b"  ") == {}


def test_a_state_message_carries_the_loop_sample_time_on_both_clocks() -> None:
    t_sample = time.monotonic() - 0.25
    snap = Snapshot(t_sample, 41, "active", None, None, None, status_line="ok line")
    msg = messages.decode(messages.state_message("ruth1", 3, snap))
    assert msg["hand"] == "ruth1" and msg["seq"] == 3 and msg["cycle"] == 41
    assert msg["t_sample_s"] == t_sample and msg["t_pub_s"] - t_sample >= 0.25
    assert abs((time.time() - msg["t_sample_wall_s"]) - 0.25) < 0.05
    assert msg["lifecycle"] == "active" and msg["status"] == "ok line"


def test_replies_are_the_result_or_the_json_rpc_error_object() -> None:
    assert messages.decode(messages.result_payload({"a": float("nan")})) == {
        "result": {"a": None}}
    err = RpcError.invalid_params("grasp", "grasp_current_a", "outside 0..10 A")
    assert messages.decode(messages.error_payload(err)) == err.as_dict()
