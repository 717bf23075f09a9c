"""The RUTH world (seeds/003) with real simulated MX-64 servos stepped in lock-step.

Expected values come from physics computed here (springs and tendon in series,
the servo's torque balance, Coulomb's μ·N) or from handctl's independent
closed-form kinematics, not from the world's own code.
"""

from __future__ import annotations

import json
import math

import pytest

from firmware_sim.devices.dynamixel.models import servo_model
from firmware_sim.world.base import G_M_S2, RealismError
from firmware_sim.world.ruth import RuthWorld
from firmware_sim.world.ruth_params import RuthParams
from handctl.kinematics import five_bar

MX64 = 311
GOAL_CURRENT = 200                      # × 3.36 mA
CURRENT_UNIT_A = 0.00336
PULSE = 2 * math.pi / 4096
TALL = "cylinder:r=25mm,h=150mm"        # held by its side, like the seed's manipulation objects


def _start(lockstep, spec: str | None = "default", **kw):
    world = RuthWorld(object_spec=spec, **kw)
    rig = lockstep(world, MX64, [1, 2, 3])
    for i in (1, 2):
        rig.set(i, Profile_Velocity=30, Torque_Enable=1)
    # current-based position for the tendon; Overload off the shutdown mask, as for any
    # current-limited grasp (a held stall is intended)
    rig.set(3, Shutdown=0x14, Operating_Mode=5, Goal_Current=GOAL_CURRENT, Torque_Enable=1)
    return world, rig


def _close(rig, seconds: float = 1.5) -> None:
    rig.set(3, Goal_Position=round((math.pi + 2.0) / PULSE))  # far beyond any contact
    rig.run(seconds)


def _palm(rig, theta1_deg: float, theta2_deg: float, seconds: float = 2.0,
          profile: int = 30) -> None:
    p = RuthParams.load()
    for sid, th, k in ((1, theta1_deg, 0), (2, theta2_deg, 1)):
        shaft = math.radians(th) / p.direction[k] + p.shaft_zero_rad[k]
        rig.set(sid, Profile_Velocity=profile, Goal_Position=round(shaft / PULSE))
    rig.run(seconds)


def _sum_normal(world: RuthWorld) -> float:
    return sum(c["normal_n"] for c in world.truth()["contacts"])


def test_free_fingers_close_as_springs_and_tendon_in_series(lockstep) -> None:
    """No object: every finger settles where Δθ_j = r_j T / k_j with
    T = k_t (s − slack) / (1 + k_t Σ r_j²/k_j) (tendon and joint springs in series)."""
    world, rig = _start(lockstep, None)
    p = world.params.finger
    rig.set(3, Goal_Position=round((math.pi + 0.6) / PULSE))
    rig.run(1.5)
    stroke = world.truth()["mechanism"]["tendon_stroke_m"]
    compliance = p.arm_p_m ** 2 / p.k_p + p.arm_d_m ** 2 / p.k_d
    tension = p.k_tendon * (stroke - p.slack_m) / (1.0 + p.k_tendon * compliance)
    for f in world.truth()["mechanism"]["fingers"]:
        assert f["tension_n"] == pytest.approx(tension, rel=1e-6)
        assert f["proximal_rad"] - p.rest_p_rad == pytest.approx(p.arm_p_m * tension / p.k_p,
                                                                rel=1e-6)
        assert f["distal_rad"] - p.rest_d_rad == pytest.approx(p.arm_d_m * tension / p.k_d,
                                                              rel=1e-6)


def test_closing_on_the_object_stalls_with_the_goal_current(lockstep) -> None:
    """The tendon shaft stops against the object while its goal lies far beyond; the motor
    then holds at the current its Goal Current allows, and that torque is what the world's
    load asks for (within the gear train's static friction)."""
    world, rig = _start(lockstep)
    _close(rig)
    servo = rig.servos[3]
    angles = []
    rig.run(0.3, lambda r: angles.append(r.angle(3)))
    assert max(angles) - min(angles) < 0.01
    assert servo.motor.current_a == pytest.approx(GOAL_CURRENT * CURRENT_UNIT_A, rel=0.01)
    motor = servo_model(MX64).motor
    tau_m = motor.torque_constant_nm_per_a * servo.motor.current_a
    friction = motor.friction_budget_nm(0.0, tau_m)  # breakaway, motors.toml
    assert abs(tau_m + rig.loads[3]) < friction
    points = {c["point"] for c in world.truth()["contacts"]}
    assert {"P2.tip", "P3.tip", "P4.tip"} <= points
    kinds = [e["kind"] for e in world.truth()["events"]]
    assert "contact" in kinds and "lift" in kinds


def test_moving_the_palm_carries_the_object_with_the_centroid(lockstep) -> None:
    """After lift the object follows the map pose of handctl's closed-form five-bar (seed
    eqs. 1-4): centre with the centroid of P2 P3 P4, yaw with the angle φ of P2→P4.
    Stated tolerance over the central workspace (|P2P4| from 53 to 87 mm): 6 mm, 0.5°."""
    world, rig = _start(lockstep, TALL)
    _close(rig)
    assert not world.supported
    grip = world.truth()["object"]
    home = five_bar.forward_kinematics(math.pi / 2, math.pi / 2)
    offset = [grip["position_m"][k] * 1e3 - home.centroid_mm[k] for k in range(2)]
    for th1, th2 in ((70, 70), (110, 110), (110, 70), (70, 110), (95, 80), (90, 90)):
        _palm(rig, th1, th2)
        t = world.truth()
        mech = t["mechanism"]
        pose = five_bar.forward_kinematics(mech["theta1_rad"], mech["theta2_rad"])
        assert mech["theta1_rad"] == pytest.approx(math.radians(th1), abs=0.01)
        error = math.dist([t["object"]["position_m"][k] * 1e3 - offset[k] for k in range(2)],
                          pose.centroid_mm)
        assert error < 6.0, (th1, th2, error)
        turn = t["object"]["yaw_rad"] - grip["yaw_rad"]
        assert math.degrees(abs(turn - (pose.phi_rad - home.phi_rad))) < 0.5
        assert not t["object"]["dropped"]


def test_too_heavy_an_object_slides_out_at_mu_times_the_normal_forces(lockstep) -> None:
    """A cylinder's weight hangs on friction alone (its normals are horizontal): it holds
    while m g ≤ μ ΣN. ΣN is measured on a light grasp; 0.6× and 1.4× that mass are tried."""
    world, rig = _start(lockstep, TALL + ",m=0.05kg")
    _close(rig)
    m_crit = world.mu * _sum_normal(world) / G_M_S2
    assert m_crit > 0.2
    for factor, drops in ((0.6, False), (1.4, True)):
        world, rig = _start(lockstep, f"{TALL},m={factor * m_crit}kg")
        _close(rig, 2.5)
        assert world.dropped is drops, factor
        if drops:
            assert [e for e in world.truth()["events"] if e["kind"] == "drop"]


def test_a_fast_palm_move_slips_a_load_that_a_slow_move_keeps(lockstep) -> None:
    """At 80 % of the friction-limited mass, the inertial force of a fast reconfiguration
    takes the contacts past μN; the same path slowly does not."""
    world, rig = _start(lockstep, TALL + ",m=0.05kg")
    _close(rig)
    m = 0.8 * world.mu * _sum_normal(world) / G_M_S2
    slid = {}
    for profile in (20, 0):  # Profile Velocity 20 (0.46 rpm units) vs no profile: full speed
        world, rig = _start(lockstep, f"{TALL},m={m}kg")
        _close(rig)
        z0 = world.pos[2]
        for _ in range(2):
            _palm(rig, 120, 120, 0.6, profile)
            _palm(rig, 60, 60, 0.6, profile)
        slid[profile] = world.pos[2] - z0
    assert abs(slid[20]) < 0.5e-3
    assert slid[0] > 3e-3  # slid away from the palm, with gravity


def test_opening_the_palm_too_far_drops_the_object(lockstep) -> None:
    """Rotating the motors outwards (towards the T-shape) moves P2 and P4 apart: their
    fingertips are dragged round the object until the tangential force reaches μN (they
    slip), and a little further they slide off and the object drops.

    Where it drops depends on the tendon's tension, which the MX-64's gear friction
    (motors.toml, Rhoban/bam) sets: closing at speed onto the object locks in a
    tension above the motor's own torque (static friction keeps the shaft from
    backing off; 1.63 N·m against k_t·i = 1.43 N·m here), so the grip holds to a
    smaller opening (25°) than with Coulomb friction only (40°)."""
    world, rig = _start(lockstep, TALL)
    _close(rig)
    at_limit = []
    for opening in (80, 70, 60, 50, 45, 40, 35, 30, 25, 20):
        before = world.truth()["contacts"]
        _palm(rig, 180 - opening, opening, 1.5)
        if world.dropped:
            break
        side = [c for c in world.truth()["contacts"] if c["point"] in ("P2.tip", "P4.tip")]
        at_limit.append(all(c["tangential_n"] >= 0.99 * world.mu * c["normal_n"] for c in side))
    assert world.dropped
    assert 20 <= opening <= 50
    assert not at_limit[0]  # the first, small opening is held with margin
    assert at_limit[-1]     # just before the drop the side fingertips were slipping
    assert {c["point"] for c in before} >= {"P2.tip", "P3.tip", "P4.tip"}


def test_an_object_too_large_for_the_open_hand_is_not_grasped(lockstep) -> None:
    world, rig = _start(lockstep, "cylinder:r=45mm,h=150mm")
    assert "too large" in world.placement
    _close(rig)
    t = world.truth()
    assert t["contacts"] == []
    assert t["object"]["supported"]  # never lifted: the hand closed over its end


@pytest.mark.parametrize("mu", [1.0, 0.5, 0.3])
def test_a_sphere_holds_while_its_contacts_stay_within_the_friction_cone(lockstep, mu) -> None:
    """Sphere, palm down, placed 25 mm farther out (the seed's z offset): the fingertips
    touch it at an elevation α above its equator (towards the palm), which pushes it out of
    the hand. Three equal contacts hold it iff tan α + W/(3 N cos α) ≤ μ (force balance
    along the axis with |f_t| ≤ μN), evaluated on the grasp just before lift; the seed's
    small spheres fell with the z offset for this reason (§5.1)."""
    world, rig = _start(lockstep, f"sphere:r=30mm,mu={mu}", offset_m=(0.0, 0.0, 0.025))
    before: list[dict] = []

    def watch(_rig) -> None:
        if world.supported:
            before[:] = [world.truth()]

    rig.set(3, Goal_Position=round((math.pi + 2.0) / PULSE))
    rig.run(2.0, watch)
    assert not world.supported
    t = before[0]
    centre = t["object"]["position_m"]
    tips = [c for c in t["contacts"] if c["point"].endswith("tip")]
    assert len(tips) == 3
    alpha = sum(math.atan2(centre[2] - c["position_m"][2],
                           math.dist(c["position_m"][:2], centre[:2])) for c in tips) / 3
    n = sum(c["normal_n"] for c in tips) / 3
    assert math.radians(10) < alpha < math.radians(30)  # above the equator
    weight = world.body.mass_kg * G_M_S2
    holds = math.tan(alpha) + weight / (3 * n * math.cos(alpha)) <= mu
    assert world.dropped is not holds, (mu, math.degrees(alpha))


def test_backlash_realism_plays_half_the_mx64_backlash_each_way(lockstep) -> None:
    p = RuthParams.load()
    assert p.backlash_rad == pytest.approx(math.radians(20 / 60))  # 20 arcmin
    world, rig = _start(lockstep, None, realism="backlash")
    _palm(rig, 100, 90, 1.0)
    lag_up = rig.angle(1) - p.shaft_zero_rad[0] - world.truth()["mechanism"]["theta1_rad"]
    _palm(rig, 95, 90, 1.0)
    lag_down = rig.angle(1) - p.shaft_zero_rad[0] - world.truth()["mechanism"]["theta1_rad"]
    assert lag_up == pytest.approx(p.backlash_rad / 2, abs=1e-6)
    assert lag_down == pytest.approx(-p.backlash_rad / 2, abs=1e-6)


def test_y_offset_realism_moves_the_object_towards_p3_on_a_wide_palm(lockstep) -> None:
    """Tension-balanced fingers push the object off the centroid along the P3 finger's
    line: towards P3 on a wide triangle, as seed §5.2 reports (5-15 mm); the default
    (fixed tendon lengths) stays closer at the same pose."""
    offsets = {}
    for realism in (None, "y_offset"):
        world, rig = _start(lockstep, TALL, realism=realism)
        _close(rig)
        _palm(rig, 130, 60, 2.5)
        t = world.truth()
        mech = t["mechanism"]
        p2, p3, p4 = (mech[k] for k in ("P2_m", "P3_m", "P4_m"))
        mid = [(a + b) / 2 for a, b in zip(p2, p4, strict=True)]
        axis = [p3[k] - mid[k] for k in range(2)]
        norm = math.hypot(*axis)
        d = [t["object"]["position_m"][k] - mech["centroid_m"][k] for k in range(2)]
        offsets[realism] = (d[0] * axis[0] + d[1] * axis[1]) / norm
    assert 3e-3 < offsets["y_offset"] < 15e-3


def test_truth_is_json_and_bad_settings_are_refused() -> None:
    world = RuthWorld()
    json.dumps(world.truth())
    with pytest.raises(RealismError, match=r"'wobble'.*backlash, y_offset"):
        RuthWorld(realism="wobble")
    with pytest.raises(ValueError, match="servo_ids"):
        RuthWorld(servo_ids={"theta1": 1, "theta2": 1, "tendon": 3})
    with pytest.raises(ValueError, match="dt_s"):
        world.step(0.0, {1: 0.0, 2: 0.0, 3: 0.0}, {})
