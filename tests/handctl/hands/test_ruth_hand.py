"""The RUTH hand (handctl.hands.ruth) built against three simulated MX-64 on a pty."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from handctl.actuator import Setpoint
from handctl.errors import LimitError
from handctl.hands import ruth
from handctl.hands.ruth_model import RuthModel
from handctl.kinematics.five_bar import solve_loop_closure
from handctl.supervisor import build as build_supervisor
from handctl.supervisor.offline import offline_hand
from handctl.supervisor.ruth import RuthSupervisor

from .conftest import LOADED_HOST, edited, place, settle, shaft_rad

PULSE_RAD = 2 * math.pi / 4096


def _hand(dxl_sim, tmp_path, *changes, model="MX-64", joints=None, faults=""):
    """A RUTH hand on a simulated bus; servos placed at ``joints`` (joint rad) or home."""
    profile = ruth.load_profile(edited(tmp_path, "ruth", LOADED_HOST, *changes))
    sim = dxl_sim(model, (1, 2, 3), faults=faults)
    sections = profile.sections.joint
    want = joints or {n: math.radians(sections[n].home_deg or 0.0) for n in ruth.JOINTS}
    place(sim, {sections[n].id: shaft_rad(sections[n].zero_deg, sections[n].sign, want[n])
                for n in ruth.JOINTS})
    return ruth.build(profile, {"dxl": sim.path}), sim, profile


def _read(hand):
    return hand.read(time.monotonic() + 0.5)


def test_the_built_hand_is_the_supervisors_hand(dxl_sim, tmp_path) -> None:
    hand, _, profile = _hand(dxl_sim, tmp_path)
    with hand:
        assert hand.joints == offline_hand("ruth").joints  # the same joint table
        assert isinstance(build_supervisor(hand), RuthSupervisor)
        assert isinstance(hand.model, RuthModel) and hand.model is profile.model
        assert hand.model.geometry.crank1_mm == 25.0
        assert hand.describe()["joints"][2] | {"upper": None} == {
            "name": "tendon", "bus": "dxl", "unit": "rad", "lower": 0.0, "upper": None,
            "feedback": True, "effort_unit": "A", "effort_limit": 1.5, "velocity_limit": None,
            "device_unit": "servo 3"}
        assert hand.safe_state == "hold" and hand.loop_rate_hz == 200.0 and hand.feedback


def test_read_gives_joint_angles_and_the_palm_pose_by_the_five_bar(dxl_sim, tmp_path) -> None:
    want = {"palm_left": math.radians(120.0), "palm_right": math.radians(60.0),
            "tendon": math.radians(30.0)}
    hand, _, _ = _hand(dxl_sim, tmp_path, joints=want)
    with hand:
        state = _read(hand)
        assert not state.faults and state.feedback
        assert state.joints == ruth.JOINTS
        for name, value in want.items():  # within one encoder pulse
            assert state.sample.value(name, "position") == pytest.approx(value, abs=PULSE_RAD)
        est = state.estimates
        assert est["palm_pose_problem"] == ""
        # the closed form of the estimate against the numerical loop closure (independent)
        pose, _ = solve_loop_closure(state.sample.position[0], state.sample.position[1],
                                     (1.0, 2.1))
        assert est["palm_x_mm"] == pytest.approx(pose.centroid_mm[0], abs=1e-6)
        assert est["palm_y_mm"] == pytest.approx(pose.centroid_mm[1], abs=1e-6)
        assert est["palm_phi_rad"] == pytest.approx(pose.phi_rad, abs=1e-8)
        assert est["tendon_wound_rad"] == pytest.approx(math.radians(30.0), abs=PULSE_RAD)
        assert est["tendon_current_a"] == state.sample.value("tendon", "effort")


def test_a_servo_that_falls_silent_reads_nan_and_the_others_still_read(dxl_sim,
                                                                      tmp_path) -> None:
    hand, sim, _ = _hand(dxl_sim, tmp_path)
    with hand:
        assert not _read(hand).faults
        sim.servos[2].muted = True
        state = _read(hand)
        s = state.sample
        assert math.isnan(s.position[1]) and math.isnan(s.stamp_s[1])
        assert np.isfinite(s.position[[0, 2]]).all()
        assert [(f.joint, f.kind) for f in state.faults] == [("palm_right", "timeout")]
        assert math.isnan(state.estimates["palm_x_mm"])
        assert state.estimates["palm_pose_problem"] == "crank angle not measured"
        assert not math.isnan(state.estimates["tendon_wound_rad"])


def test_a_group_that_cannot_read_at_all_is_a_fault_not_an_exception(dxl_sim,
                                                                     tmp_path) -> None:
    """Servo 2 silent from power-up: its model was never learnt, the group's read fails
    as a whole; the hand reports it and reads NaN instead of raising."""
    hand, _, _ = _hand(dxl_sim, tmp_path, faults="mute=2")
    with hand:
        state = _read(hand)
        assert np.isnan(state.sample.position).all()
        assert len(state.faults) == 1 and state.faults[0].kind == "timeout"
        assert "servo 2" in state.faults[0].message and state.faults[0].message.startswith("dxl")


def test_an_out_of_limit_command_is_refused_before_anything_moves(dxl_sim, tmp_path) -> None:
    hand, sim, _ = _hand(dxl_sim, tmp_path)
    with hand:
        hand.enable()
        goals = {i: sim.servos[i].read_item("Goal Position") for i in (1, 2, 3)}
        currents = {i: sim.servos[i].read_item("Goal Current") for i in (1, 2, 3)}
        ok = Setpoint(position=math.radians(100.0))
        for bad in ({"palm_left": ok, "tendon": Setpoint(position=7.0)},           # > 2π
                    {"palm_left": ok, "palm_right": Setpoint(position=math.radians(176))},
                    {"palm_left": ok, "tendon": Setpoint(position=1.0, effort=1.6)},  # > 1.5 A
                    {"palm_left": Setpoint(position=math.nan)},
                    {"wrist": ok}):
            with pytest.raises(LimitError):
                hand.command(bad)
        assert {i: sim.servos[i].read_item("Goal Position") for i in (1, 2, 3)} == goals
        assert {i: sim.servos[i].read_item("Goal Current") for i in (1, 2, 3)} == currents
        # a good command on both buses' worth of joints moves them (the path is live)
        hand.command({"palm_left": ok, "tendon": Setpoint(position=0.5, effort=0.8)})
        state = settle(lambda: _read(hand), lambda s: abs(
            s.sample.value("palm_left", "position") - ok.position) < 0.02)
        assert state.sample.value("palm_left", "position") == pytest.approx(ok.position,
                                                                             abs=0.02)


@pytest.mark.parametrize("policy", ["hold", "torque_off"])
def test_safe_stop_follows_the_profiles_policy(dxl_sim, tmp_path, policy) -> None:
    hand, sim, _ = _hand(dxl_sim, tmp_path, ('safe_state = "hold"', f'safe_state = "{policy}"'))
    with hand:
        hand.enable()
        assert hand.safe_state == policy
        assert hand.safe_stop() == []
        _read(hand)  # a round trip: the (unanswered) sync write has been taken
        torque = [sim.servos[i].read_item("Torque Enable") for i in (1, 2, 3)]
        assert torque == ([1, 1, 1] if policy == "hold" else [0, 0, 0])
        if policy == "hold":  # each goal is where the servo stands
            for i in (1, 2, 3):
                assert abs(sim.servos[i].read_item("Goal Position")
                           - sim.servos[i].read_item("Present Position")) <= 2


def test_verify_finds_modes_and_return_delays_that_enable_then_sets(dxl_sim, tmp_path) -> None:
    hand, sim, _ = _hand(dxl_sim, tmp_path)
    with hand:
        problems = hand.verify()
        assert "dxl: joint tendon (servo 3): Operating Mode 3, configured 5 (enable() sets it)" \
            in problems
        delays = [p for p in problems if "Return Delay Time 500 µs" in p]
        assert len(delays) == 3 and "the profile's bus says 0 µs" in delays[0]
        hand.enable()
        assert hand.verify() == []
        assert [sim.servos[i].read_item("Return Delay Time") for i in (1, 2, 3)] == [0, 0, 0]
        assert [sim.servos[i].read_item("Torque Enable") for i in (1, 2, 3)] == [1, 1, 1]


def test_verify_finds_the_wrong_servo_model(dxl_sim, tmp_path) -> None:
    hand, _, _ = _hand(dxl_sim, tmp_path, model="XM430-W350")
    with hand:
        problems = hand.verify()
    assert len(problems) == 3
    assert all("configured MX-64" in p and p.startswith("dxl: joint") for p in problems)


def test_an_endpoint_that_contradicts_the_profile_is_refused(dxl_sim, tmp_path) -> None:
    profile = ruth.load_profile(edited(tmp_path, "ruth", LOADED_HOST))
    sim = dxl_sim("MX-64", (1, 2, 3))
    with pytest.raises(Exception, match="baud"):
        ruth.build(profile, {"dxl": f"serial:{sim.path}?baud=57600"})
    hand = ruth.build(profile, {"dxl": f"serial:{sim.path}?baud=1000000"})
    with hand:
        assert hand.endpoints == {"dxl": f"serial:{sim.path}?baud=1000000"}
