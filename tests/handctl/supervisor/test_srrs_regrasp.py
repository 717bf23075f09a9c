"""The bookkeeping of a large 3-RRS rotation: estimated cycles and regrasps, done, stalled."""

from __future__ import annotations

import math

import numpy as np
import pytest

from handctl.hands.srrs_model import SrrsModel
from handctl.kinematics.srrs_compliance import GraspCompliance
from handctl.manipulation.srrs_rotation import SrrsGrasp
from handctl.supervisor.srrs_regrasp import RotationProgress, estimated_turn

Z = np.array([0.0, 0.0, 1.0])


def test_cycles_and_regrasps_compose_into_the_estimate() -> None:
    prog = RotationProgress(Z, math.radians(5.0))
    prog.add("cycle", math.radians(2.0), Z * math.radians(1.9))
    prog.add("regrasp", 0.0, np.array([0.0, math.radians(0.5), math.radians(-0.4)]))
    assert math.degrees(prog.rotated_rad) == pytest.approx(1.5, abs=1e-2)
    assert math.degrees(prog.commanded_rad) == pytest.approx(2.0)
    assert math.degrees(prog.part("regrasp")) == pytest.approx(-0.4, abs=1e-6)
    assert math.degrees(prog.off_axis_rad) == pytest.approx(0.5, abs=1e-2)
    assert math.degrees(prog.remaining_rad) == pytest.approx(3.5, abs=1e-2)
    assert not prog.done(math.radians(0.25))
    prog.add("cycle", math.radians(3.5), Z * math.radians(3.4))
    assert prog.done(math.radians(0.25)) and prog.cycles == 2
    assert "estimated 4.9° of 5.0°" in prog.summary()


def test_a_negative_request_is_done_once_passed() -> None:
    prog = RotationProgress(Z, math.radians(-3.0))
    prog.add("cycle", math.radians(-3.2), Z * math.radians(-3.2))
    assert prog.done(0.0) and prog.remaining_rad > 0.0


def test_regrasps_that_undo_the_cycles_stall_the_rotation() -> None:
    """About +z the squeeze of each regrasp turns the object back (lock-step: ~-1.1° per
    regrasp against ~+1.1° per cycle, both from the motor angles)."""
    prog = RotationProgress(Z, math.radians(20.0))
    prog.remaining_at_start.append(abs(prog.remaining_rad))
    prog.add("cycle", math.radians(1.2), Z * math.radians(1.1))
    assert not prog.stalled()
    prog.add("regrasp", 0.0, Z * math.radians(-1.0))
    assert not prog.stalled()          # still 0.1° nearer than at the cycle's start
    prog.remaining_at_start.append(abs(prog.remaining_rad))
    prog.add("cycle", math.radians(1.2), Z * math.radians(1.1))
    prog.add("regrasp", 0.0, Z * math.radians(-1.2))
    assert prog.stalled()


def test_an_unestimated_regrasp_is_named_in_the_summary() -> None:
    prog = RotationProgress(Z, math.radians(10.0))
    prog.add("cycle", math.radians(5.0), None)
    prog.add("regrasp", 0.0, None)
    assert math.degrees(prog.rotated_rad) == pytest.approx(5.0)
    assert "1 not estimated" in prog.summary()


def test_the_turn_estimate_inverts_the_plans_goals() -> None:
    """The motor increments a compliant plan asks for (A⁻¹ r) give back r."""
    model = SrrsModel(compliance=GraspCompliance(4.0, 5.0, 3.0))
    grasp = SrrsGrasp.from_motor_angles(model.design, np.zeros(3))
    resp = model.response(grasp)
    assert resp is not None
    want = np.radians([1.0, -0.5, 2.0])
    dtheta = resp.goals_for(want)
    got = estimated_turn(model, grasp, np.eye(3), np.zeros(3), dtheta)
    assert got == pytest.approx(want, abs=1e-9)
    assert estimated_turn(SrrsModel(), grasp, np.eye(3), np.zeros(3), dtheta) is None
    assert estimated_turn(model, grasp, np.eye(3), np.zeros(3),
                          np.array([np.nan, 0.0, 0.0])) is None
