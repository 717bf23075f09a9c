"""The compliant grasp's statics (handctl.kinematics.srrs_compliance) against the rigid
kinematics and its own equilibrium conditions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from handctl.grasp.srrs_grasp import grasp_matrix
from handctl.hands.srrs import load_profile
from handctl.hands.srrs_model import SrrsModel
from handctl.kinematics.srrs import hand_inverse, r2_axes, rotation_matrix
from handctl.kinematics.srrs_compliance import GraspCompliance, cone_margins, grasp_response

#: motor angles of a held grasp of the design sphere in the simulated world, rad
GRASP_THETA = np.radians([1.76, 1.32, -0.79])


def _response(stiffness: GraspCompliance):
    model = SrrsModel()
    grasp = model.grasp(GRASP_THETA)
    tips, normals, _ = model.contacts(grasp)
    beta = np.asarray(model.design.beta_init_rad)
    return model, grasp, grasp_response(model.design, tips, GRASP_THETA, beta, normals,
                                        stiffness)


def test_with_stiff_pads_and_weak_springs_the_goals_are_the_rigid_ik():
    """The rigid limit: the compliant goals for a small rotation equal the rigid IK's."""
    model, grasp, resp = _response(GraspCompliance(1e-6, 1e6, 1e6))
    for axis in np.eye(3):
        rot = rotation_matrix(axis, 1e-4)
        theta, _ = hand_inverse(model.design, np.asarray(grasp.contacts_mm), rot, GRASP_THETA)
        np.testing.assert_allclose(resp.goals_for(axis * 1e-4), theta - GRASP_THETA,
                                   rtol=1e-3, atol=1e-9)


def test_the_force_increments_are_in_equilibrium_on_the_object_and_the_r2_joints():
    """Σ Δf = 0 and Σ P × Δf = 0 (the object's weight is unchanged), and each R2 spring
    carries the moment about w of the force the object puts on its finger (−Δf):
    w·(P × −Δf) = k_β Δβ."""
    stiff = GraspCompliance(4.0, 5.0, 3.0, 19.6)
    model, grasp, resp = _response(stiff)
    tips = np.asarray(grasp.contacts_mm)
    w = r2_axes(model.design, GRASP_THETA)
    goals = np.radians([1.0, -0.5, 0.3])
    df = resp.force_change(goals)
    np.testing.assert_allclose(grasp_matrix(tips) @ df.reshape(9), 0.0, atol=1e-6)
    moment = np.einsum("ik,ik->i", w, np.cross(tips, -df))
    np.testing.assert_allclose(moment, stiff.r2_spring_nm_per_rad * 1e3 * (resp.beta @ goals),
                               rtol=1e-6, atol=1e-6)


def test_the_palm_normal_is_the_weak_direction_of_the_home_grasp():
    """The profile's stiffnesses: the rigid IK's goals for 10° about x turn the object
    nearly as far, those for 10° about z about a third (docs/hand_sequences.md)."""
    model = load_profile("configs/srrs.toml").model
    grasp = model.grasp(GRASP_THETA)
    resp = model.response(grasp)
    assert resp is not None
    reached = {}
    for name, axis in (("x", np.array([1.0, 0, 0])), ("z", np.array([0, 0, 1.0]))):
        theta, _ = hand_inverse(model.design, np.asarray(grasp.contacts_mm),
                                rotation_matrix(axis, math.radians(10.0)), GRASP_THETA)
        reached[name] = float(axis @ resp.rotation @ (theta - GRASP_THETA)) / math.radians(10)
    assert reached["x"] > 0.9
    assert 0.15 < reached["z"] < 0.5


def test_a_turn_about_plus_z_unloads_the_contacts_and_about_minus_z_loads_them():
    model = load_profile("configs/srrs.toml").model
    grasp = model.grasp(GRASP_THETA)
    resp = model.response(grasp)
    assert resp is not None
    for sign in (1.0, -1.0):
        df = resp.force_change(resp.goals_for([0.0, 0.0, sign * math.radians(1.0)]))
        fn, _ = cone_margins(df, resp.normals, 1.0)
        assert np.all(np.sign(fn) == -sign), fn


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan])
def test_stiffnesses_must_be_positive(bad):
    with pytest.raises(ValueError, match="must be positive"):
        GraspCompliance(bad, 5.0, 3.0)
