"""sd_notify against a Unix datagram socket standing in for systemd's; the watchdog is
fed only while the loop says it is healthy, at most every half interval."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest

from handctl.daemon.sdnotify import Notifier


@pytest.fixture
def systemd(tmp_path: Path):
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = tmp_path / "notify.sock"
    sock.bind(str(path))
    sock.settimeout(0.5)
    yield path, sock
    sock.close()


def received(sock: socket.socket) -> list[str]:
    out = []
    sock.settimeout(0.05)
    while True:
        try:
            out.append(sock.recv(4096).decode())
        except TimeoutError:
            return out


def test_without_notify_socket_everything_is_a_no_op() -> None:
    n = Notifier(env={})
    assert not n.enabled and not n.ready("x")
    n.loop_tick(0.0, True, "ok")  # no watchdog: nothing happens
    assert n.pings == 0


def test_ready_status_stopping(systemd) -> None:
    path, sock = systemd
    n = Notifier(env={"NOTIFY_SOCKET": str(path)})
    assert n.ready("ruth: inactive")
    n.status("active\nsecond line")
    n.stopping("bye")
    assert received(sock) == ["READY=1\nSTATUS=ruth: inactive", "STATUS=active second line",
                              "STOPPING=1\nSTATUS=bye"]


def test_watchdog_fed_from_healthy_ticks_every_half_interval(systemd) -> None:
    path, sock = systemd
    n = Notifier(env={"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "2000000",
                      "WATCHDOG_PID": str(os.getpid())})
    assert n.watchdog_s == 2.0
    n.loop_tick(0.0, True, "ok")  # before READY=1: not fed yet
    assert received(sock) == []
    n.is_ready = True
    # 200 Hz ticks for 5 s of loop time: pings at 0, 1, 2, 3, 4 s
    for k in range(1000):
        n.loop_tick(k * 0.005, True, "ok")
    assert received(sock) == ["WATCHDOG=1"] * 5


def test_watchdog_starves_while_unhealthy(systemd) -> None:
    path, sock = systemd
    n = Notifier(env={"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "1000000"})
    n.is_ready = True
    n.loop_tick(0.0, True, "ok")
    for k in range(1, 400):  # 2 s of ticks, all unhealthy: systemd would restart us
        n.loop_tick(k * 0.005, False, "bus dxl stuck in reading for 1.2 s")
    assert received(sock) == ["WATCHDOG=1"]
    assert n.as_dict()["not_fed_because"] == "bus dxl stuck in reading for 1.2 s"
    n.loop_tick(2.0, True, "ok")
    assert received(sock) == ["WATCHDOG=1"]


def test_watchdog_for_another_pid_is_ignored(systemd) -> None:
    path, _ = systemd
    n = Notifier(env={"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "1000000",
                      "WATCHDOG_PID": str(os.getpid() + 1)})
    assert n.watchdog_s is None


def test_abstract_namespace_socket() -> None:
    name = f"handctl-test-{os.getpid()}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    try:
        n = Notifier(env={"NOTIFY_SOCKET": "@" + name})
        assert n.ready("up")
        sock.settimeout(1.0)
        assert sock.recv(100) == b"READY=1\nSTATUS=up"
    finally:
        sock.close()


def test_a_missing_socket_is_counted_not_raised(tmp_path: Path) -> None:
    n = Notifier(env={"NOTIFY_SOCKET": str(tmp_path / "gone.sock")})
    assert not n.ready("x")
    assert n.errors == 1
