"""Five-bar palm kinematics (seed 003) against independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from handctl.kinematics.five_bar import (
    RUTH_PALM,
    AssemblyError,
    FiveBarGeometry,
    JointLimitError,
    bilaterate,
    forward_kinematics,
    forward_kinematics_many,
    inverse_kinematics_p3,
    psi_of,
    solve_loop_closure,
    working_mode,
)

RNG = np.random.default_rng(20260312)


def random_inputs(count: int) -> np.ndarray:
    lo = np.array([RUTH_PALM.theta1_limits_rad[0], RUTH_PALM.theta2_limits_rad[0]])
    hi = np.array([RUTH_PALM.theta1_limits_rad[1], RUTH_PALM.theta2_limits_rad[1]])
    return lo + (hi - lo) * RNG.uniform(0.001, 0.999, size=(count, 2))


def test_bilateration_recovers_random_triangles_on_both_sides():
    pi = RNG.normal(size=(500, 2)) * 50
    pj = RNG.normal(size=(500, 2)) * 50
    pk = RNG.normal(size=(500, 2)) * 50
    for i in range(500):
        d_ik = float(np.linalg.norm(pk[i] - pi[i]))
        d_jk = float(np.linalg.norm(pk[i] - pj[i]))
        v, w = pj[i] - pi[i], pk[i] - pi[i]
        left = bool(v[0] * w[1] - v[1] * w[0] > 0)
        got, ok = bilaterate(pi[i], pj[i], d_ik, d_jk, left=left)
        assert ok
        np.testing.assert_allclose(got, pk[i], atol=1e-9)


def test_bilateration_reports_impossible_triangle():
    _, ok = bilaterate([0.0, 0.0], [150.0, 0.0], 70.0, 70.0)
    assert not ok


def test_fk_satisfies_link_lengths_and_left_branch():
    th = random_inputs(300)
    poses, joints, ok = forward_kinematics_many(th[:, 0], th[:, 1])
    assert ok.all()   # seed dimensions: every input pair in range assembles
    p2, p3, p4 = joints[:, 0], joints[:, 1], joints[:, 2]
    np.testing.assert_allclose(np.linalg.norm(p2, axis=1), 25.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(p4 - [70.0, 0.0], axis=1), 25.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(p3 - p2, axis=1), 70.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(p3 - p4, axis=1), 70.0, atol=1e-9)
    v, w = p4 - p2, p3 - p2
    assert np.all(v[:, 0] * w[:, 1] - v[:, 1] * w[:, 0] > 0)
    np.testing.assert_allclose(poses[:, :2], (p2 + p3 + p4) / 3, atol=1e-12)


def test_one_configuration_equals_the_array_form():
    # forward_kinematics computes on floats (the control loop's per-cycle pose); the array
    # form is what the map builder and the analyses use: they must agree
    th = random_inputs(500)
    poses, joints, ok = forward_kinematics_many(th[:, 0], th[:, 1])
    assert ok.all()
    for i, (t1, t2) in enumerate(th):
        one = forward_kinematics(float(t1), float(t2))
        got = np.concatenate([one.p2_mm, one.p3_mm, one.p4_mm, one.centroid_mm])
        want = np.concatenate([joints[i, 0], joints[i, 1], joints[i, 2], poses[i, :2]])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)
        assert one.phi_rad == pytest.approx(float(poses[i, 2]), abs=1e-13)


def test_equilateral_home_configuration():
    # θ1 = θ2 = 90°: P2 = (0, 25), P4 = (70, 25); P3 above the 70 mm base of an equilateral triangle
    pose = forward_kinematics(math.pi / 2, math.pi / 2)
    np.testing.assert_allclose(pose.p3_mm, [35.0, 25.0 + 70.0 * math.sqrt(3) / 2], atol=1e-9)
    assert pose.phi_rad == pytest.approx(0.0, abs=1e-12)


def test_ik_of_fk_is_identity():
    for t1, t2 in random_inputs(400):
        pose = forward_kinematics(float(t1), float(t2))
        mode = working_mode(pose)
        got = inverse_kinematics_p3(pose.p3_mm, *mode)
        assert got[0] == pytest.approx(t1, abs=1e-9)
        assert got[1] == pytest.approx(t2, abs=1e-9)


def test_closed_form_matches_numerical_loop_closure():
    for t1, t2 in random_inputs(200):
        exact = forward_kinematics(float(t1), float(t2))
        # warm start a few degrees off, as from the previous step of a motion
        guess = tuple(np.asarray(psi_of(exact)) + RNG.uniform(-0.1, 0.1, 2))
        num, _ = solve_loop_closure(float(t1), float(t2), guess)  # type: ignore[arg-type]
        np.testing.assert_allclose(num.p3_mm, exact.p3_mm, atol=1e-9)
        np.testing.assert_allclose(num.centroid_mm, exact.centroid_mm, atol=1e-9)
        assert num.phi_rad == pytest.approx(exact.phi_rad, abs=1e-12)


@pytest.mark.parametrize(("t1", "t2", "joint"), [(0.0, 1.0, "theta1"), (4.8, 1.0, "theta1"),
                                                 (1.0, -1.6, "theta2"), (1.0, math.pi, "theta2"),
                                                 (float("nan"), 1.0, "theta1")])
def test_limits_are_enforced(t1, t2, joint):
    with pytest.raises(JointLimitError, match=joint):
        forward_kinematics(t1, t2)


def test_assembly_error_names_distance():
    short = FiveBarGeometry(link2_mm=30.0, link3_mm=30.0)
    with pytest.raises(AssemblyError, match="outside the links' reach"):
        forward_kinematics(math.pi, 0.01, short)


def test_geometry_rejects_bad_lengths():
    with pytest.raises(ValueError, match="crank1_mm"):
        FiveBarGeometry(crank1_mm=-1.0)
