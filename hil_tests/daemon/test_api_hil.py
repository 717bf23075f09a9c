"""The API refuses malformed and out-of-limit requests with an error naming the field,
and nothing moves (the simulator's goal positions are unchanged)."""

from __future__ import annotations

import json
import time

import pytest


def reply(c, raw: bytes) -> dict:
    c.send_raw(raw + b"\n")
    return c.read_message()


@pytest.mark.backdoor("dynamixel")
def test_refusals_name_the_field_and_move_nothing(rig) -> None:
    c = rig.client()
    time.sleep(0.05)
    before = rig.goals()
    cases = [
        # (raw request, expected code, expected data.field or None)
        (b'{"jsonrpc":"2.0","id":1,"method":"move_to","params":{"pose":{"j1":2.0}}',
         -32700, None),
        (b'{"jsonrpc":"2.0","id":2,"method":"fly","params":{}}', -32601, None),
        (b'{"jsonrpc":"2.0","id":3,"method":"move_to","params":[2.0]}', -32602, None),
        (b'{"jsonrpc":"2.0","id":4,"method":"move_to","params":{"pose":{"j1":2.0},'
         b'"speed":9}}', -32602, "speed"),
        (b'{"jsonrpc":"2.0","id":5,"method":"move_to","params":{"pose":{"j1":9.0}}}',
         -32602, "pose.j1"),
        (b'{"jsonrpc":"2.0","id":6,"method":"move_to","params":{"pose":{"j1":2.0,"j2":-0.2}}}',
         -32602, "pose.j2"),
        (b'{"jsonrpc":"2.0","id":7,"method":"move_to","params":{"pose":{"j9":2.0}}}',
         -32602, "pose.j9"),
        (b'{"jsonrpc":"2.0","id":8,"method":"move_to","params":{"pose":{"j1":"2"}}}',
         -32602, "pose.j1"),
        (b'{"jsonrpc":"2.0","id":9,"method":"move_to","params":{"pose":{"j1":NaN}}}',
         -32700, None),
        (b'{"jsonrpc":"2.0","id":10,"method":"move_to","params":{"pose":{"j1":1e999}}}',
         -32700, None),
        (b'{"jsonrpc":"2.0","id":11,"method":"move_to"}', -32602, "pose"),
        (b'{"jsonrpc":"2.0","id":12,"method":"subscribe","params":{"rate_hz":1e6}}',
         -32602, "rate_hz"),
        (b'{"jsonrpc":"2.0","id":13,"method":"status","params":{"sections":["x"]}}',
         -32602, "sections"),
        (b'{"id":14,"method":"status"}', -32600, "jsonrpc"),
        (b'{"jsonrpc":"2.0","id":15,"method":"grasp"}', -32602, None),
    ]
    for raw, code, field in cases:
        r = reply(c, raw)
        assert "error" in r, raw
        assert r["error"]["code"] == code, (raw, r)
        if field is not None:
            assert r["error"]["data"]["field"] == field, (raw, r)
        if code == -32602 and field:
            assert field in r["error"]["message"]  # the one line names it too
    time.sleep(0.1)  # several cycles: had anything been accepted it would be on the bus
    assert rig.goals() == before
    # the refusals do not break the connection: a good request still works
    assert c.call("move_to", {"pose": {"j1": 2.0}})["target"] == {"j1": 2.0}


@pytest.mark.backdoor("dynamixel")
def test_a_refused_batch_entry_does_not_stop_the_good_one(rig) -> None:
    c = rig.client()
    batch = [{"jsonrpc": "2.0", "id": 1, "method": "move_to", "params": {"pose": {"j1": 9.0}}},
             {"jsonrpc": "2.0", "id": 2, "method": "move_to", "params": {"pose": {"j2": 3.0}}},
             {"jsonrpc": "2.0", "method": "status"}]  # a notification: no reply
    c.send_raw(json.dumps(batch).encode() + b"\n")
    replies = c.read_message()
    assert isinstance(replies, list) and [r["id"] for r in replies] == [1, 2]
    assert replies[0]["error"]["data"]["field"] == "pose.j1"
    assert replies[1]["result"]["target"] == {"j2": 3.0}
    table = rig.daemon.loop.plant.hand.groups["dxl"].bus.table(2)
    deadline = time.monotonic() + 5
    while rig.goals()[2] != table.to_raw("Goal Position", 3.0):
        assert time.monotonic() < deadline
        time.sleep(0.01)


def test_oversized_line_is_refused_and_the_connection_survives(rig) -> None:
    c = rig.client()
    c.send_raw(b'{"jsonrpc":"2.0","id":1,"method":"status","params":{"x":"' + b"a" * 200000)
    c.send_raw(b'"}}\n')
    r = c.read_message()
    assert r["error"]["code"] == -32600 and "longer than" in r["error"]["message"]
    assert c.call("status", {"sections": ["lifecycle"]})["lifecycle"]["state"] == "active"


def test_socket_is_owner_only(rig) -> None:
    import os
    import stat

    mode = stat.S_IMODE(os.stat(rig.socket).st_mode)
    assert mode == 0o600


def test_second_daemon_on_the_same_socket_is_refused(rig, make_daemon) -> None:
    from handctl.daemon.server import ApiServer, SocketInUse

    with pytest.raises(SocketInUse, match="already listens"):
        ApiServer(rig.socket, rig.daemon.dispatcher).start()


def test_ctl_command_exit_statuses(rig, capsys) -> None:
    from handctl.commands.ctl import main

    sock = str(rig.socket)
    assert main(["status", "sections=[\"lifecycle\"]", "--socket", sock, "--compact"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["lifecycle"]["state"] == "active"
    assert main(["move_to", '{"pose": {"j1": 9}}', "--socket", sock]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("handctl ctl: invalid params: move_to.pose.j1:") and "\n" not in err
    assert main(["fly", "--socket", sock]) == 2
    with pytest.raises(SystemExit) as info:
        main(["move_to", "{not json", "--socket", sock])
    assert info.value.code == 2
    assert main(["status", "--socket", sock + ".missing"]) == 1
    assert "cannot connect" in capsys.readouterr().err
    assert main(["emergency_stop", "--socket", sock]) == 0
    assert main(["move_to", '{"pose": {"j1": 2}}', "--socket", sock]) == 1  # fault: not allowed
    assert "fault" in capsys.readouterr().err


def test_ctl_subscribe_prints_initial_values_then_deltas(rig, capsys) -> None:
    from handctl.commands.ctl import main

    assert main(["subscribe", '{"topics": ["state", "events"], "rate_hz": 20}', "--count", "3",
                 "--compact", "--socket", str(rig.socket)]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(lines) == 4
    initial = lines[0]
    assert initial["topics"] == ["state", "events"] and initial["rate_hz"] == 20
    assert set(initial["initial"]["state"]["joints"]) == {"j1", "j2", "j3"}
    seqs = [n["params"]["seq"] for n in lines[1:]]
    assert all(n["method"] == "notify" for n in lines[1:]) and seqs == sorted(seqs)
    # deltas only: a notification carries what changed, not the whole state again
    assert all("hand" not in n["params"].get("changes", {}) for n in lines[1:])
