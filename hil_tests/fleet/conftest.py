"""Fixtures of the fleet bridge's HIL tests: whole simulated hands (``python -m
firmware_sim hand``) and real daemons with ``--zenoh``, each in its own process, reached
over zenoh on 127.0.0.1 only (every config: multicast scouting off, peers named).

The hands are the simulator's (their backdoor is the ground truth a test compares
with), so every test is marked ``backdoor("dynamixel")`` and skipped on hardware.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from handctl.backdoor import SimulatorBackdoor
from handctl.daemon.client import ApiError, DaemonClient
from handctl.demo.session import DaemonProcess
from handctl.fleet.client import FleetClient
from handctl.fleet.launch import (
    activate,
    free_port,
    hand_config,
    hand_daemon,
    loaded_profile,
    planner_config,
)
from handctl.simlaunch import SimulatorProcess

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
#: these tests run two simulators, two daemons and the test process on two cores that
#: other work shares: the daemons run at 100 Hz and allow the simulated servos 10 ms of
#: host latency (the profile's 2 ms is a USB adapter's), so a starved simulator process
#: is a late read, not a fault. The bridge is what is tested here, not the loop's margin.
LOOP_HZ = 100.0
HOST_LATENCY_MS = 10.0


@dataclass
class FleetHand:
    """One simulated hand and its daemon (``name`` is its key ``hands/<name>``)."""

    name: str
    profile: str
    sim: SimulatorProcess
    daemon: DaemonProcess
    port: int
    socket: Path

    @property
    def door(self) -> SimulatorBackdoor:
        return SimulatorBackdoor(self.sim.endpoints["backdoor"])


@contextlib.contextmanager
def start_hand(tmp: Path, profile: str, name: str, **daemon: Any) -> Iterator[FleetHand]:
    profile_path = str(CONFIGS / f"{profile}.toml")
    with SimulatorProcess(["hand", "--profile", profile_path]) as sim:
        port = free_port()
        endpoints = {k: v for k, v in sim.endpoints.items() if k != "backdoor"}
        sock = tmp / f"{name}.sock"
        daemon.setdefault("rate_hz", LOOP_HZ)
        daemon.setdefault("activate", False)  # activated below, again if the machine is slow
        daemon_profile = loaded_profile(profile_path, tmp / f"{name}.toml", HOST_LATENCY_MS)
        proc = hand_daemon(daemon_profile, endpoints, sock,
                           zenoh=hand_config(tmp / f"{name}.json5", port), name=name, **daemon)
        proc.launch(60.0)
        with proc:
            with DaemonClient(sock, timeout_s=30.0) as local:
                activate(local.call)
            yield FleetHand(name, profile, sim, proc, port, sock)


@pytest.fixture(scope="module")
def ruth(tmp_path_factory: pytest.TempPathFactory) -> Iterator[FleetHand]:
    """The RUTH hand, active, state on zenoh at 50 Hz."""
    with start_hand(tmp_path_factory.mktemp("fleet"), "ruth", "ruth1") as hand:
        yield hand


def make_ready(hand: FleetHand, rounds: int = 5) -> None:
    """The hand active with an idle supervisor, as a planner would make it: on this
    shared machine a starved simulator can fault a daemon between tests (a read past
    the driver's timeout during a hold), which is the loop's margin, not the bridge.
    Fails, saying so, if that does not succeed in ``rounds`` tries."""
    last = ""
    with DaemonClient(hand.socket, timeout_s=30.0) as local:
        for _ in range(rounds):
            try:
                out = local.call("status", {"sections": ["lifecycle", "supervisor"]})
                state = out["lifecycle"]["state"]
                if state == "active" and out["supervisor"]["detail"].get("state") == "idle":
                    return
                if state == "active":
                    local.call("deactivate")
                activate(local.call)
            except ApiError as exc:
                last = str(exc)
            time.sleep(0.3)
    pytest.fail(f"{hand.name}: not active and idle after {rounds} tries: {last}")


@pytest.fixture
def ready() -> Any:
    """``ready(hand)``: see :func:`make_ready`."""
    return make_ready


@pytest.fixture
def planner(tmp_path: Path) -> Iterator[Any]:
    """``planner(*hands)`` -> a FleetClient connected to those hands (waited for)."""
    made: list[FleetClient] = []

    def make(*hands: FleetHand) -> FleetClient:
        cfg = planner_config(tmp_path / f"planner{len(made)}.json5", [h.port for h in hands])
        client = FleetClient(cfg, timeout_s=10.0)
        made.append(client)
        client.wait_for({h.name for h in hands}, timeout_s=15.0)
        return client

    yield make
    for c in made:
        c.close()


@pytest.fixture
def make_hand(tmp_path: Path) -> Iterator[Any]:
    """``make_hand(profile, name, **daemon_options)`` -> a FleetHand for this test."""
    with contextlib.ExitStack() as stack:
        yield lambda profile, name, **kw: stack.enter_context(
            start_hand(tmp_path, profile, name, **kw))
