"""Start hand daemons with a zenoh bridge as child processes (fleet simulation, HIL tests).

:class:`DaemonProcess` runs ``handctl daemon --profile ... --zenoh CONFIG`` (``python -m
handctl.cli daemon``) and waits for its ``READY {json}`` line, as
:class:`handctl.simlaunch.SimulatorProcess` does for a simulator; :func:`hand_config`
writes a daemon's zenoh config (loopback port of its own) and :func:`planner_config`
the planner's, which names every daemon it connects to. The demo's own launcher
(``handctl.demo.session``) does the same for a single hand; this one adds the bridge
options and the ports.
"""

from __future__ import annotations

import collections
import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from handctl.errors import HandctlError

#: lease of the generated configs, as the shipped ones (configs/zenoh/*.json5)
LEASE_MS = 3000
#: how a planner retries a hand it lost (first after 0.25 s, then at most every 2 s)
RETRY = {"period_init_ms": 250, "period_max_ms": 2000, "period_increase_factor": 2}


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _config(listen: list[str], connect: list[str]) -> dict[str, Any]:
    return {"mode": "peer", "listen": {"endpoints": listen},
            "connect": {"endpoints": connect, "retry": RETRY},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "transport": {"link": {"tx": {"lease": LEASE_MS, "keep_alive": 4}}},
            "adminspace": {"enabled": False}}


def hand_config(path: Path, port: int) -> Path:
    """A daemon's zenoh config: listens on ``tcp/127.0.0.1:port`` only."""
    path.write_text(json.dumps(_config([f"tcp/127.0.0.1:{port}"], []), indent=2))
    return path


def planner_config(path: Path, ports: Sequence[int]) -> Path:
    """A planner's zenoh config: listens nowhere, connects to each daemon's port."""
    path.write_text(json.dumps(_config([], [f"tcp/127.0.0.1:{p}" for p in ports]),
                               indent=2))
    return path


class LaunchError(HandctlError):
    """A child process did not come up."""


class DaemonProcess:
    """``handctl daemon ARGS`` in the background; :attr:`ready` is its READY object."""

    def __init__(self, args: Sequence[str], *, ready_timeout_s: float = 60.0) -> None:
        self.args = list(args)
        self.ready_timeout_s = ready_timeout_s
        self.ready: dict[str, Any] = {}
        self.proc: subprocess.Popen[str] | None = None
        self.stderr_tail: collections.deque[str] = collections.deque(maxlen=50)
        self._drainer: threading.Thread | None = None

    @classmethod
    def for_hand(cls, profile: str | Path, endpoints: dict[str, Any], sock: Path, *,
                 zenoh: Path | None, name: str, state_hz: float | None = None,
                 rate_hz: float | None = None, activate: bool = True,
                 extra: Sequence[str] = ()) -> DaemonProcess:
        args = ["--profile", str(profile), "--endpoints", json.dumps(endpoints),
                "--socket", str(sock), "--no-record", "--log-format", "json",
                "--log-level", "warning"]
        if zenoh is not None:  # None: the same daemon without the bridge (comparisons)
            args += ["--zenoh", str(zenoh), "--zenoh-name", name]
        if activate:
            args.append("--activate")
        if state_hz is not None and zenoh is not None:
            args += ["--zenoh-state-hz", f"{state_hz:g}"]
        if rate_hz is not None:
            args += ["--rate", f"{rate_hz:g}"]
        return cls([*args, *extra])

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    def start(self) -> dict[str, Any]:
        cmd = [sys.executable, "-m", "handctl.cli", "daemon", *self.args]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, env=env)
        assert self.proc.stdout is not None and self.proc.stderr is not None
        self._drainer = threading.Thread(target=self._drain, args=(self.proc.stderr,),
                                         daemon=True, name="daemon-stderr")
        self._drainer.start()
        deadline = time.monotonic() + self.ready_timeout_s
        line = ""
        while time.monotonic() < deadline and self.proc.poll() is None:
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.2)
            if ready:
                line = self.proc.stdout.readline()
                break
        if not line.startswith("READY "):
            self.stop()
            tail = "\n".join(self.stderr_tail)
            raise LaunchError(f"handctl daemon did not come up: {line.strip() or 'no READY'}"
                              f"\n{tail}")
        self.ready = json.loads(line[len("READY "):])
        return self.ready

    def _drain(self, stream: IO[str]) -> None:
        for line in stream:
            self.stderr_tail.append(line.rstrip("\n"))

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def signal(self, signum: int) -> None:
        if self.running:
            assert self.proc is not None
            self.proc.send_signal(signum)

    def stop(self, timeout_s: float = 15.0) -> int | None:
        """SIGTERM (safe state, buses closed), SIGKILL if it does not end in time."""
        proc = self.proc
        if proc is None:
            return None
        if proc.poll() is None:
            proc.send_signal(signal.SIGCONT)  # a test may have frozen it
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5.0)
        if self._drainer is not None:
            self._drainer.join(timeout=1.0)
        if proc.stdout is not None:
            proc.stdout.close()
        return proc.returncode

    def __enter__(self) -> DaemonProcess:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def loaded_profile(src: str | Path, dst: Path, host_latency_ms: float) -> Path:
    """A copy of profile ``src`` at ``dst`` whose Dynamixel buses allow the host
    ``host_latency_ms`` (the shipped 2 ms is an FTDI adapter's; N simulators on two
    shared cores answer later than that). Only that key changes (tomlkit)."""
    from handctl.fileio import edit_toml

    dst.write_text(Path(src).read_text())

    def change(doc: Any) -> None:
        for bus in doc.get("bus", {}).values():
            if bus.get("kind") == "dynamixel":
                bus["host_latency_ms"] = host_latency_ms

    edit_toml(dst, change)
    return dst


def activate(call: Any, tries: int = 3) -> int:
    """``activate`` a hand through ``call(method)`` (a socket or zenoh client's call),
    trying again after ``recover`` when a loaded machine's simulator answered an
    activation transaction too late (the daemon refuses and restores the safe state).
    Returns the attempts used; the last error if none succeeded."""
    from handctl.daemon.client import ApiError

    for attempt in range(1, tries + 1):
        try:
            state = call("status", {"sections": ["lifecycle"]})["lifecycle"]["state"]
            if state == "active":
                return attempt
            if state == "fault":
                call("recover", {})
            call("activate", {})
            return attempt
        except ApiError:
            if attempt == tries:
                raise
            time.sleep(0.2)
    return tries
