"""The 3-RRS hand (handctl.hands.srrs) against three simulated XM430-W350 on a pty, and its
rotation estimate (the hand's forward kinematics against the legs' inverse kinematics)."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from handctl.actuator import Sample, Setpoint
from handctl.errors import LimitError
from handctl.hands import srrs
from handctl.hands.srrs_model import SrrsModel
from handctl.manipulation.srrs_rotation import SrrsGrasp
from handctl.supervisor import build as build_supervisor
from handctl.supervisor.offline import OfflineGroup, offline_hand
from handctl.supervisor.srrs import SrrsSupervisor

from .conftest import CONFIGS, LOADED_HOST, edited, place, shaft_rad

PULSE_RAD = 2 * math.pi / 4096
PROFILE = srrs.load_profile(CONFIGS / "srrs.toml")


def _hand(dxl_sim, tmp_path, *changes, model="XM430-W350", theta_deg=-35.0):
    profile = srrs.load_profile(edited(tmp_path, "srrs", LOADED_HOST, *changes))
    sim = dxl_sim(model, (1, 2, 3))
    joints = profile.sections.joint
    place(sim, {joints[n].id: shaft_rad(joints[n].zero_deg, joints[n].sign,
                                        math.radians(theta_deg)) for n in srrs.JOINTS})
    return srrs.build(profile, {"dxl": sim.path}), sim


def test_the_built_hand_is_the_supervisors_hand(dxl_sim, tmp_path) -> None:
    hand, _ = _hand(dxl_sim, tmp_path)
    with hand:
        assert hand.joints == offline_hand("srrs").joints
        sup = build_supervisor(hand)
        assert isinstance(sup, SrrsSupervisor) and sup.model is hand.model
        assert isinstance(hand.model, SrrsModel)
        assert hand.model.design.theta1_limit_rad == pytest.approx(math.radians(40.0))
        assert hand.model.closed_rad == pytest.approx(math.radians(39.0))


def test_read_gives_theta1_in_rad_and_the_motor_current_in_a(dxl_sim, tmp_path) -> None:
    hand, _ = _hand(dxl_sim, tmp_path, theta_deg=-20.0)
    with hand:
        state = hand.read(time.monotonic() + 0.5)
        assert not state.faults and state.joints == srrs.JOINTS
        assert state.sample.position == pytest.approx(np.full(3, math.radians(-20.0)),
                                                      abs=PULSE_RAD)
        assert np.all(np.isfinite(state.sample.effort))  # A (the servos at rest: ~0)
        est = state.estimates
        assert est["grasped"] is False and "no grasp held" in est["estimate_problem"]
        assert np.isnan(est["object_rotvec_rad"]).all()
        assert est["motor_current_a"] == pytest.approx(state.sample.effort)


def test_an_out_of_limit_command_is_refused_before_anything_moves(dxl_sim, tmp_path) -> None:
    hand, sim = _hand(dxl_sim, tmp_path)
    with hand:
        hand.enable()
        goals = [sim.servos[i].read_item("Goal Position") for i in (1, 2, 3)]
        currents = [sim.servos[i].read_item("Goal Current") for i in (1, 2, 3)]
        ok = Setpoint(position=0.1, effort=0.4)
        for bad in ({"finger1": ok, "finger2": Setpoint(position=math.radians(41.0),
                                                         effort=0.4)},
                    {"finger1": ok, "finger3": Setpoint(position=0.1, effort=1.2)},  # > 1 A
                    {"finger1": Setpoint(velocity=1.0)}):                          # no limit
            with pytest.raises(LimitError):
                hand.command(bad)
        hand.read(time.monotonic() + 0.5)
        assert [sim.servos[i].read_item("Goal Position") for i in (1, 2, 3)] == goals
        assert [sim.servos[i].read_item("Goal Current") for i in (1, 2, 3)] == currents


def test_verify_finds_the_wrong_servo_model(dxl_sim, tmp_path) -> None:
    hand, _ = _hand(dxl_sim, tmp_path, model="MX-64")
    with hand:
        problems = hand.verify()
    assert len(problems) == 3 and all("configured XM430-W350" in p for p in problems)


def _sample(theta: np.ndarray, current: float, velocity: float = 0.0) -> Sample:
    n = len(srrs.JOINTS)
    return Sample(0.0, srrs.JOINTS, np.asarray(theta, dtype=float), np.full(n, velocity),
                  np.full(n, current), np.zeros(n))


def _offline_srrs() -> srrs.SrrsHand:
    bus, joints = "dxl", PROFILE.tables["dxl"]
    hand = srrs.SrrsHand({bus: OfflineGroup(bus, joints)}, loop_rate_hz=200.0,
                         safe_state="hold", model=PROFILE.model, profile=PROFILE)
    return hand


@pytest.mark.parametrize(("axis", "angle_deg"), [((0, 0, 1), 6.0), ((1, 0, 0), 12.0),
                                                 ((1, 1, 1), 10.0)])
def test_the_rotation_estimate_inverts_the_legs_inverse_kinematics(axis, angle_deg) -> None:
    """The fingers press on the design object at θ1 = 0 (the grasp), then stand where the
    legs' closed-form inverse kinematics puts them for a known rotation about O: the
    estimate (Newton on the hand's loop equations) must give that rotation back."""
    hand = _offline_srrs()
    grasp = SrrsGrasp.from_motor_angles(PROFILE.model.design, np.zeros(3))
    est = hand.estimate(_sample(np.zeros(3), 0.3))
    assert est["grasped"] and est["object_rotation_deg"] == pytest.approx(0.0, abs=1e-6)
    assert est["contact_triangle_mm"] == pytest.approx(np.asarray(grasp.contacts_mm))
    want = Rotation.from_rotvec(math.radians(angle_deg) * np.asarray(axis) /
                                np.linalg.norm(axis))
    steps = np.linspace(0.0, 1.0, 6)[1:]  # the motors move there step by step
    for f in steps:
        step = Rotation.from_rotvec(f * want.as_rotvec())
        theta = grasp.motor_angles(step.as_matrix())
        est = hand.estimate(_sample(theta, 0.3, velocity=0.2))
    assert est["estimate_problem"] == "" and est["type2_condition"] < 100
    assert est["object_rotvec_rad"] == pytest.approx(want.as_rotvec(), abs=1e-7)
    assert est["object_rotation_deg"] == pytest.approx(angle_deg, abs=1e-5)
    assert est["contact_triangle_mm"] == pytest.approx(
        np.asarray(grasp.contacts_mm) @ want.as_matrix().T, abs=1e-6)


def test_a_grasp_is_taken_only_at_rest_and_dropped_when_a_finger_lets_go() -> None:
    hand = _offline_srrs()
    moving = hand.estimate(_sample(np.full(3, 0.1), 0.3, velocity=0.5))
    assert not moving["grasped"]                       # pressing, but still closing
    light = hand.estimate(_sample(np.full(3, 0.1), 0.1))
    assert not light["grasped"]                        # at rest, not pressing
    held = hand.estimate(_sample(np.full(3, 0.1), 0.3))
    assert held["grasped"] and held["grasp_theta1_rad"] == pytest.approx(np.full(3, 0.1))
    current = np.array([0.3, 0.3, 0.05])               # finger 3 lets go
    s = _sample(np.full(3, 0.1), 0.3)
    s.effort[:] = current
    assert not hand.estimate(s)["grasped"]
    s.position[0] = np.nan
    assert "not measured" in hand.estimate(s)["estimate_problem"]


def test_near_a_type2_singularity_the_estimate_says_the_pose_is_ambiguous() -> None:
    """About z the design meets a Type-2 singularity near 10° (condition ~570): two
    object poses share the motor angles there, and the estimate says so."""
    hand = _offline_srrs()
    grasp = SrrsGrasp.from_motor_angles(PROFILE.model.design, np.zeros(3))
    hand.estimate(_sample(np.zeros(3), 0.3))
    conditions = []
    for deg in np.arange(1.0, 10.01, 1.0):
        theta = grasp.motor_angles(Rotation.from_rotvec([0, 0, math.radians(deg)]).as_matrix())
        est = hand.estimate(_sample(theta, 0.3, velocity=0.2))
        conditions.append(est["type2_condition"])
    assert conditions[0] < 20 and conditions[-1] > 100
    hand.model = dataclasses.replace(hand.model, max_type2_condition=100.0)
    hand.set_reference(np.zeros(3))
    est = hand.estimate(_sample(theta, 0.3, velocity=0.2))
    assert "Type-2" in est["estimate_problem"]
