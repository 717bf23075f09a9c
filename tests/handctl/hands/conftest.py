"""Fixtures of the hand tests: shipped profiles (edited copies) and simulated devices.

Every hand is built by its own module (``handctl.hands.<hand>.build``) against
the single-device simulators of ``firmware_sim`` through their real transports:
a pty per Dynamixel bus or Maestro, a python-can virtual bus for the drive
nodes, Modbus TCP on 127.0.0.1 for the load cell. Nothing between the hand
and the device is mocked.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import can
import pytest

from firmware_sim.clock import SteppedClock
from firmware_sim.devices.dynamixel import SimulatedDynamixelBus
from firmware_sim.devices.hydraulic.station import HydraulicStation

CONFIGS = Path(__file__).resolve().parents[3] / "configs"
_channels = itertools.count()


def edited(tmp_path: Path, hand: str, *changes: tuple[str, str]) -> Path:
    """A copy of ``configs/<hand>.toml`` with each (old, new) text replaced once."""
    text = (CONFIGS / f"{hand}.toml").read_text(encoding="utf-8")
    for old, new in changes:
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp_path / f"{hand}.toml"
    path.write_text(text, encoding="utf-8")
    return path


#: a simulator sharing two loaded cores may answer late: a generous margin (the timeouts
#: are wire time plus this), not a fast-path measurement
LOADED_HOST = ("host_latency_ms = 2.0", "host_latency_ms = 80.0")


def place(sim: SimulatedDynamixelBus, shafts_rad: dict[int, float]) -> None:
    """Put simulated servos' shafts at these angles, as if powered up there."""
    with sim._lock:
        for sid, angle in shafts_rad.items():
            servo = sim.servos[sid]
            servo.motor.position_rad = angle
            servo.boot()


def shaft_rad(zero_deg: float, sign: int, joint_rad: float) -> float:
    """The shaft angle of a joint angle: joint = sign · (shaft − zero)."""
    return math.radians(zero_deg) + sign * joint_rad


def settle(read: Callable[[], Any], done: Callable[[Any], bool], seconds: float = 5.0) -> Any:
    """Read until ``done(state)`` or the time is up; the last state."""
    state = read()
    deadline = time.monotonic() + seconds
    while not done(state) and time.monotonic() < deadline:
        time.sleep(0.02)
        state = read()
    return state


@pytest.fixture
def dxl_sim() -> Iterator[Callable[..., SimulatedDynamixelBus]]:
    """``dxl_sim(model, ids, **options)``: a simulated Dynamixel bus, closed afterwards."""
    made: list[SimulatedDynamixelBus] = []

    def make(model: str, ids: tuple[int, ...], **options: Any) -> SimulatedDynamixelBus:
        sim = SimulatedDynamixelBus(model=model, ids=ids, baud=1_000_000, **options)
        made.append(sim)
        return sim

    yield make
    for sim in made:
        sim.close()


class Station:
    """The TUM hand's drive nodes (and load cell) on a python-can virtual bus, lock-stepped."""

    def __init__(self, drives: int = 12, faults: str = "seed=3,noise_bar=0.0") -> None:
        self.channel = f"hands-tum-{next(_channels)}"
        self.node_bus = can.Bus(interface="virtual", channel=self.channel)
        self.clock = SteppedClock()
        self.sim = HydraulicStation(self.node_bus, drives=drives, bar_drive=1, clock=self.clock,
                                    faults=faults)
        assert self.sim.loadcell is not None
        self.endpoints = {"can": f"virtual:{self.channel}", "loadcell": self.sim.loadcell.url}
        self.period_s = 0.005

    def step(self, hand: Any, n: int = 1) -> None:
        """``n`` sample periods; each waits until every drive has taken its new frame."""
        group = hand.groups["can"]
        drives = [st.drive for st in group._state.values()]
        for _ in range(n):
            before = [d.health.fresh_frames + d.health.stale_frames for d in drives]
            self.clock.advance(self.period_s)
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline and any(
                    d.health.fresh_frames + d.health.stale_frames == b
                    for d, b in zip(drives, before, strict=True)
                    if d.node in self.sim.nodes and not self.sim.nodes[d.node].drop_status):
                time.sleep(0.0002)
            time.sleep(0.0005)  # a law's command reaches the bus before the next sample

    def close(self) -> None:
        self.sim.close()
        self.node_bus.shutdown()


@pytest.fixture
def station() -> Iterator[Callable[..., Station]]:
    """``station(drives=12, faults=...)``: the simulated TUM drive station."""
    made: list[Station] = []

    def make(**options: Any) -> Station:
        s = Station(**options)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()
