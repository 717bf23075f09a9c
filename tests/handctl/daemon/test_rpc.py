"""JSON-RPC 2.0 envelopes: every malformed input becomes an error naming the field."""

from __future__ import annotations

import json

from hypothesis import given, settings
from hypothesis import strategies as st

from handctl.daemon import rpc
from handctl.daemon.rpc import Request, RpcError, parse


def one(data: bytes) -> Request | tuple[object, RpcError]:
    items, batch = parse(data)
    assert not batch and len(items) == 1
    return items[0]


def err(data: bytes) -> RpcError:
    item = one(data)
    assert isinstance(item, tuple), item
    return item[1]


def test_a_good_request() -> None:
    req = one(b'{"jsonrpc":"2.0","id":7,"method":"move_to","params":{"pose":{"a":1}}}')
    assert req == Request(7, "move_to", {"pose": {"a": 1}})


def test_notification_has_no_id_and_params_default_to_empty() -> None:
    req = one(b'{"jsonrpc":"2.0","method":"status"}')
    assert isinstance(req, Request) and req.notification and req.params == {}


def test_parse_errors() -> None:
    for bad in (b"{", b"not json", b'{"a":1} trailing', b"NaN", b"\xff\xfe", b"[" * 5000):
        assert err(bad).code == rpc.PARSE_ERROR, bad[:10]


def test_non_finite_and_huge_numbers_are_parse_errors_not_values() -> None:
    for bad in (b'{"jsonrpc":"2.0","id":1,"method":"move_to","params":{"x":NaN}}',
                b'{"jsonrpc":"2.0","id":1,"method":"move_to","params":{"x":Infinity}}',
                b'{"jsonrpc":"2.0","id":1,"method":"move_to","params":{"x":1e999}}',
                b'{"jsonrpc":"2.0","id":1,"method":"m","params":{"x":123456789012345678901}}'):
        assert err(bad).code == rpc.PARSE_ERROR


def test_invalid_requests_name_the_field() -> None:
    cases = {
        b'{"id":1,"method":"status"}': "jsonrpc",
        b'{"jsonrpc":"1.0","id":1,"method":"status"}': "jsonrpc",
        b'{"jsonrpc":"2.0","id":1}': "method",
        b'{"jsonrpc":"2.0","id":1,"method":""}': "method",
        b'{"jsonrpc":"2.0","id":1,"method":5}': "method",
        b'{"jsonrpc":"2.0","id":[1],"method":"status"}': "id",
        b'{"jsonrpc":"2.0","id":true,"method":"status"}': "id",
        b'{"jsonrpc":"2.0","id":1,"method":"status","extra":1}': "extra",
        b'"just a string"': "request",
        b"[]": "batch",
    }
    for data, field in cases.items():
        e = err(data)
        assert e.code == rpc.INVALID_REQUEST, data
        assert e.data["field"] == field, data


def test_positional_params_refused_by_name() -> None:
    e = err(b'{"jsonrpc":"2.0","id":1,"method":"move_to","params":[1,2]}')
    assert e.code == rpc.INVALID_PARAMS and "named parameters" in e.message
    item = one(b'{"jsonrpc":"2.0","id":1,"method":"move_to","params":[1,2]}')
    assert isinstance(item, tuple) and item[0] == 1  # the id survives for the reply


def test_batches() -> None:
    items, batch = parse(b'[{"jsonrpc":"2.0","id":1,"method":"a"}, 5]')
    assert batch and isinstance(items[0], Request) and isinstance(items[1], tuple)
    big = json.dumps([{"jsonrpc": "2.0", "id": i, "method": "a"} for i in range(40)])
    items, batch = parse(big.encode())
    assert len(items) == 1 and isinstance(items[0], tuple)
    assert items[0][1].data["field"] == "batch"


def test_oversized_request_refused() -> None:
    e = err(b'{"jsonrpc":"2.0","id":1,"method":"a","params":{"x":"' + b"a" * 70000 + b'"}}')
    assert e.code == rpc.INVALID_REQUEST and "longer than" in e.message


def test_replies_are_jsonrpc() -> None:
    e = RpcError.invalid_params("move_to", "pose.tendon", "outside 0..1")
    reply = rpc.error_reply(3, e)
    assert reply == {"jsonrpc": "2.0", "id": 3, "error": {
        "code": -32602, "message": "invalid params: move_to.pose.tendon: outside 0..1",
        "data": {"method": "move_to", "field": "pose.tendon", "why": "outside 0..1"}}}
    assert rpc.result_reply(1, {"ok": 1}) == {"jsonrpc": "2.0", "id": 1, "result": {"ok": 1}}


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=300))
def test_parse_never_raises_on_arbitrary_bytes(data: bytes) -> None:
    items, _ = parse(data)
    assert items
    for item in items:
        assert isinstance(item, Request) or isinstance(item[1], RpcError)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                max_size=4), max_leaves=12)


@settings(max_examples=400, deadline=None)
@given(st.dictionaries(st.sampled_from(["jsonrpc", "id", "method", "params", "x"]),
                       json_values, max_size=5))
def test_parse_never_raises_on_arbitrary_objects(obj: dict[str, object]) -> None:
    try:
        data = json.dumps(obj).encode()
    except (ValueError, OverflowError):
        return
    items, _ = parse(data)
    for item in items:
        if isinstance(item, Request):
            assert item.method and isinstance(item.params, dict)
