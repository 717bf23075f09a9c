"""Controller-side mechanism model of the 3-RRS spherical hand (seed 002), for its supervisor.

Pure, over :mod:`handctl.kinematics.srrs` (design, leg IK/FK),
:mod:`handctl.manipulation.srrs_rotation` (the grasp's contact triangle and
open-loop rotation plans) and :mod:`handctl.grasp.srrs_grasp` (the augmented
grasp matrix of seed 002 eq. 2 and its friction-cone test).
``handctl.hands.srrs`` attaches an :class:`SrrsModel` as ``Hand.model``.

Joint conventions: joint ``finger{i}`` (servo i, current-based position
mode) reads ``θ1 + motor_offsets_rad[i]``, θ1 the R1 angle of seed 002 Fig.
2 relative to the design's home (θ1 = 0 holds the design object of diameter
R_sph; positive closes). ``open_rad`` and ``closed_rad`` bound the closing
travel in θ1.

The grasp check (seed 002 §III.A, §V.A): the R2 joints stay at β_init during
the grasp, so the contact triangle follows from the motor angles at contact
(:meth:`SrrsGrasp.from_motor_angles`). The object is taken as a sphere
whose centre is the triangle's centroid (the design object touches on its
equator), contact normals pointing at it. Tests: Edwards's stability
(seed 000, μ → ∞), finite-friction closure with ``mu`` (exact cones), and the
seed's own check — the contact forces of the augmented grasp matrix for the
object's weight and the actuators' grasp torque, each inside its friction
cone (μ_max = 1, seed 002 §III.A).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from handctl.grasp.friction_cone import closure_margin
from handctl.grasp.srrs_grasp import (
    MU_MAX,
    OBJECT_MASS_KG,
    friction_margin,
    frictionally_stable,
    solve_contact_forces,
    sphere_normals,
    weight_wrench,
)
from handctl.grasp.stability import contact_wrenches, is_stable
from handctl.hands.contacts import normalised
from handctl.kinematics.srrs import BETA_INIT_OPTIMAL_RAD, SrrsDesign, hand_inverse
from handctl.kinematics.srrs_compliance import GraspCompliance, GraspResponse, grasp_response
from handctl.manipulation.srrs_rotation import SrrsGrasp

FloatArray = npt.NDArray[np.float64]

#: XM430-W350 at 12 V: 4.1 N·m stall torque at 2.3 A stall current (ROBOTIS e-manual);
#: the linear ratio is an approximation of its torque-current curve
XM430_TORQUE_PER_AMP_NM = 4.1 / 2.3


@dataclass(frozen=True)
class FrictionConeResult:
    """Seed 002 eq. 2 at one grasp: contact forces (3 × 3, N), per-contact margins (N)."""

    stable: bool
    forces_n: FloatArray
    margins_n: FloatArray
    condition: float


@dataclass(frozen=True)
class SrrsModel:
    """The 3-RRS hand as the supervisor sees it (fields: see the module docstring)."""

    design: SrrsDesign = field(default_factory=lambda: SrrsDesign(
        beta_init_rad=BETA_INIT_OPTIMAL_RAD))
    #: joint position minus θ1 per finger, rad
    motor_offsets_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: θ1 of the open fingers before a grasp (assumption), rad
    open_rad: float = -0.35
    #: θ1 at the end of the closing travel, rad: 39°, inside the prototype's ~80° gear
    #: sector centred on home (seed 002 §V.A; configs/srrs.toml [grasp] closed_deg)
    closed_rad: float = 0.68
    #: finger torque per ampere of motor current (gear ratio 1 assumed), N·m/A
    torque_per_amp_nm: float = XM430_TORQUE_PER_AMP_NM
    #: static friction of the rubber pads (seed 002 §III.A: μ_max = 1)
    mu: float = MU_MAX
    #: object mass when a request gives none (the seed gives none), kg
    object_mass_kg: float = OBJECT_MASS_KG
    #: a rotation step closer than this to a Type-2 singularity is refused
    max_type2_condition: float = 1e3
    #: the held grasp's stiffnesses (R2 springs, pads, servo loop); None: the rotation's
    #: goals are the rigid IK's (:mod:`handctl.kinematics.srrs_compliance`)
    compliance: GraspCompliance | None = None

    def __post_init__(self) -> None:
        if not self.open_rad < self.closed_rad:
            raise ValueError("SrrsModel: open_rad must be smaller than closed_rad")
        for name in ("torque_per_amp_nm", "mu", "max_type2_condition"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SrrsModel.{name} must be positive, got {value!r}")

    def theta(self, positions_rad: npt.ArrayLike) -> FloatArray:
        """θ1 (3,) from the three joint positions."""
        return np.asarray(positions_rad, dtype=float) - np.asarray(self.motor_offsets_rad)

    def positions(self, theta1_rad: npt.ArrayLike) -> FloatArray:
        """Joint positions for θ1 (..., 3)."""
        return np.asarray(theta1_rad, dtype=float) + np.asarray(self.motor_offsets_rad)

    def grasp(self, positions_rad: npt.ArrayLike) -> SrrsGrasp:
        """The grasp held at these joint positions (contacts with R2 at β_init)."""
        return SrrsGrasp.from_motor_angles(self.design, self.theta(positions_rad))

    @staticmethod
    def contacts(grasp: SrrsGrasp) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Contact points (3 × 3, mm from O), inward normals, and the object centre."""
        tips = np.asarray(grasp.contacts_mm, dtype=float)
        centre = tips.mean(axis=0)
        return tips, sphere_normals(tips, centre), centre

    def edwards_stable(self, grasp: SrrsGrasp) -> bool:
        """Edwards's stability test on the contact triangle (μ → ∞)."""
        tips, normals, _ = self.contacts(grasp)
        return is_stable(*contact_wrenches(normalised(tips), normals))

    def closure_margin(self, grasp: SrrsGrasp) -> float:
        """Finite-friction closure margin t* with μ = ``mu`` (> 0: force closure)."""
        tips, normals, _ = self.contacts(grasp)
        return closure_margin(normalised(tips), normals, self.mu)

    def friction_cone(self, grasp: SrrsGrasp, current_a: float,
                      mass_kg: float | None = None) -> FrictionConeResult:
        """Seed 002 eq. 2: forces for the weight and the grasp torque, inside the cones?"""
        tips, normals, centre = self.contacts(grasp)
        mass = self.object_mass_kg if mass_kg is None else mass_kg
        torque = self.torque_per_amp_nm * current_a
        forces = solve_contact_forces(self.design, tips, weight_wrench(mass, centre), torque)
        stable = bool(frictionally_stable(forces, normals, self.mu))
        margins = friction_margin(forces.forces_n, normals, self.mu)
        return FrictionConeResult(stable, forces.forces_n, np.asarray(margins),
                                  float(forces.condition))

    def response(self, grasp: SrrsGrasp, rotation: npt.ArrayLike | None = None
                 ) -> GraspResponse | None:
        """The held grasp's linear response to goal increments (None without a
        ``compliance``), at the grasp turned by ``rotation`` (default: as grasped). The
        legs' angles there are the rigid IK's; R2 at the grasp is taken at β_init
        (seed 002 §V.A), the normals those of :meth:`contacts`."""
        if self.compliance is None:
            return None
        r = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
        tips, normals, _ = self.contacts(grasp)
        theta, beta = hand_inverse(self.design, tips, r, grasp.theta1_grasp_rad)
        # the supervisor makes the fingers reach their planned angles (it tracks them):
        # the servos enter as stiff
        stiff = dataclasses.replace(self.compliance, servo_nm_per_rad=math.inf)
        return grasp_response(self.design, tips @ r.T, theta, beta, normals @ r.T, stiff)

