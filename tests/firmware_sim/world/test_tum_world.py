"""The TUM world (seeds/004): its finger linkage against handctl's, and grasps driven by the
simulator's own hydraulic drive plants (motor + rack + 4 m hose + finger cylinder)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from firmware_sim.devices.hydraulic.plant import DrivePlant
from firmware_sim.world.base import G_M_S2
from firmware_sim.world.tum import TumWorld, default_nodes
from firmware_sim.world.tum_finger import TumLinkage
from firmware_sim.world.tum_params import TumParams
from handctl.kinematics.tum_finger import FingerAngles, TumFinger, TumFingerGeometry

#: drive pressures the grasp is closed to (the plants' limit is 40 bar)
BASIC_BAR, MIDDLE_BAR = 8.0, 12.0
#: the seed's cuboid section, long enough that the fingers touch only its sides
BAR = "box:15x25x80mm"


def _geometry(p: TumParams) -> TumFingerGeometry:
    f = p.finger
    return TumFingerGeometry(
        lever_height_m=f.h, lever_offset_m=f.b, base_distance_m=f.a, crank_base_m=f.e,
        crank_radius_m=f.r, crank_phase_rad=f.gamma0, tip_coupling=f.kappa,
        proximal_m=f.links[0], middle_m=f.links[1], distal_m=f.links[2],
        flexion_range_rad=f.flexion_limits, abduction_range_rad=f.abduction_limits,
        middle_range_rad=f.middle_limits)


def test_the_linkage_matches_the_controllers_finger_model() -> None:
    """Independent formulations of seeds/004 Fig. 6.5: the world reduces the two basic
    cylinders to one equation in φ1, handctl runs a 2×2 Newton on the lengths. Over random
    poses (the world warm-started from the previous, unrelated one) angles agree to 1e-12
    rad, cylinder Jacobians to 1e-12, fingertips to 1e-9 m."""
    p = TumParams.load()
    controller = TumFinger(_geometry(p))
    world = TumLinkage(p.finger)
    n1, n2, n3 = p.finger.neutral_piston
    rng = np.random.default_rng(11)
    for _ in range(500):
        angles = (rng.uniform(*p.finger.flexion_limits), rng.uniform(*p.finger.abduction_limits),
                  rng.uniform(*p.finger.middle_limits))
        x1, x2, x3 = controller.strokes_for(*angles)
        got = world.solve(x1 + n1, x2 + n2, x3 + n3)
        assert got == pytest.approx(angles, abs=1e-12)
        j = world.jacobian()
        jc = controller.basic_jacobian(angles[0], angles[1])
        assert j[:4] == pytest.approx((jc[0, 0], jc[0, 1], jc[1, 0], jc[1, 1]), abs=1e-12)
        assert j[4] == pytest.approx(controller.middle_lever_m(angles[2]), abs=1e-12)
        tip = controller.fingertip_m(FingerAngles(*angles, p.finger.kappa * angles[2]))
        assert world.chain()[-1] == pytest.approx(tuple(tip), abs=1e-9)


def test_piston_loads_do_the_work_of_the_joint_torques() -> None:
    """Virtual work: Σ F_res·δx = −τ·δq for joint torques τ (the coupled tip included)."""
    p = TumParams.load()
    lk = TumLinkage(p.finger)
    lk.solve(0.004, 0.003, 0.003)
    q0 = (lk.flexion, lk.abduction, lk.middle)
    tau = (0.05, -0.02, 0.03)
    loads = lk.piston_loads(tau)
    h = 1e-7
    for k in range(3):
        dq = [0.0, 0.0, 0.0]
        dq[k] = h
        a = lk.lengths(*(q + d for q, d in zip(q0, dq, strict=True)))
        b = lk.lengths(*(q - d for q, d in zip(q0, dq, strict=True)))
        work = sum(f * (la - lb) for f, la, lb in zip(loads, a, b, strict=True))
        assert work == pytest.approx(-tau[k] * 2 * h, rel=1e-6)


def _wall(stiffness_n_per_m: float) -> float:
    """Peak-to-peak piston motion (m) over the last 0.2 s of a plant pushing into a wall of
    this stiffness whose force comes back one plant step late, as the world's does."""
    plant = DrivePlant(seed=1)
    plant.set_contact(None)
    plant.pressure_noise_bar = 0.0
    wall = 0.005
    trace = []
    for n in range(2000):
        plant.set_motor(0.01 if n < 1500 else 0.0)
        plant.external_force_n = stiffness_n_per_m * max(0.0, plant.x_f_m - wall)
        plant.step(1e-3)
        trace.append(plant.x_f_m)
    return max(trace[-200:]) - min(trace[-200:])


def test_the_pads_seen_from_a_piston_stay_below_what_the_plant_coupling_tolerates() -> None:
    """A fingertip pad of stiffness k acts on the middle piston as k·(dtip/dx3)²; with the
    stiffest lever of the working range that must stay below the wall stiffness at which a
    real drive plant, fed the force one step late, still settles (docs/world_tum.md)."""
    p = TumParams.load()
    lk = TumLinkage(p.finger)
    worst = 0.0
    n1, n2, n3 = p.finger.neutral_piston
    for x3 in np.linspace(0.0005, 0.008, 16):
        lk.solve(n1 + 0.003, n2 + 0.003, n3 + x3)
        tip0 = np.array(lk.chain()[-1])
        lk.solve(n1 + 0.003, n2 + 0.003, n3 + x3 + 1e-6)
        lever = float(np.linalg.norm(np.array(lk.chain()[-1]) - tip0)) / 1e-6
        worst = max(worst, p.k_n * lever ** 2)
    assert worst < 1e6
    assert _wall(worst) < 1e-6                       # settles
    assert _wall(3e6) > 1e-4                         # a stiffer pad would ring


class Hand:
    """Twelve drive plants and the world in lock-step, 1 ms plant steps."""

    def __init__(self, spec: str = "default") -> None:
        self.world = TumWorld(object_spec=spec)
        self.plants = {n: DrivePlant(seed=n) for n in self.world.nodes}
        for pl in self.plants.values():
            pl.set_contact(None)  # no bending bar: the fingers press on the object
            pl.pressure_noise_bar = 0.0

    def run(self, seconds: float, opening: tuple[int, ...] = ()) -> None:
        """Close every drive to its pressure (rack at up to 2-4 mm/s), except the fingers
        in ``opening``, whose racks retract."""
        for _ in range(round(seconds / 1e-3)):
            for n, pl in self.plants.items():
                finger, cyl = self.world.nodes[n]
                limit = MIDDLE_BAR if cyl == "middle" else BASIC_BAR
                speed = 0.004 if cyl == "middle" else 0.002
                pl.set_motor(-0.004 if finger in opening
                             else speed if pl.pressure_bar < limit else 0.0)
            loads = self.world.step(1e-3, {n: (pl.x_f_m, pl.v_f_m_s)
                                           for n, pl in self.plants.items()})
            for n, pl in self.plants.items():
                pl.external_force_n = loads[n]
                pl.step(1e-3)

    def normal_by_finger(self) -> dict[int, float]:
        out: dict[int, float] = {}
        for c in self.world.truth()["contacts"]:
            out[c["finger"]] = out.get(c["finger"], 0.0) + c["normal_n"]
        return out


def test_four_fingers_grasp_and_hold_the_seeds_cuboid() -> None:
    """seeds/004 §6.4: the 195 g, 15×25×40 mm cuboid held against gravity. The drives stall on
    it (pistons stop, pressure at the target) and the object hangs in the fingers."""
    hand = Hand()
    # closed and still by ~1.0 s, let go ~0.3 s later, the support gone 0.2 s after that
    # (the fingers stand 50 mm off the axis: 5-8° of flexion before the tips touch)
    hand.run(2.0)
    w = hand.world
    assert not w.supported and not w.dropped
    assert set(hand.normal_by_finger()) == {1, 2, 3, 4}
    for pl in hand.plants.values():
        assert abs(pl.v_f_m_s) < 1e-4
    # static balance: the fingers' forces carry the weight (object at rest)
    t = w.truth()
    assert np.linalg.norm(t["object"]["velocity_m_s"]) < 1e-3
    # the drives feel the grasp: every piston is loaded, resisting extension
    assert all(load > 0.0 for load in w.loads_n.values())


def test_the_force_coupling_with_the_drive_plants_is_steady() -> None:
    """The piston forces come back from the world one plant step late; at a hold they must
    settle, not ring (docs/world_tum.md: contact stiffness and object-side damping)."""
    hand = Hand()
    hand.run(1.8)   # held, let go and settled (see the test above)
    trace = []
    for _ in range(200):
        hand.run(1e-3)
        trace.append((hand.plants[3].x_f_m, hand.world.loads_n[3]))
    x = [a for a, _ in trace]
    f = [b for _, b in trace]
    assert max(x) - min(x) < 1e-6
    assert max(f) - min(f) < 0.01 * max(abs(v) for v in f)


def test_an_opposed_pair_holds_while_the_other_pair_regrasps() -> None:
    """Fig. 6.10-style finger pattern: fingers 1 and 3 open; the opposed fingers 2 and 4 keep
    the cuboid by friction, since μ·(N2 + N4) exceeds its weight."""
    hand = Hand()
    hand.run(1.2)
    hand.run(0.8, opening=(0, 2))
    w = hand.world
    n = hand.normal_by_finger()
    assert set(n) == {2, 4}
    assert not w.dropped
    assert w.mu * (n[2] + n[4]) > w.body.mass_kg * G_M_S2


def test_too_heavy_an_object_slides_out_at_mu_times_the_normal_forces() -> None:
    """Palm down, a bar longer than the fingers' reach is touched on its side faces only
    (horizontal normals): it hangs on friction alone and holds while m g ≤ μ ΣN. ΣN from a
    light grasp; 0.5× and 2× the mass that friction can carry."""
    light = Hand(BAR + ",m=0.05kg")
    light.run(1.5)
    normals_z = [abs(next(pc.nz for f in light.world.fingers for pc in f.contacts
                          if pc.label == c["point"])) for c in light.world.truth()["contacts"]]
    assert max(normals_z) < 0.05
    m_crit = light.world.mu * sum(light.normal_by_finger().values()) / G_M_S2
    assert m_crit > 0.3
    for factor, drops in ((0.5, False), (2.0, True)):
        hand = Hand(f"{BAR},m={factor * m_crit}kg")
        hand.run(2.0)
        assert hand.world.dropped is drops, factor


def test_an_object_too_large_for_the_open_hand_is_not_grasped() -> None:
    hand = Hand("box:100x100x40mm")
    assert "too large" in hand.world.placement
    hand.run(1.5)
    t = hand.world.truth()
    assert t["object"]["supported"]          # never let go: the fingers close beside it
    assert len({c["finger"] for c in t["contacts"]}) < 3


def test_truth_is_json_and_bad_nodes_are_refused() -> None:
    json.dumps(TumWorld().truth())
    nodes = default_nodes()
    nodes[13] = nodes.pop(12)  # renumbering is fine
    TumWorld(drive_nodes=nodes)
    nodes[12] = nodes[13]      # two nodes for one cylinder is not
    with pytest.raises(ValueError, match="one-to-one"):
        TumWorld(drive_nodes=nodes)
    assert math.isfinite(TumWorld().step(1e-3, {n: (0.002, 0.0) for n in range(1, 13)})[1])
