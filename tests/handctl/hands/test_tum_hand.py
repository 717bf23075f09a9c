"""The TUM hand (handctl.hands.tum.build): twelve drive nodes of the simulated station on a
python-can virtual bus, lock-stepped, and the calibration load cell on Modbus TCP."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from handctl.actuator import Setpoint
from handctl.errors import LimitError
from handctl.hands import tum
from handctl.hands.tum_model import DRIVES, TumModel
from handctl.supervisor import build as build_supervisor
from handctl.supervisor.offline import offline_hand
from handctl.supervisor.tum import TumSupervisor
from protocols.hydraulic.frames import DriveState

from .conftest import edited

# Lock-stepped: the plants' time stands still between steps, so a frame's wall-clock age
# says nothing about it (a loaded machine stretches the host's step); the profile's
# freshness limit is raised to its largest allowed value for these tests.
LOCKSTEP = ("max_feedback_age_s = 0.05", "max_feedback_age_s = 1.0")


def _hand(tmp_path, station, *changes, drives=12, faults="seed=3,noise_bar=0.0"):
    s = station(drives=drives, faults=faults)
    profile = tum.load_profile(edited(tmp_path, "tum", LOCKSTEP, *changes))
    hand = tum.build(profile, s.endpoints)
    return hand, s


def _read(hand, s):
    s.step(hand)
    return hand.read(time.monotonic() + 0.5)


def test_the_built_hand_is_the_supervisors_hand(tmp_path, station) -> None:
    hand, s = _hand(tmp_path, station)
    with hand:
        assert hand.joints == offline_hand("tum").joints
        assert isinstance(build_supervisor(hand), TumSupervisor)
        assert isinstance(hand.model, TumModel)
        assert hand.model.base_radius_m == pytest.approx(0.050)  # the world's palm
        assert hand.model.stroke_offsets_m == pytest.approx((0.0018, 0.0018, 0.0))
        assert hand.endpoints == {"can": s.endpoints["can"]}


def test_read_gives_pistons_in_m_and_forces_in_n_per_finger(tmp_path, station) -> None:
    hand, s = _hand(tmp_path, station)
    with hand:
        s.step(hand, 3)
        assert hand.verify() == []
        state = _read(hand, s)
        assert state.joints == DRIVES and state.feedback and not state.faults
        sample = state.sample
        truth = np.array([s.sim.plants[hand.profile.drive[n].node].x_f_m for n in DRIVES])
        # the oil model's x_F (nominal coefficients) against the plants' true pistons
        assert np.all(np.abs(sample.position - truth) < 1e-3)
        assert np.all(np.isfinite(sample.effort))
        est = state.estimates
        assert est["piston_position_mm"].shape == (4, 3)
        assert est["piston_position_mm"][2, 1] == pytest.approx(
            sample.value("f3_basic_2", "position") * 1e3)
        assert est["finger_force_n"] == pytest.approx(est["piston_force_n"].max(axis=1))
        assert est["pressure_bar"][0, 0] == pytest.approx(sample.extra["pressure_bar"][0])
        tips, problems = hand.fingertips_mm(sample)
        assert tips.shape == (4, 3)
        assert all(isinstance(p, str) for p in problems)


def test_a_silent_drive_reads_nan_and_the_others_still_read(tmp_path, station) -> None:
    hand, s = _hand(tmp_path, station, faults="seed=3,noise_bar=0.0,drop_status=5")
    with hand:
        s.step(hand, 3)
        state = _read(hand, s)
        k = DRIVES.index("f2_basic_2")  # node 5
        assert math.isnan(state.sample.position[k]) and math.isnan(state.sample.effort[k])
        others = np.delete(state.sample.position, k)
        assert np.isfinite(others).all()
        assert {f.joint for f in state.faults} == {"f2_basic_2"}
        assert math.isnan(state.estimates["piston_force_n"][1, 1])
        assert math.isfinite(state.estimates["finger_force_n"][1])  # its two other drives
        assert any("node 5" in p for p in hand.verify())


@pytest.mark.parametrize("bad", [
    {"f1_middle": Setpoint(effort=5.0), "f2_basic_1": Setpoint(effort=31.0)},   # > 30 N
    {"f1_middle": Setpoint(effort=5.0), "f3_basic_1": Setpoint(position=0.015)},  # > 14 mm
    {"f1_middle": Setpoint(effort=5.0), "f4_middle": Setpoint(velocity=0.05)},  # > 40 mm/s
    {"f1_middle": Setpoint(effort=-1.0)},                                        # pulls
])
def test_an_out_of_limit_command_is_refused_before_anything_is_sent(tmp_path, station,
                                                                    bad) -> None:
    hand, s = _hand(tmp_path, station)
    with hand:
        s.step(hand, 2)
        before = {n: node.commands_received for n, node in s.sim.nodes.items()}
        with pytest.raises(LimitError):
            hand.command(bad)
        s.step(hand, 3)
        assert {n: node.commands_received for n, node in s.sim.nodes.items()} == before


@pytest.mark.parametrize("policy", ["hold", "torque_off"])
def test_safe_stop_follows_the_profiles_policy(tmp_path, station, policy) -> None:
    hand, s = _hand(tmp_path, station, ('safe_state = "hold"', f'safe_state = "{policy}"'))
    with hand:
        s.step(hand, 2)
        hand.command({"f1_basic_2": Setpoint(velocity=0.004)})
        s.step(hand, 20)
        assert s.sim.nodes[2].enabled and s.sim.plants[2].v_a_m_s > 0.003
        assert hand.safe_stop() == []
        s.step(hand, 20)
        node = s.sim.nodes[2]
        assert abs(s.sim.plants[2].v_a_m_s) < 1e-4
        if policy == "hold":
            assert node.enabled and node.state is not DriveState.FAULT
        else:
            assert not node.enabled


def test_verify_finds_a_drive_node_that_is_not_there(tmp_path, station) -> None:
    """Drive nodes carry no model number; a missing (or wrongly numbered) node is what
    the host can find: here the station has nodes 1-11 and the profile wants 12."""
    hand, s = _hand(tmp_path, station, drives=11)
    with hand:
        s.step(hand, 3)
        problems = hand.verify()
    assert problems == ["can: joint f4_middle (node 12): no status sample yet"]


def test_the_load_cell_opens_at_the_endpoint_given_for_its_bus(tmp_path, station) -> None:
    hand, s = _hand(tmp_path, station)
    with hand:
        assert hand.loadcell_endpoint == s.endpoints["loadcell"]
        s.step(hand, 20)
        with hand.open_loadcell() as cell:
            reading = cell.read()
        assert reading.net_force_n == pytest.approx(s.sim.plants[1].bar_force_n, abs=0.1)
