"""The 3-RRS world's socket (backdoor ``catch``) and its softness about the palm normal,
stepped directly (motor angles prescribed, no servo)."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from firmware_sim.world.srrs import SrrsWorld
from handctl.hands.srrs_model import SrrsModel
from handctl.kinematics.srrs import hand_inverse, rotation_matrix

DT = 1e-3


def _step(world: SrrsWorld, theta: np.ndarray, rate: np.ndarray | None = None) -> None:
    p = world.params
    r = np.zeros(3) if rate is None else rate
    world.step(DT, {i + 1: p.shaft_home_rad + float(theta[i]) for i in range(3)},
               {i + 1: float(r[i]) for i in range(3)})


def _close(world: SrrsWorld, theta: np.ndarray, force_n: float = 6.0) -> np.ndarray:
    """Close each finger at 0.5 rad/s until it presses ``force_n``; hold still after."""
    for _ in range(4000):
        pressing = [pad.active and pad.normal_n >= force_n for pad in world.pads]
        rate = np.array([0.0 if f else 0.5 for f in pressing])
        theta = theta + rate * DT
        _step(world, theta, rate)
        if all(pressing):
            break
    return theta


def test_a_caught_object_is_let_go_once_the_regrasp_has_settled() -> None:
    world = SrrsWorld()
    theta = _close(world, np.full(3, world.params.open_theta1_rad))
    for _ in range(600):
        _step(world, theta)
    assert world.phase == "released"
    assert world.catch() == "placed"
    opened = np.full(3, world.params.open_theta1_rad)
    for _ in range(300):
        _step(world, opened)
    assert world.phase == "placed" and not any(p.active for p in world.pads)
    theta = _close(world, opened)
    assert world.phase == "placed"            # pressing, not yet still long enough
    for _ in range(int(world.params.lift_after_s / DT) - 20):
        _step(world, theta)
    assert world.phase == "placed"
    for _ in range(60):
        _step(world, theta)
    assert world.phase == "released"


def test_about_the_palm_normal_the_rigid_ik_reaches_a_third_without_slipping() -> None:
    """docs/hand_sequences.md: motors prescribed at the rigid IK's angles for 10° about z
    turn the object ~3° about z, no contact slips; about x they turn it nearly 10°."""
    out = {}
    for name, axis in (("z", np.array([0.0, 0.0, 1.0])), ("x", np.array([1.0, 0.0, 0.0]))):
        world = SrrsWorld()
        theta = _close(world, np.full(3, world.params.open_theta1_rad))
        for _ in range(600):
            _step(world, theta)
        r0 = np.array(world.truth()["object"]["rotation"])
        model = SrrsModel()
        contacts = np.asarray(model.grasp(theta).contacts_mm)
        end, _ = hand_inverse(model.design, contacts, rotation_matrix(axis, math.radians(10)),
                              theta)
        for k in range(1, 1001):                 # 1 s along a straight line
            _step(world, theta + (end - theta) * k / 1000, (end - theta))
        for _ in range(500):
            _step(world, end)
        truth = world.truth()
        assert truth["object"]["phase"] == "released"
        assert all(c["slip_m"] == 0.0 for c in truth["contacts"]), truth["contacts"]
        turned = Rotation.from_matrix(np.array(truth["object"]["rotation"]) @ r0.T).as_rotvec()
        out[name] = math.degrees(float(axis @ turned))
    assert 2.0 < out["z"] < 5.0, out
    assert out["x"] > 8.5, out


def test_a_dropped_object_is_placed_again_where_it_was_first_put() -> None:
    """Backdoor ``place``: the operator puts a dropped object back (an unattended soak's
    way on after a drop); an object that is not dropped is left alone."""
    world = SrrsWorld()
    home = tuple(world.rigid.pos) if world.rigid is not None else None
    assert world.place_again() == "placed" and world.rigid is not None
    assert tuple(world.rigid.pos) == home              # placed: nothing changed
    theta = _close(world, np.full(3, world.params.open_theta1_rad))
    for _ in range(600):
        _step(world, theta)
    assert world.phase == "released"
    assert world.place_again() == "released"           # held by the fingers: left alone
    opened = np.full(3, world.params.open_theta1_rad)
    for _ in range(600):                                # the hand opens: the object falls
        _step(world, opened)
    assert world.phase == "dropped"
    ops = world.backdoor_ops()
    assert ops["place"]({})["phase"] == "placed"
    assert world.rigid is not None and home is not None
    assert np.allclose(world.rigid.pos, home, atol=1e-9)
    assert any(e["kind"] == "placed_again" for e in world.truth()["events"])
    theta = _close(world, opened)                       # and the hand can grasp it again
    for _ in range(600):
        _step(world, theta)
    assert world.phase == "released" and all(pad.active for pad in world.pads)
