"""Telemetry to MCAP: channels and messages read back, rotation, and a recorder killed
with SIGKILL leaves a file readable up to its last flush."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

from handctl.actuator import Fault, Sample, Setpoint
from handctl.daemon.board import Snapshot
from handctl.daemon.telemetry import Telemetry, TelemetrySettings, messages, read_recording
from handctl.hands.base import HandState
from handctl.transports import tap


def _snap(k: int, t: float) -> Snapshot:
    joints = ("a", "b")
    s = Sample(t, joints, np.array([0.1 * k, np.nan]), np.zeros(2), np.zeros(2),
               np.array([t, np.nan]), (Fault("b", "timeout", "servo 2: no reply"),))
    return Snapshot(t, k, "active", HandState(t, s, True, {"pose_mm": [1.0, 2.0]}),
                    np.array([True, False]), np.array([0.001, np.inf]),
                    sent={"a": Setpoint(position=0.5)}, status_line="holding")


def test_records_state_commands_events_and_raw_traffic(tmp_path: Path) -> None:
    tel = Telemetry("ruth", TelemetrySettings(tmp_path, flush_s=0.1),
                    ports={"serial:/dev/pts/99?baud=1000000": "dxl"},
                    stats=lambda: {"cycles": 1})
    tel.start()
    try:
        for k in range(20):
            tel.put("cycle", (_snap(k, 1.0 + k * 0.005), {"read": (0.0, 0.001)}, 1e-4,
                              False, 0), 1.0 + k * 0.005)
        tel.put("event", {"t_s": 2.0, "kind": "transition", "message": "closing -> holding",
                          "from": "closing", "to": "holding",
                          "values": {"current_a": 0.71, "threshold_a": 0.6}}, 2.0)
        assert tap.sink is tel.tap
        tap.sink.record("/dev/pts/99", "tx", b"\xff\xff\xfd\x00")
    finally:
        tel.close()
    assert tap.sink is None
    path = tel.path
    assert path is not None and path.parent == tmp_path
    _recs, complete = read_recording(path)
    assert complete
    states = list(messages(path, "/hand/state"))
    assert len(states) == 20
    assert states[3]["position"] == [0.30000000000000004, None]  # NaN recorded as null
    assert states[3]["fresh"] == [True, False] and states[3]["age_s"][1] is None
    assert states[3]["faults"][0]["message"] == "servo 2: no reply"
    cmds = list(messages(path, "/hand/command"))
    assert cmds[0]["setpoints"] == {"a": {"position": 0.5}}
    (ev,) = messages(path, "/supervisor/events")
    assert ev["values"] == {"current_a": 0.71, "threshold_a": 0.6}
    (raw,) = messages(path, "/bus/dxl/raw")
    assert raw["dir"] == "tx" and raw["hex"] == "fffffd00"
    assert [m["status"] for m in messages(path, "/supervisor/status")] == ["holding"]
    assert next(iter(messages(path, "/daemon/loop")))["cycles"] == 1
    assert tel.dropped == 0


def test_full_queue_drops_oldest_and_counts(tmp_path: Path) -> None:
    tel = Telemetry("ruth", TelemetrySettings(None, queue_size=10))
    for k in range(25):  # not started: nothing drains
        tel.put("event", {"k": k}, float(k))
    assert tel.dropped == 15


def test_rotation_by_size(tmp_path: Path) -> None:
    tel = Telemetry("srrs", TelemetrySettings(tmp_path, flush_s=0.05, rotate_bytes=4096,
                                              keep=2))
    tel.start()
    try:
        for k in range(3000):
            tel.put("event", {"t_s": k, "kind": "info", "message": "x" * 50}, float(k))
            if k % 100 == 0:
                time.sleep(0.03)
    finally:
        tel.close()
    assert len(tel.files) >= 3
    left = sorted(tmp_path.glob("srrs-*.mcap"))
    assert len(left) == 2  # keep=2
    for p in left:
        assert read_recording(p)[1]


WRITER = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from handctl.daemon.telemetry import Telemetry, TelemetrySettings
    tel = Telemetry("ruth", TelemetrySettings(Path(sys.argv[1]), flush_s=0.2))
    tel.start()
    k = 0
    t0 = time.monotonic()
    while True:
        tel.put("event", {"t_s": time.monotonic(), "kind": "info", "k": k}, time.monotonic())
        if k == 0 or tel.flushes != last:
            last = tel.flushes
            print(k, tel.flushes, flush=True)
        k += 1
        time.sleep(0.002)
""")


def test_sigkill_leaves_everything_before_the_last_flush(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(tmp_path)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    lines = []
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        lines.append(proc.stdout.readline().split())
        if int(lines[-1][1]) >= 5:  # five flushes done
            break
    t_kill = time.monotonic()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    (path,) = tmp_path.glob("ruth-*.mcap")
    recs, complete = read_recording(path)
    assert not complete  # no footer: it was killed
    got = [r.json()["k"] for r in recs if r.topic == "/supervisor/events"]
    assert got == list(range(len(got)))  # in order, no holes
    # everything queued before the 5th flush began is in the file ...
    assert len(got) >= int(lines[-2][0])
    # ... and at most one flush interval (0.2 s) plus the drain lag is missing
    last_t = max(r.json()["t_s"] for r in recs if r.topic == "/supervisor/events")
    assert t_kill - last_t < 0.2 + 0.2


def test_live_view_is_served_on_loopback(tmp_path: Path) -> None:
    import base64
    import socket

    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    tel = Telemetry("ruth", TelemetrySettings(None, live_port=port))
    tel.start()
    try:
        assert tel.as_dict()["live"] == f"ws://127.0.0.1:{port}"
        s = socket.create_connection(("127.0.0.1", port), timeout=5)
        key = base64.b64encode(os.urandom(16)).decode()
        s.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                   f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                   "Sec-WebSocket-Version: 13\r\n"
                   "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
        head = s.recv(4096).decode(errors="replace")
        s.close()
        assert head.startswith("HTTP/1.1 101"), head
        assert "foxglove.sdk.v1" in head
    finally:
        tel.close()
    # only loopback: the same port on another local address is not served
    addrs = {a[4][0] for a in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)}
    for addr in addrs - {"127.0.0.1"}:
        with socket.socket() as other:
            other.settimeout(1)
            assert other.connect_ex((addr, port)) != 0
