"""A fuzz of 10 000 random requests over the socket (8 clients at once): every reply is
well-formed JSON-RPC, every request with an id gets exactly one reply, nothing a
refused request carried ever reaches the bus, and no command leaves the limits.

The daemon runs in its own process (as in use; clients in this one), the simulator in
a third. What reached the bus is read from the recording (``/hand/command``: every
setpoint the daemon sent), and the servos' goal positions are read back through their
port once the daemon has stopped: the bus holds the last value the daemon sent.
"""

from __future__ import annotations

import json
import math
import random
import threading
import time
from typing import Any

import pytest
from daemon_rig import LOWER_RAD, UPPER_RAD

from handctl.daemon.client import DaemonClient
from handctl.daemon.methods import METHODS
from handctl.daemon.telemetry import messages

N_REQUESTS = int(__import__("os").environ.get("FUZZ_N", "10000"))
CLIENTS = 8
#: lifecycle changes and the emergency stop are tested on their own: a fuzz that
#: stops the hand would only exercise "not active" from then on
EXCLUDED = {"emergency_stop", "activate", "deactivate", "recover"}


def _value(rng: random.Random, depth: int = 0) -> Any:
    r = rng.random()
    if r < 0.25:
        return rng.uniform(-10, 10)
    if r < 0.35:
        return rng.choice([0, 1, -1, 2**31, -2**63, 1e300, -1e-300, 3.0])
    if r < 0.45:
        return rng.choice(["", "2.0", "j1", "\u00e9\u4e2d", "null", "NaN"])
    if r < 0.52:
        return rng.choice([True, False, None])
    if r < 0.7 and depth < 3:
        return [_value(rng, depth + 1) for _ in range(rng.randint(0, 3))]
    if depth < 3:
        return {rng.choice(["pose", "j1", "x", "", "topics"]): _value(rng, depth + 1)
                for _ in range(rng.randint(0, 3))}
    return rng.random()


def _pose(rng: random.Random) -> Any:
    joints = ["j1", "j2", "j3", "j4", "J1", "", "pose"]
    pose = {}
    for _ in range(rng.randint(0, 3)):
        name = rng.choice(joints[:3] * 4 + joints[3:])
        r = rng.random()
        if r < 0.55:
            pose[name] = rng.uniform(LOWER_RAD - 3, UPPER_RAD + 3)  # ~55 % outside
        elif r < 0.7:
            pose[name] = rng.uniform(LOWER_RAD, UPPER_RAD)
        else:
            pose[name] = _value(rng)
    return pose if rng.random() < 0.9 else _value(rng)


def fuzz_line(rng: random.Random, rid: int) -> tuple[bytes, bool]:
    """One request line and whether a reply with id ``rid`` must come back."""
    r = rng.random()
    if r < 0.06:
        return bytes(rng.randrange(256) for _ in range(rng.randint(1, 40))).replace(
            b"\n", b" "), False
    if r < 0.10:
        good = json.dumps({"jsonrpc": "2.0", "id": rid, "method": "move_to",
                           "params": {"pose": {"j1": 2.0}}})
        return good[:rng.randint(1, len(good) - 1)].encode(), False
    if r < 0.14:
        return json.dumps(_value(rng)).encode(), False
    obj: dict[str, Any] = {}
    if rng.random() < 0.93:
        obj["jsonrpc"] = "2.0"
    elif rng.random() < 0.5:
        obj["jsonrpc"] = _value(rng)
    methods = [m for m in METHODS if m not in EXCLUDED]
    method = rng.choice(methods + ["move_to"] * 6 + ["fly", "", "MOVE_TO", "status "])
    obj["method"] = method if rng.random() < 0.97 else _value(rng)
    if method == "move_to" and rng.random() < 0.9:
        obj["params"] = {"pose": _pose(rng)}
        if rng.random() < 0.1:
            obj["params"][rng.choice(["speed", "x", ""])] = _value(rng)
    elif rng.random() < 0.6:
        obj["params"] = _value(rng) if rng.random() < 0.3 else {
            k: _value(rng) for k in rng.sample(["pose", "sections", "topics", "rate_hz",
                                                "axis", "angle_deg", "reason", "x"],
                                               rng.randint(0, 2))}
    expects = rng.random() < 0.95
    if expects:
        obj["id"] = rid
    if rng.random() < 0.02:
        obj[rng.choice(["extra", "ID", "result"])] = 1
    try:
        return json.dumps(obj, allow_nan=False).encode(), expects
    except ValueError:
        return json.dumps({"jsonrpc": "2.0", "id": rid, "method": "status"}).encode(), True


def _well_formed(msg: Any) -> bool:
    if isinstance(msg, list):
        return bool(msg) and all(_well_formed(m) for m in msg)
    if not isinstance(msg, dict) or msg.get("jsonrpc") != "2.0":
        return False
    if "method" in msg:  # a subscription notification
        return msg["method"] == "notify" and "id" not in msg
    if ("result" in msg) == ("error" in msg) or "id" not in msg:
        return False
    if "error" in msg:
        e = msg["error"]
        return isinstance(e.get("code"), int) and isinstance(e.get("message"), str) \
            and "\n" not in e["message"]
    return True


@pytest.mark.slow
def test_fuzz_ten_thousand_requests(make_daemon_process) -> None:
    # The stale-feedback backstop is tested on its own; here a generous one keeps a
    # shared, loaded CI machine from faulting the hand mid-fuzz (-32000 from then on).
    # Likewise a 2 s device watchdog: a tripped Bus Watchdog makes the servos hold and
    # refuse goals silently (a SYNC_WRITE has no reply), which would show here as a
    # goal that is not the last one sent.
    rig = make_daemon_process(args=["--stale-fault", "5", "--device-watchdog", "2"])
    per_client = N_REQUESTS // CLIENTS
    results: list[dict[str, Any]] = []
    errors: list[BaseException] = []

    def client_run(k: int) -> None:
        rng = random.Random(1000 + k)
        c = DaemonClient(rig.socket, timeout_s=30.0)
        sent: dict[int, bytes] = {}
        expected: set[int] = set()
        got: dict[int, list[dict[str, Any]]] = {}
        malformed: list[Any] = []
        lines = []
        for i in range(per_client):
            rid = k * 1_000_000 + i
            line, expects = fuzz_line(rng, rid)
            lines.append(line)
            sent[rid] = line
            if expects:
                expected.add(rid)
        done = threading.Event()

        def reader() -> None:
            try:
                while not done.is_set():
                    try:
                        msg = c.read_message(timeout_s=30.0)
                    except TimeoutError:
                        return
                    items = msg if isinstance(msg, list) else [msg]
                    if not _well_formed(msg):
                        malformed.append(msg)
                    for m in items:
                        if isinstance(m, dict) and isinstance(m.get("id"), int):
                            got.setdefault(m["id"], []).append(m)
                    if expected <= set(got):
                        return
            except Exception as exc:  # reported below
                errors.append(exc)

        t = threading.Thread(target=reader)
        t.start()
        for line in lines:
            c.send_raw(line + b"\n")
        t.join(120)
        done.set()
        c.close()
        results.append({"expected": expected, "got": got, "malformed": malformed,
                        "sent": sent})

    t0 = time.monotonic()
    threads = [threading.Thread(target=client_run, args=(k,)) for k in range(CLIENTS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(300)
    elapsed = time.monotonic() - t0
    assert not errors, errors
    accepted: dict[str, set[float]] = {"j1": set(), "j2": set(), "j3": set()}
    n_sent = n_refused = n_accepted_moves = 0
    codes: dict[int, int] = {}
    for res in results:
        n_sent += len(res["sent"])
        assert not res["malformed"], res["malformed"][:3]
        missing = res["expected"] - set(res["got"])
        assert not missing, f"{len(missing)} requests with an id got no reply"
        for rid, replies in res["got"].items():
            assert len(replies) == 1, (rid, replies)
            reply = replies[0]
            if "error" in reply:
                n_refused += 1
                codes[reply["error"]["code"]] = codes.get(reply["error"]["code"], 0) + 1
                continue
            req = json.loads(res["sent"][rid])
            if req.get("method") == "move_to":
                n_accepted_moves += 1
                for joint, value in req["params"]["pose"].items():
                    accepted[joint].add(float(value))
        # notifications get no reply but are carried out when valid: their values may
        # reach the bus too (a refused request's never may)
        for line in res["sent"].values():
            try:
                req = json.loads(line)
            except ValueError:
                continue
            if isinstance(req, dict) and "id" not in req and req.get("method") == "move_to":
                pose = (req.get("params") or {}).get("pose") if isinstance(
                    req.get("params"), dict) else None
                if isinstance(pose, dict):
                    for joint, value in pose.items():
                        if joint in accepted and isinstance(value, float):
                            accepted[joint].add(value)
    assert n_sent == N_REQUESTS
    print(f"\nfuzz: {n_sent} requests in {elapsed:.1f} s ({n_sent / elapsed:.0f}/s), "
          f"{n_refused} refused by code {dict(sorted(codes.items()))}, "
          f"{n_accepted_moves} move_to accepted")
    st = rig.client().call("status", {"sections": ["lifecycle"]})
    assert st["lifecycle"]["state"] == "active" and st["lifecycle"]["loop_alive"], st
    assert n_accepted_moves > 0 and n_refused > N_REQUESTS / 2
    assert codes.get(-32603, 0) == 0, "internal errors (see the log)"

    path = rig.recording
    assert rig.stop() == 0
    with rig.bus_truth() as bus:
        final_goals = {i: bus.read(i, "Goal Position") for i in (1, 2, 3)}
        tripped = {i: bus.read(i, "Bus Watchdog") for i in (1, 2, 3)}
        table = bus.table(1)
    assert all(v >= 0 for v in tripped.values()), f"device watchdog tripped: {tripped}"
    sent_positions: dict[str, list[float]] = {"j1": [], "j2": [], "j3": []}
    for cmd in messages(path, "/hand/command"):
        for joint, sp in cmd["setpoints"].items():
            sent_positions[joint].append(sp["position"])
    assert any(sent_positions.values())
    for joint, values in sent_positions.items():
        for v in values:
            assert LOWER_RAD <= v <= UPPER_RAD
            assert any(math.isclose(v, a, rel_tol=0, abs_tol=1e-12) for a in accepted[joint]), \
                f"{joint}: {v} was sent but never accepted"
        if values:  # the bus holds what the daemon last sent
            servo = int(joint[1:])
            assert final_goals[servo] == table.to_raw("Goal Position", values[-1])
