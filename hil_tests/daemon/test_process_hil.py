"""The daemon as a process: SIGTERM -> safe state -> clean exit; kill -9 leaves a
recording readable up to the last flush and the device watchdog stops the servos;
a bus unplugged mid-run is reported, the daemon stays up in fault answering
``status``, and ``recover`` brings it back without a restart."""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import signal
import time
from pathlib import Path

import pytest
from daemon_rig import wait_for

from handctl.daemon.client import ApiError
from handctl.daemon.telemetry import messages, read_recording
from handctl.simlaunch import SimulatorProcess


def test_sigterm_safe_state_clean_exit(make_daemon_process) -> None:
    d = make_daemon_process()
    c = d.client()
    c.call("move_to", {"pose": {"j1": 2.5}})
    wait_for(lambda: c.call("status", {"sections": ["supervisor"]})["supervisor"]["status"]
             == "holding", what="move done")
    assert d.stop(signal.SIGTERM) == 0
    assert not d.socket.exists()
    _recs, complete = read_recording(d.recording)
    assert complete  # summary and footer written on the way out
    lifecycle = [m for m in messages(d.recording, "/daemon/lifecycle")]
    assert lifecycle[-1]["to"] == "finalized" and "SIGTERM" in lifecycle[-1]["reason"]
    with d.bus_truth() as bus:
        assert [bus.read(i, "Torque Enable") for i in (1, 2, 3)] == [0, 0, 0]  # torque_off
    logs = [json.loads(line) for line in d.stderr().splitlines() if line.startswith("{")]
    assert any(e.get("event", {}).get("to") == "finalized" for e in logs)
    assert all({"ts", "level", "logger", "msg"} <= set(e) for e in logs)


def test_kill9_recording_readable_and_device_watchdog_stops_the_servos(
        make_daemon_process) -> None:
    d = make_daemon_process()
    c = d.client()
    c.call("move_to", {"pose": {"j1": 4.5, "j2": 1.5}})
    time.sleep(1.5)
    st = c.call("status", {"sections": ["telemetry"]})["telemetry"]
    assert st["flushes"] >= 2 and st["flush_s"] == 0.5
    t_kill = time.monotonic()
    d.stop(signal.SIGKILL)
    recs, complete = read_recording(d.recording)
    assert not complete
    states = [r.json() for r in recs if r.topic == "/hand/state"]
    assert len(states) > 100
    # both are CLOCK_MONOTONIC of this machine: at most the flush interval (0.5 s) and
    # the recorder's drain lag were lost
    assert t_kill - states[-1]["t_s"] < 1.0
    assert [s["cycle"] for s in states[-50:]] == sorted(s["cycle"] for s in states[-50:])
    raw = [r.json() for r in recs if r.topic == "/bus/dynamixel/raw"]
    assert {m["dir"] for m in raw} == {"tx", "rx"}
    assert raw[0]["hex"].startswith("fffffd00")  # Protocol 2.0 header on the wire
    assert [r for r in recs if r.topic == "/hand/command"]
    # The host is dead: the servos' Bus Watchdog (armed at 0.25 s) has stopped them.
    time.sleep(0.5)
    with d.bus_truth() as bus:
        assert [bus.read(i, "Bus Watchdog") for i in (1, 2, 3)] == [-1, -1, -1]


@pytest.mark.backdoor("dynamixel")
def test_bus_unplugged_fault_status_then_recover_without_restart(make_daemon_process,
                                                                 tmp_path: Path) -> None:
    # The daemon opens a stable name, as /dev/serial/by-id/... on a real machine.
    link = tmp_path / "ttyDXL"
    first = SimulatorProcess(["dynamixel", "--ids", "1-3", "--baud", "1000000"])
    first.start()
    try:
        link.symlink_to(first.endpoints["dynamixel"].removeprefix("serial:").split("?")[0])
        d = make_daemon_process(args=["--endpoints", json.dumps({"dynamixel": str(link)})])
        c = d.client()
        c.call("move_to", {"pose": {"j1": 2.0}})
        first.stop()  # the bus is gone
        st = wait_for(lambda: (s := c.call("status"))["lifecycle"]["state"] == "fault" and s,
                      what="fault")
        assert "bus lost" in st["lifecycle"]["reason"] and "dxl" in st["lifecycle"]["reason"]
        assert st["buses"]["dxl"]["dead"]
        assert any(e["kind"] == "fault" for e in st["events"])
        assert d.proc.poll() is None  # still up ...
        for _ in range(5):  # ... and answering
            assert c.call("status", {"sections": ["lifecycle"]})["lifecycle"]["loop_alive"]
            time.sleep(0.05)
        with pytest.raises(ApiError) as info:
            c.call("move_to", {"pose": {"j1": 3.0}})
        assert info.value.code == -32000
        # still unplugged: recover fails with the reason, the daemon stays in fault
        with pytest.raises(ApiError) as info:
            c.call("recover")
        assert c.call("status", {"sections": ["lifecycle"]})["lifecycle"]["state"] == "fault"
    finally:
        first.stop()
    second = SimulatorProcess(["dynamixel", "--ids", "1-3", "--baud", "1000000"])
    second.start()
    try:
        link.unlink()
        link.symlink_to(second.endpoints["dynamixel"].removeprefix("serial:").split("?")[0])
        assert d.proc.poll() is None, d.stderr()[-3000:]
        out = c.call("recover")
        assert out["state"] == "inactive" and "reopened" in out["done"][0]
        assert c.call("activate")["state"] == "active"
        try:
            c.call("move_to", {"pose": {"j2": 3.0}})
        except ApiError:
            raise AssertionError(c.call("status", {"sections": ["lifecycle", "events"]})) from None
        wait_for(lambda: c.call("status", {"sections": ["supervisor"]})["supervisor"]
                 ["status"] == "holding", what="move after recovery")
        assert d.stop() == 0
    finally:
        second.stop()


@pytest.mark.backdoor("dynamixel")  # freezes the simulator
def test_systemd_ready_and_watchdog_fed_only_while_healthy(make_daemon_process,
                                                           tmp_path: Path) -> None:
    import socket

    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = tmp_path / "notify.sock"
    notify.bind(str(path))
    got: list[tuple[float, str]] = []

    def drain(timeout_s: float) -> None:
        notify.settimeout(0.02)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            with contextlib.suppress(TimeoutError):
                got.append((time.monotonic(), notify.recv(4096).decode()))

    try:
        # WatchdogSec=1s: fed every 0.5 s while healthy; a stale-feedback backstop of
        # 1.5 s makes the unhealthy stretch below unmistakable on a loaded machine
        d = make_daemon_process(env={"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "1000000"},
                                args=["--stale-fault", "1.5"])
        drain(2.0)
        texts = [t for _, t in got]
        assert texts[0].startswith("READY=1\nSTATUS=") and "active" in texts[0]
        pings = [t for t, text in got if text == "WATCHDOG=1"]
        assert len(pings) >= 2, texts
        # Freeze the servos' bus (the simulator stops answering): the feedback goes
        # stale, so the loop stops feeding the watchdog (systemd would restart a daemon
        # left like this) until the backstop has put the hand in fault, a state the
        # daemon reports and holds, and it feeds the watchdog again.
        assert d.sim is not None
        os.kill(d.sim.pid, signal.SIGSTOP)
        t_freeze = time.monotonic()
        got.clear()
        try:
            drain(3.5)
        finally:
            os.kill(d.sim.pid, signal.SIGCONT)
        pings = [t - t_freeze for t, text in got if text == "WATCHDOG=1"]
        assert pings, "fed again once in fault"
        gaps = [b - a for a, b in itertools.pairwise([0.0, *pings])]
        assert max(gaps) >= 1.2, pings  # starved while active on stale feedback
        c = d.client()
        st = c.call("status", {"sections": ["lifecycle", "systemd"]})
        assert st["lifecycle"]["state"] == "fault" and "stale" in st["lifecycle"]["reason"]
        assert st["systemd"]["watchdog_s"] == pytest.approx(1.0)
        assert d.stop() == 0
        drain(0.3)
        assert any(text.startswith("STOPPING=1") for _, text in got)
    finally:
        notify.close()


def test_a_missing_port_is_one_line_exit_1(tmp_path: Path) -> None:
    import subprocess

    from daemon_rig import profile_file, rig_daemon_cmd

    out = subprocess.run(rig_daemon_cmd("--profile", str(profile_file(tmp_path)), "--endpoints",
                                        '{"dynamixel": "/dev/nonexistent-ttyUSB9"}',
                                        "--socket", str(tmp_path / "s.sock"), "--no-record"),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1, out
    assert out.stderr.strip() == ("rig daemon: cannot open serial port '/dev/nonexistent-ttyUSB9'"
                                  ": no such device (is it plugged in, is the simulator "
                                  "running?)")
    assert out.stdout == "" and not (tmp_path / "s.sock").exists()

