"""Controller-side mechanism model of the TUM hydraulic hand (seed 004 §6.3), for its supervisor.

Pure, over :mod:`handctl.kinematics.tum_finger` (strokes ↔ joint angles of
one finger). ``handctl.hands.tum`` attaches a :class:`TumModel` as
``Hand.model``; its profile sets the fields.

Joint conventions: the hand has twelve drives ``f{k}_basic_1``,
``f{k}_basic_2``, ``f{k}_middle`` (k = 1..4); a drive's position is its finger
piston x_F (m) and its effort the finger force F_K (N) that the oil model
estimates. x_F = stroke + ``stroke_offsets_m`` (basic, basic, middle), the
stroke of :class:`~handctl.kinematics.tum_finger.TumFinger` measured from the
neutral pose: the offsets put the neutral pose inside the 0..14 mm travel
(abduction gives one basic cylinder a negative stroke).

Hand layout (an assumption: seed 004 shows a four-finger arrangement, Fig.
6.4, without dimensions): the fingers stand on a circle of
``base_radius_m`` about the palm centre at ``azimuths_rad``, extended
straight up (+z), flexing towards the hand's axis; the finger frame's x
(along the extended finger) is world +z, its z (dorsal) points radially
outward. The fingertips are the contacts.

Forces: a fingertip pushing on the object with f (world, N) needs joint
torques τ = J_pᵀ f (J_p = ∂tip/∂(φ1, ψ, φ2)); the cylinders give τ = J_xᵀ F
(J_x = ∂(x1, x2, x3)/∂(φ1, ψ, φ2)), so F = J_x⁻ᵀ J_pᵀ f — quasi-static,
frictionless joints, return springs and finger weight neglected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import numpy.typing as npt

from handctl.errors import HandctlError
from handctl.grasp.friction_cone import closure_margin
from handctl.grasp.stability import contact_wrenches, is_stable
from handctl.hands.contacts import normalised
from handctl.kinematics.tum_finger import (
    FingerAngles,
    KinematicsError,
    TumFinger,
    TumFingerGeometry,
)

FloatArray = npt.NDArray[np.float64]

FINGER_NAMES = ("f1", "f2", "f3", "f4")
CYLINDERS = ("basic_1", "basic_2", "middle")
#: drive joint names in hand order (finger by finger)
DRIVES = tuple(f"{f}_{c}" for f in FINGER_NAMES for c in CYLINDERS)
#: finite-difference step of the fingertip Jacobian, rad
_H = 1e-6


@dataclass(frozen=True)
class TumModel:
    """The TUM hand as the supervisor sees it (fields: see the module docstring)."""

    finger: TumFingerGeometry = field(default_factory=TumFingerGeometry)
    base_radius_m: float = 0.07
    azimuths_rad: tuple[float, ...] = (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)
    #: x_F minus the kinematic stroke for (basic_1, basic_2, middle), m
    stroke_offsets_m: tuple[float, float, float] = (0.002, 0.002, 0.001)
    #: friction at the fingertips (seed 004 gives none; assumption)
    mu: float = 0.8
    #: object mass when a request gives none: seed 004 §6.4's cuboid, 195 g
    object_mass_kg: float = 0.195

    def __post_init__(self) -> None:
        if len(self.azimuths_rad) != len(FINGER_NAMES):
            raise ValueError(f"TumModel needs {len(FINGER_NAMES)} finger azimuths")
        if not (math.isfinite(self.mu) and self.mu > 0):
            raise ValueError(f"TumModel.mu must be positive, got {self.mu!r}")

    @cached_property
    def kin(self) -> TumFinger:
        """The finger's stroke kinematics (every finger is the same, seed 004 §6.3.1)."""
        return TumFinger(self.finger)

    def frame(self, k: int) -> tuple[FloatArray, FloatArray]:
        """Finger k's base (3,) and rotation (columns: finger x, y, z in the hand frame)."""
        a = self.azimuths_rad[k]
        out = np.array([math.cos(a), math.sin(a), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        rot = np.column_stack([up, np.cross(out, up), out])
        return self.base_radius_m * out, rot

    # -- positions <-> angles --------------------------------------------------------------
    def angles(self, x_f_m: npt.ArrayLike) -> FingerAngles:
        """Joint angles of one finger from its three drives' x_F (m)."""
        x = np.asarray(x_f_m, dtype=float) - np.asarray(self.stroke_offsets_m)
        return self.kin.angles(float(x[0]), float(x[1]), float(x[2]))

    def positions(self, flexion_rad: float, abduction_rad: float,
                  middle_rad: float) -> FloatArray:
        """The three drives' x_F (m) for the independent joint angles of one finger."""
        s = self.kin.strokes_for(flexion_rad, abduction_rad, middle_rad)
        return np.asarray(s) + np.asarray(self.stroke_offsets_m)

    # -- fingertips, Jacobians, forces --------------------------------------------------------
    def tip(self, k: int, q: npt.ArrayLike) -> FloatArray:
        """Fingertip of finger k (hand frame, m) at q = (φ1, ψ, φ2)."""
        q = np.asarray(q, dtype=float)
        base, rot = self.frame(k)
        a = FingerAngles(float(q[0]), float(q[1]), float(q[2]),
                         self.finger.tip_coupling * float(q[2]))
        return np.asarray(base + rot @ self.kin.fingertip_m(a))

    def fingertips(self, x_f_m: npt.ArrayLike) -> tuple[FloatArray, list[str]]:
        """Every fingertip (4 × 3, hand frame, m) from the drives' x_F (12, hand order, or
        4 × 3, m) through each finger's stroke kinematics, and per finger "" or why its
        tip is unknown (its row NaN): a stroke not measured, or outside the linkage."""
        x = np.asarray(x_f_m, dtype=float).reshape(len(FINGER_NAMES), len(CYLINDERS))
        tips = np.full((len(FINGER_NAMES), 3), np.nan)
        problems = []
        for k in range(len(FINGER_NAMES)):
            if not np.all(np.isfinite(x[k])):
                problems.append("piston position not measured")
                continue
            try:
                a = self.angles(x[k])
                tips[k] = self.tip(k, (a.flexion_rad, a.abduction_rad, a.middle_rad))
            except (HandctlError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                problems.append(str(exc))
                continue
            problems.append("")
        return tips, problems

    def tip_jacobian(self, k: int, q: npt.ArrayLike) -> FloatArray:
        """∂tip/∂(φ1, ψ, φ2) (3 × 3, m/rad), central differences."""
        q = np.asarray(q, dtype=float)
        cols = []
        for i in range(3):
            dq = np.zeros(3)
            dq[i] = _H
            cols.append((self.tip(k, q + dq) - self.tip(k, q - dq)) / (2 * _H))
        return np.column_stack(cols)

    def stroke_jacobian(self, q: npt.ArrayLike) -> FloatArray:
        """∂(x1, x2, x3)/∂(φ1, ψ, φ2) (3 × 3, m/rad)."""
        q = np.asarray(q, dtype=float)
        jac = np.zeros((3, 3))
        jac[:2, :2] = self.kin.basic_jacobian(float(q[0]), float(q[1]))
        jac[2, 2] = self.kin.middle_lever_m(float(q[2]))
        return jac

    def cylinder_forces(self, k: int, q: npt.ArrayLike, force_n: npt.ArrayLike) -> FloatArray:
        """Piston forces F (3,) that make fingertip k push with ``force_n`` (hand frame, N)."""
        tau = self.tip_jacobian(k, q).T @ np.asarray(force_n, dtype=float)
        return np.asarray(np.linalg.solve(self.stroke_jacobian(q).T, tau))

    def ik(self, k: int, target_m: npt.ArrayLike, q0: npt.ArrayLike,
           tol_m: float = 1e-9, max_iter: int = 30) -> FloatArray:
        """(φ1, ψ, φ2) putting fingertip k at ``target_m`` (Newton from ``q0``)."""
        target = np.asarray(target_m, dtype=float)
        q = np.asarray(q0, dtype=float).copy()
        for _ in range(max_iter):
            err = self.tip(k, q) - target
            if float(np.max(np.abs(err))) < tol_m:
                self._check_range(k, q)
                return q
            q = q - np.linalg.solve(self.tip_jacobian(k, q), err)
        raise KinematicsError(f"finger {FINGER_NAMES[k]}: no joint angles reach "
                              f"{np.round(target * 1e3, 2).tolist()} mm")

    def _check_range(self, k: int, q: FloatArray) -> None:
        g = self.finger
        for name, value, (lo, hi) in (("flexion", q[0], g.flexion_range_rad),
                                      ("abduction", q[1], g.abduction_range_rad),
                                      ("middle", q[2], g.middle_range_rad)):
            if not lo - 1e-9 <= value <= hi + 1e-9:
                raise KinematicsError(f"finger {FINGER_NAMES[k]}: {name} "
                                      f"{math.degrees(value):.1f}° outside "
                                      f"{math.degrees(lo):.0f}..{math.degrees(hi):.0f}°")

    # -- grasp tests -------------------------------------------------------------------------
    @staticmethod
    def contacts(tips_m: FloatArray, centre_m: FloatArray | None = None
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Contacts about the object centre (default: the tips' mean) and inward normals."""
        centre = tips_m.mean(axis=0) if centre_m is None else np.asarray(centre_m)
        d = centre - tips_m
        return tips_m - centre, d / np.linalg.norm(d, axis=1, keepdims=True), centre

    def edwards_stable(self, points: FloatArray, normals: FloatArray) -> bool:
        """Edwards's stability test (μ → ∞)."""
        return is_stable(*contact_wrenches(normalised(points), normals))

    def closure_margin(self, points: FloatArray, normals: FloatArray) -> float:
        """Finite-friction closure margin t* with μ = ``mu``."""
        return closure_margin(normalised(points), normals, self.mu)
