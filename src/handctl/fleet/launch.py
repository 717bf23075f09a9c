"""Start hand daemons with a zenoh bridge as child processes (fleet simulation, HIL tests).

:func:`hand_daemon` gives the one daemon launcher of the project
(:class:`handctl.demo.session.DaemonProcess`: ``handctl daemon`` as a child that
announces ``READY {json}``, dies with its parent, stops with SIGTERM) with the bridge
options; :func:`hand_config` writes a daemon's zenoh config (loopback port of its own)
and :func:`planner_config` the planner's, which names every daemon it connects to.
"""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from handctl.demo.session import DaemonProcess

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


def hand_daemon(profile: str | Path, endpoints: Mapping[str, Any], sock: Path, *,
                zenoh: Path | None, name: str, state_hz: float | None = None,
                rate_hz: float | None = None, activate: bool = True,
                extra: Sequence[str] = ()) -> DaemonProcess:
    """``handctl daemon`` for one fleet hand, not yet started (``launch()`` or ``with``).

    The demo's :class:`~handctl.demo.session.DaemonProcess` with the bridge options:
    ``--zenoh CONFIG --zenoh-name NAME`` (``zenoh=None``: the same daemon without the
    bridge, for comparisons), the loop rate, the bridge's state rate, no recording and
    warnings-only JSON logs (N daemons on two cores).
    """
    args = ["--log-level", "warning"]
    if zenoh is not None:
        args += ["--zenoh", str(zenoh), "--zenoh-name", name]
        if state_hz is not None:
            args += ["--zenoh-state-hz", f"{state_hz:g}"]
    if rate_hz is not None:
        args += ["--rate", f"{rate_hz:g}"]
    return DaemonProcess(profile, endpoints, sock, None, [*args, *extra], activate=activate)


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
