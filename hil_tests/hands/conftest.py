"""Whole-hand HIL rigs: a simulated hand (``firmware_sim.hands``) and handctl's drivers on its
real transports.

The hand is built in-process with a :class:`~firmware_sim.clock.SteppedClock` and
``wire_timing=False`` where a test is about physics (the world runs in simulated
time, as fast as the machine allows; the bytes still cross real ptys, the CAN
frames the slcan pty, the load cell Modbus TCP), or started as a child process
(``python -m firmware_sim hand``, real time, wire timing on) where it is about the
process and its socket. ``rig.driver`` is handctl's actuator adapter of the hand,
``rig.advance(dt_s)`` a round trip (every command sent has been taken) then a
step of the hand's clock, ``rig.sim`` the hand's backdoor. These tests need the
world's ground truth, so each is marked ``backdoor`` with its bus kind and
skipped against hardware.

The Dynamixel joints are built here from the profile's ``[joint.*]`` tables (the
``handctl.hands`` Hand objects will take this over).
"""

from __future__ import annotations

import dataclasses
import math
import time
import tomllib
import types
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from hil_rig import Rig

from firmware_sim.clock import REAL_TIME, SteppedClock
from firmware_sim.hands import HandOptions, SimulatedHand, build_hand
from handctl.actuator import Sample
from handctl.drivers.dynamixel import DynamixelBus
from handctl.drivers.dynamixel.actuators import DynamixelActuators
from handctl.drivers.dynamixel.joints import DynamixelJoint
from handctl.drivers.hydraulic import DriveNetwork
from handctl.drivers.hydraulic_actuators import HydraulicActuators
from handctl.drivers.maestro import Maestro
from handctl.hands.heidari import HeidariHand, load_profile
from handctl.hands.tum import load_profile as load_tum_profile
from handctl.transports.can_bus import CanBus
from protocols.dynamixel.items import OperatingMode

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
MODES = {"position": OperatingMode.POSITION,
         "current_position": OperatingMode.CURRENT_BASED_POSITION,
         "current": OperatingMode.CURRENT, "velocity": OperatingMode.VELOCITY,
         "extended_position": OperatingMode.EXTENDED_POSITION}


def profile_path(hand: str) -> Path:
    """configs/<hand>.toml."""
    return CONFIGS / f"{hand}.toml"


def dynamixel_joints(hand: str) -> list[DynamixelJoint]:
    """The profile's Dynamixel joints as the actuator adapter takes them (rad, A, rad/s)."""
    data = tomllib.loads(profile_path(hand).read_text())
    out = []
    for name, j in data["joint"].items():
        velocity = j.get("max_velocity_deg_s")
        out.append(DynamixelJoint(
            name, j["id"], math.radians(j["lower_deg"]), math.radians(j["upper_deg"]),
            int(MODES[j.get("mode", "position")]), effort_limit=j.get("max_current_a"),
            velocity_limit=None if velocity is None else math.radians(velocity),
            zero=math.radians(j.get("zero_deg", 0.0)), reversed=j.get("sign", 1) == -1,
            model=j.get("model")))
    return out


@dataclass
class HandRig(Rig[Any]):
    """The rig with the simulated hand (in-process) and its clock."""

    hand: SimulatedHand | None = None
    clock: SteppedClock | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def truth(self) -> dict[str, Any]:
        """The world's ground truth (backdoor ``truth``)."""
        assert self.sim is not None
        return self.sim.call("truth")["truth"]

    def read(self) -> Sample:
        """One read of every joint (0.5 s deadline: the host shares the simulator's CPU)."""
        sample: Sample = self.driver.read(time.monotonic() + 0.5)
        return sample

    @staticmethod
    def row(sample: Sample, joint: str) -> int:
        """Index of ``joint`` in a sample's arrays."""
        return sample.joints.index(joint)

    def settle_until(self, done: Callable[[Sample], bool], timeout_s: float,
                     step_s: float = 0.02) -> Sample:
        """Advance until ``done(sample)`` holds (a sample read after each step), or fail."""
        t = 0.0
        while True:
            self.advance(step_s)
            sample = self.read()
            if done(sample):
                return sample
            t += step_s
            if t > timeout_s:
                raise AssertionError(f"not reached within {timeout_s} s of simulated time: "
                                     f"{sample}")

    def run(self, seconds: float, step_s: float = 0.02,
            each: Callable[[], None] | None = None) -> None:
        """Let ``seconds`` pass in steps of ``step_s``, calling ``each()`` after every step."""
        for _ in range(max(1, round(seconds / step_s))):
            self.advance(step_s)
            if each is not None:
                each()


def in_process_hand(hand: str, realtime: bool = False,
                    **options: Any) -> tuple[SimulatedHand, SteppedClock | None]:
    """``configs/<hand>.toml`` built in-process: on a stepped clock with wire timing off, or
    (``realtime``) on the wall clock with wire timing on."""
    clock = None if realtime else SteppedClock()
    options.setdefault("wire_timing", realtime)
    built = build_hand(profile_path(hand),
                       HandOptions(clock=REAL_TIME if clock is None else clock, **options))
    return built, clock


@pytest.fixture
def dxl_hand() -> Iterator[Callable[..., HandRig]]:
    """``dxl_hand("ruth", realtime=False, object_spec=..., faults=...)``: a Dynamixel hand with
    :class:`DynamixelActuators` on its pty, enabled (bumpless) in the profile's modes."""
    rigs: list[HandRig] = []

    def make(name: str, realtime: bool = False, **options: Any) -> HandRig:
        hand, clock = in_process_hand(name, realtime, **options)
        # The host shares the process (and its GIL) with the simulator: generous latency.
        bus = DynamixelBus(hand.endpoints[next(iter(hand.buses))], return_delay_s=0.0,
                           host_latency_s=0.05)
        act = DynamixelActuators(bus, dynamixel_joints(name))

        def advance(dt_s: float) -> None:
            act.read(time.monotonic() + 0.5)  # a round trip: every packet sent was taken
            if clock is None:
                time.sleep(dt_s)
            else:
                clock.advance(dt_s)

        rig = HandRig(act, advance, hand.backdoor, [hand.close, act.close], hand, clock)
        rigs.append(rig)
        act.enable()
        return rig

    yield make
    for rig in reversed(rigs):
        rig.close()


@pytest.fixture
def heidari() -> Iterator[Callable[..., Any]]:
    """``heidari(object_spec=None)``: the hand in-process (stepped clock), HeidariHand on it."""
    made: list[Any] = []

    def make(object_spec: str | None = None) -> Any:
        hand, clock = in_process_hand("heidari", object_spec=object_spec)
        profile = load_profile(profile_path("heidari"))
        maestro = Maestro(hand.endpoints["maestro"], timeout_s=0.5,
                          calibration={profile.channels[f]: profile.calibrations[f]
                                       for f in ("thumb", "index")})

        def advance(dt_s: float) -> None:
            maestro.get_errors()  # round trip: every command sent has been taken
            assert clock is not None
            clock.advance(dt_s)

        driver = HeidariHand(maestro, profile, sleep=advance)
        made.append((hand, maestro))
        driver.open_hand()
        advance(0.5)
        return hand, driver, maestro, advance

    yield make
    for hand, maestro in reversed(made):
        maestro.close()
        hand.close()


@pytest.fixture
def tum_hand() -> Iterator[Callable[..., HandRig]]:
    """``tum_hand(object_spec=None, faults=None)``: the TUM hand in-process (stepped clock)
    with :class:`HydraulicActuators` over the slcan pty; ``advance`` steps one status
    period at a time and waits until every drive has taken its frame (lock-step; drives
    a test silences go into ``rig.extra["silent"]``)."""
    rigs: list[HandRig] = []

    def make(**options: Any) -> HandRig:
        hand, clock = in_process_hand("tum", **options)
        assert clock is not None
        profile = load_tum_profile(profile_path("tum"))
        network = DriveNetwork(CanBus(hand.endpoints["can"]))
        drives = profile.make_drives(network)
        for d in drives.values():
            # Stepped: a frame's wall-clock age says nothing about it (the host waits for
            # the step); staleness is still judged by the rolling counter.
            d.settings = dataclasses.replace(d.settings, max_feedback_age_s=5.0)
        act = HydraulicActuators(network, drives, profile.limits.to_limits())
        period = 1.0 / profile.can.rate_hz
        silent: set[str] = set()  # drives the test has silenced: not waited for

        def advance(dt_s: float) -> None:
            for _ in range(max(1, round(dt_s / period))):
                seen = {n: d.health.fresh_frames + d.health.stale_frames
                        for n, d in drives.items()}
                clock.advance(period)
                deadline = time.monotonic() + 0.5
                for n, d in drives.items():
                    while (n not in silent and time.monotonic() < deadline
                           and d.health.fresh_frames + d.health.stale_frames == seen[n]):
                        time.sleep(0.0005)

        rig = HandRig(act, advance, hand.backdoor, [hand.close, act.close], hand, clock,
                      {"drives": drives, "period_s": period, "silent": silent})
        rigs.append(rig)
        advance(0.05)
        act.enable()
        advance(0.05)
        return rig

    yield make
    for rig in reversed(rigs):
        rig.close()


@pytest.fixture
def hand_kit() -> Any:
    """The helpers tests use directly: ``profile_path(hand)``, ``dynamixel_joints(hand)``."""
    return types.SimpleNamespace(profile_path=profile_path, dynamixel_joints=dynamixel_joints)
