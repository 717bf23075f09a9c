"""The Heidari gripper as a Hand (handctl.hands.heidari.build) on a simulated Maestro's pty:
no feedback, and its state says so."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from firmware_sim.backdoor import Backdoor
from firmware_sim.clock import SteppedClock
from firmware_sim.devices.maestro import SimulatedMaestro
from firmware_sim.devices.maestro.backdoor import maestro_ops
from handctl.actuator import Setpoint
from handctl.errors import LimitError
from handctl.hands import heidari
from handctl.hands.base import HandState
from handctl.hands.heidari_model import GripperModel
from handctl.supervisor import build as build_supervisor
from handctl.supervisor.heidari import HeidariSupervisor
from handctl.supervisor.offline import offline_hand

from .conftest import CONFIGS, edited


@pytest.fixture
def rig(tmp_path):
    """(hand, backdoor, advance) on a 6-channel simulated Maestro at the profile's baud."""
    def make(*changes: tuple[str, str], channels: int = 6):
        profile = heidari.load_profile(edited(tmp_path, "heidari", *changes) if changes
                                       else CONFIGS / "heidari.toml")
        clock = SteppedClock()
        sim = SimulatedMaestro(channels=channels, baud=profile.maestro.baud or 9600,
                               wire_timing=False, clock=clock)
        made.append(sim)
        hand = heidari.build(profile, {"maestro": sim.path})
        hands.append(hand)

        def advance(dt_s: float) -> None:
            hand.groups["maestro"].maestro.get_errors()  # a round trip: commands taken
            clock.advance(dt_s)
        return hand, Backdoor(maestro_ops(sim)), advance

    made: list[SimulatedMaestro] = []
    hands: list[heidari.HeidariGripper] = []
    yield make
    for h in hands:
        h.close()
    for s in made:
        s.close()


def _read(hand) -> HandState:
    return hand.read(time.monotonic() + 1.0)


def test_the_built_hand_is_the_supervisors_hand(rig) -> None:
    hand, _, _ = rig()
    assert hand.joints == offline_hand("heidari").joints
    assert isinstance(build_supervisor(hand), HeidariSupervisor)
    assert isinstance(hand.model, GripperModel)
    assert not hand.feedback and hand.safe_state == "torque_off"
    assert [j.unit_name for j in hand.joints] == ["channel 0", "channel 1"]


def test_the_state_says_nothing_is_measured_even_while_moving(rig) -> None:
    hand, door, advance = rig()
    state = _read(hand)
    assert state.feedback is False and not state.faults
    assert np.isnan(state.sample.position).all() and np.isnan(state.sample.effort).all()
    assert state.estimates["measured"] is False
    assert state.estimates["note"] == heidari.OPEN_LOOP_NOTE
    # wind 3 mm of thumb tendon: the commanded angle by the finger drive and the pulley
    m = hand.model
    angle = math.radians(m.thumb_drive.angle_deg(0.003, m.pulley_radius_m))
    hand.command({"thumb": Setpoint(position=angle)})
    advance(1.0)
    state = _read(hand)
    assert np.isnan(state.sample.position).all()  # still: a hobby servo reports nothing
    assert door.call("channel", channel=0)["target_us"] > 0
    # what the Maestro outputs, read back through its calibration: only commanded values
    assert state.estimates["commanded_tendon_mm"][0] == pytest.approx(3.0, abs=0.01)
    assert math.isnan(state.estimates["commanded_tendon_mm"][1])  # channel 1 never pulsed


def test_an_out_of_limit_command_is_refused_before_anything_moves(rig) -> None:
    hand, door, advance = rig()
    hand.command({"thumb": Setpoint(position=0.1), "index": Setpoint(position=-0.1)})
    advance(0.5)
    targets = [door.call("channel", channel=c)["target_us"] for c in (0, 1)]
    top = hand.joint("index").upper
    for bad in ({"thumb": Setpoint(position=0.2), "index": Setpoint(position=top + 0.01)},
                {"thumb": Setpoint(position=0.2, velocity=1e4)},   # faster than the Maestro
                {"thumb": Setpoint(velocity=1.0)},                 # no position
                {"thumb": Setpoint(position=0.2, effort=1.0)}):    # no effort on a hobby servo
        with pytest.raises(LimitError):
            hand.command(bad)
    advance(0.5)
    assert [door.call("channel", channel=c)["target_us"] for c in (0, 1)] == targets


@pytest.mark.parametrize("policy", ["torque_off", "hold"])
def test_safe_stop_follows_the_profiles_policy(rig, policy) -> None:
    hand, door, advance = rig(('safe_state = "torque_off"', f'safe_state = "{policy}"'))
    hand.command({"thumb": Setpoint(position=0.3), "index": Setpoint(position=-0.3)})
    advance(1.0)
    assert hand.safe_stop() == []
    advance(0.1)
    targets = [door.call("channel", channel=c)["target_us"] for c in (0, 1)]
    if policy == "torque_off":
        assert targets == [0.0, 0.0]  # no pulses: the servos relax and the hand opens
    else:
        assert all(t > 0 for t in targets)


def test_verify_finds_a_board_with_fewer_channels_than_the_profile_says(rig) -> None:
    """A hobby servo cannot be identified; what the host can find is a Maestro that
    lacks a channel the profile uses (here: a 12-channel board declared, a 6 found: the
    Maestro does not answer for channel 7)."""
    hand, _, _ = rig(("channels = 6 ", "channels = 12"), ("channel = 1\n", "channel = 7\n"))
    problems = hand.verify()
    assert len(problems) == 1 and problems[0].startswith("maestro: joint index")
    assert "Get Position (7)" in problems[0]
    good, _, _ = rig()
    assert good.verify() == []
