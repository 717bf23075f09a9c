"""The 3-RRS hand's compliant grasp: what motor goals turn a held object by (seed 002 §IV-V).

Why: the rigid open-loop IK (:mod:`handctl.kinematics.srrs`) assumes the R2
joints follow passively and the contacts are rigid. The hand has R2 return
springs (seed 002 §IV: "large spring forces could prevent the R2 joint from
rotating and cause fingertip slipping"), rubber fingertip pads and servos
whose position loop is a spring (current-based position mode, P only). At the
home grasp the rotation about the palm normal is the mechanism's weak
direction: the loop Jacobian ``[P_i × w_i]`` has singular values of about
128, 77 and 13 mm, the smallest for an axis ~18° off z, so the locked motors
hold a yaw only through ~13 mm of lever on the pads, while the three R2
springs (all three β turn the same way for a yaw, ~0.55 rad/rad) push it
back. A rigid-IK yaw then reaches about a third of the command.

This module is the linear (small-motion) statics of the hand and object about
a held grasp: unknowns the object's rotation r and translation t, the R2
increments Δβ and the motor increments Δθ1; energies ½ k_β Δβ² per R2 spring,
½ dᵀ K_pad d per pad (d = tip displacement relative to the object's material
point; K_pad = k_n n nᵀ + k_t (I − n nᵀ)) and ½ k_s (Δθ1 − Δgoal)² per servo.
Minimising the energy for given goal increments gives the object's rotation
per goal increment, ``A`` (3 × 3), and the contact-force increments. Goals for
a wanted small rotation r are ``A⁻¹ r``; the force increments say whether the
grasp can transmit it (normal forces stay positive, forces inside their
friction cones), which bounds the rotation per grasp cycle.

Units: mm, N, rad; stiffnesses N·mm/rad (springs, servos) and N/mm (pads).
Pure numpy, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from handctl.kinematics.srrs import SrrsDesign, leg_forward, skew

FloatArray = npt.NDArray[np.float64]

#: step of the central differences of the leg's tip Jacobians, rad
_DIFF_RAD = 1e-6


@dataclass(frozen=True)
class GraspCompliance:
    """Stiffnesses of the held grasp (see the module docstring), in the profile's units."""

    #: R2 return spring, N·m/rad (seed 002 §IV: extension springs, rate not given)
    r2_spring_nm_per_rad: float
    #: fingertip pad, normal and shear, N/mm (seed 002 §IV: rubber pads, not given)
    pad_normal_n_per_mm: float
    pad_shear_n_per_mm: float
    #: the servo's position loop as a torsion spring, N·m/rad (inf: stiff)
    servo_nm_per_rad: float = math.inf

    def __post_init__(self) -> None:
        for name in ("r2_spring_nm_per_rad", "pad_normal_n_per_mm", "pad_shear_n_per_mm",
                     "servo_nm_per_rad"):
            value = getattr(self, name)
            if not value > 0.0 or math.isnan(value):
                raise ValueError(f"GraspCompliance.{name} must be positive, got {value!r}")


@dataclass(frozen=True)
class GraspResponse:
    """Linear response of a held grasp to motor-goal increments (per rad of goal)."""

    #: object rotation vector (hand frame, rad) per goal increment: r = A Δgoal
    rotation: FloatArray
    #: contact-force increments on the object (finger, xyz, goal), N per rad
    forces: FloatArray
    #: motor-angle increments Δθ1 per goal increment (3 × 3)
    theta: FloatArray
    #: R2 increments Δβ per goal increment (3 × 3)
    beta: FloatArray
    #: inward unit contact normals the pads were taken along (3 × 3)
    normals: FloatArray

    def goals_for(self, rotvec_rad: npt.ArrayLike) -> FloatArray:
        """Goal increments (rad, 3) that turn the object by this small rotation vector."""
        return np.asarray(np.linalg.solve(self.rotation, np.asarray(rotvec_rad, dtype=float)))

    def force_change(self, goals_rad: npt.ArrayLike) -> FloatArray:
        """Contact-force increments (3 × 3, N) for these goal increments."""
        return np.asarray(np.einsum("ikj,j->ik", self.forces, np.asarray(goals_rad, float)))


def grasp_response(design: SrrsDesign, tips_mm: npt.ArrayLike, theta1_rad: npt.ArrayLike,
                   beta_rad: npt.ArrayLike, normals: npt.ArrayLike,
                   stiffness: GraspCompliance) -> GraspResponse:
    """The linear statics of the module docstring at one held configuration.

    ``tips_mm`` (3, 3): the contact points (hand frame); ``theta1_rad``,
    ``beta_rad`` (3,): the legs' joint angles there; ``normals`` (3, 3): inward
    unit normals of the object at the contacts."""
    c = np.asarray(tips_mm, dtype=float)
    th = np.asarray(theta1_rad, dtype=float)
    be = np.asarray(beta_rad, dtype=float)
    n = np.asarray(normals, dtype=float)
    kb = stiffness.r2_spring_nm_per_rad * 1e3
    ks = stiffness.servo_nm_per_rad * 1e3
    e = _DIFF_RAD
    # unknowns x = [r (3), t (3), Δβ (3), Δθ1 (3)]; input Δgoal (3)
    h = np.zeros((12, 12))
    g = np.zeros((12, 3))
    rows = []
    for i in range(3):
        jt = (leg_forward(design, i, th[i] + e, be[i]) - leg_forward(design, i, th[i] - e, be[i]))
        jb = (leg_forward(design, i, th[i], be[i] + e) - leg_forward(design, i, th[i], be[i] - e))
        # d_i = Jθ Δθ1_i + Jβ Δβ_i − (r × c_i + t) = B_i x
        b = np.zeros((3, 12))
        b[:, 0:3] = skew(c[i])
        b[:, 3:6] = -np.eye(3)
        b[:, 6 + i] = jb / (2 * e)
        b[:, 9 + i] = jt / (2 * e)
        nn = np.outer(n[i], n[i])
        k_pad = stiffness.pad_normal_n_per_mm * nn + stiffness.pad_shear_n_per_mm * (np.eye(3) - nn)
        h += b.T @ k_pad @ b
        h[6 + i, 6 + i] += kb
        rows.append((b, k_pad))
    if math.isfinite(ks):
        for i in range(3):
            h[9 + i, 9 + i] += ks
            g[9 + i, i] = ks
        x = np.linalg.solve(h, g)                       # x = X Δgoal
    else:
        # stiff servos: Δθ1 = Δgoal; solve for the rest with θ1 given
        free = slice(0, 9)
        x = np.zeros((12, 3))
        x[9:] = np.eye(3)
        x[free] = -np.linalg.solve(h[free, free], h[free, 9:])
    forces = np.stack([k @ b @ x for b, k in rows])     # (finger, xyz, goal)
    return GraspResponse(np.asarray(x[0:3]), np.asarray(forces), np.asarray(x[9:12]),
                         np.asarray(x[6:9]), n)


def cone_margins(forces_n: npt.ArrayLike, normals: npt.ArrayLike, mu: float
                 ) -> tuple[FloatArray, FloatArray]:
    """Normal forces (N, ≥ 0 pushes) and friction margins μ f_n − |f_t| (N) of forces on
    the object (3 × 3) with inward normals."""
    f = np.asarray(forces_n, dtype=float)
    nrm = np.asarray(normals, dtype=float)
    fn = np.einsum("ik,ik->i", f, nrm)
    ft = np.linalg.norm(f - fn[:, None] * nrm, axis=1)
    return np.asarray(fn), np.asarray(mu * fn - ft)
