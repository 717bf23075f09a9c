"""Kinematics of the RUTH gripper's five-bar palm (seed 003 §2.1, §3.2).

Frame (seed 003 Fig. 7): motor axes at P1 = (0, 0) and P5 = (70 mm, 0); the
crank angles θ1, θ2 are measured anticlockwise from +x to P1→P2 and P5→P4.
The fingers sit on the mobile joints P2, P3, P4; the object pose is the
centroid C of triangle P2 P3 P4 (eq. 4) and the angle φ of P2→P4.

Two independent formulations live here:

* :func:`forward_kinematics` — the closed form the planner uses: eqs. (1)-(2)
  for the cranks and bilateration (eq. 3) for P3 on the side of P2→P4 fixed
  by the sign of the signed triangle area (the seed takes it positive).
* :func:`solve_loop_closure` — a numerical reference that never calls the
  bilateration formula: it solves the vector-loop equation for the two
  passive link angles with ``scipy.optimize``. The analysis and the tests use
  it as the "simulated mechanism" to check the closed form and the map.

All lengths in millimetres, angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from handctl.errors import HandctlError, LimitError

FloatArray = npt.NDArray[np.float64]

#: links 1 and 4, the cranks on the motors (seed 003 §2.1: 25 mm)
CRANK_MM: Final = 25.0
#: links 2 and 3, the distal links meeting at P3 (seed 003 §2.1: 70 mm)
DISTAL_LINK_MM: Final = 70.0
#: link 5, the distance between the motor axes P1 and P5 (seed 003 §2.1: 70 mm)
MOTOR_DISTANCE_MM: Final = 70.0
#: collision-free input ranges (seed 003 §3.2): 0 < θ1 < 3π/2 and −π/2 < θ2 < π, open
THETA1_LIMITS_RAD: Final = (0.0, 1.5 * math.pi)
THETA2_LIMITS_RAD: Final = (-0.5 * math.pi, math.pi)

#: the radicand of the area formula may be this negative (mm⁴) from rounding alone
_RADICAND_TOL_MM4: Final = 1e-9


class FiveBarError(HandctlError):
    """Base class of five-bar kinematics errors."""


class AssemblyError(FiveBarError):
    """The linkage cannot close for the given inputs (bilateration radicand < 0)."""

    def __init__(self, what: str, distance_mm: float, reach_mm: tuple[float, float]) -> None:
        self.distance_mm = distance_mm
        self.reach_mm = reach_mm
        super().__init__(
            f"{what}: the joints are {distance_mm:.3f} mm apart, outside the links' reach "
            f"[{reach_mm[0]:.3f}, {reach_mm[1]:.3f}] mm, so the five-bar cannot assemble")


class JointLimitError(LimitError, FiveBarError):
    """A crank angle lies outside the seed's collision-free range."""

    def __init__(self, joint: str, value_rad: float, limits_rad: tuple[float, float]) -> None:
        self.joint = joint
        self.value_rad = value_rad
        self.limits_rad = limits_rad
        super().__init__(
            f"{joint} = {value_rad:.6f} rad ({math.degrees(value_rad):.2f}°) is outside the "
            f"open range ({limits_rad[0]:.6f}, {limits_rad[1]:.6f}) rad "
            f"({math.degrees(limits_rad[0]):.1f}°..{math.degrees(limits_rad[1]):.1f}°)")


@dataclass(frozen=True)
class FiveBarGeometry:
    """Dimensions and input limits of a five-bar palm (defaults: RUTH, seed 003 §2.1)."""

    crank1_mm: float = CRANK_MM
    crank2_mm: float = CRANK_MM
    link2_mm: float = DISTAL_LINK_MM
    link3_mm: float = DISTAL_LINK_MM
    motor_distance_mm: float = MOTOR_DISTANCE_MM
    theta1_limits_rad: tuple[float, float] = THETA1_LIMITS_RAD
    theta2_limits_rad: tuple[float, float] = THETA2_LIMITS_RAD

    def __post_init__(self) -> None:
        for name in ("crank1_mm", "crank2_mm", "link2_mm", "link3_mm", "motor_distance_mm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"FiveBarGeometry.{name} must be a positive length, got {value!r}")
        for name in ("theta1_limits_rad", "theta2_limits_rad"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ValueError(f"FiveBarGeometry.{name} must be (low, high), got {(lo, hi)!r}")

    @property
    def p1_mm(self) -> FloatArray:
        """Motor 1 axis (origin)."""
        return np.array([0.0, 0.0])

    @property
    def p5_mm(self) -> FloatArray:
        """Motor 2 axis, on +x at the motor distance."""
        return np.array([self.motor_distance_mm, 0.0])


#: the RUTH palm of seed 003
RUTH_PALM: Final = FiveBarGeometry()


@dataclass(frozen=True)
class FiveBarPose:
    """Joint positions (mm) and object pose of one configuration."""

    p2_mm: FloatArray
    p3_mm: FloatArray
    p4_mm: FloatArray
    centroid_mm: FloatArray
    phi_rad: float


def _left_normal(v: FloatArray) -> FloatArray:
    out = np.empty_like(v)
    out[..., 0] = -v[..., 1]
    out[..., 1] = v[..., 0]
    return out


def bilaterate(p_i: npt.ArrayLike, p_j: npt.ArrayLike, dist_ik_mm: float, dist_jk_mm: float,
               left: bool = True) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Bilateration (seed 003 eq. 3; Rojas & Thomas): P_k from P_i, P_j and two distances.

    ``P_k = P_i + Z_ijk (P_j − P_i)`` with
    ``Z = 1/(2 s_ij) [[s_ij + s_ik − s_jk, −4A], [4A, s_ij + s_ik − s_jk]]`` and
    ``A = ±¼ √((s_ij + s_ik + s_jk)² − 2(s_ij² + s_ik² + s_jk²))`` the signed area,
    positive (``left=True``) when P_k lies left of P_i→P_j. Works on arrays of
    points (last axis = x, y). Returns (P_k, assembles); where the radicand is
    negative the triangle does not exist and P_k is NaN.
    """
    pi = np.asarray(p_i, dtype=float)
    pj = np.asarray(p_j, dtype=float)
    v = pj - pi
    s_ij = np.einsum("...k,...k->...", v, v)
    s_ik = dist_ik_mm * dist_ik_mm
    s_jk = dist_jk_mm * dist_jk_mm
    radicand = (s_ij + s_ik + s_jk) ** 2 - 2.0 * (s_ij ** 2 + s_ik ** 2 + s_jk ** 2)
    ok = (radicand >= -_RADICAND_TOL_MM4) & (s_ij > 0.0)
    area = 0.25 * np.sqrt(np.where(ok, np.maximum(radicand, 0.0), np.nan))
    if not left:
        area = -area
    with np.errstate(invalid="ignore", divide="ignore"):
        along = (s_ij + s_ik - s_jk) / (2.0 * s_ij)
        across = 4.0 * area / (2.0 * s_ij)
    pk = pi + along[..., None] * v + across[..., None] * _left_normal(v)
    return pk, np.asarray(ok)


def crank_positions(theta1_rad: npt.ArrayLike, theta2_rad: npt.ArrayLike,
                    geometry: FiveBarGeometry = RUTH_PALM) -> tuple[FloatArray, FloatArray]:
    """P2 and P4 from the crank angles (seed 003 eqs. 1-2), arrays allowed."""
    t1 = np.asarray(theta1_rad, dtype=float)
    t2 = np.asarray(theta2_rad, dtype=float)
    p2 = np.stack([geometry.crank1_mm * np.cos(t1), geometry.crank1_mm * np.sin(t1)], axis=-1)
    p4 = np.stack([geometry.motor_distance_mm + geometry.crank2_mm * np.cos(t2),
                   geometry.crank2_mm * np.sin(t2)], axis=-1)
    return p2, p4


def forward_kinematics_many(theta1_rad: npt.ArrayLike, theta2_rad: npt.ArrayLike,
                            geometry: FiveBarGeometry = RUTH_PALM
                            ) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """Vectorised closed-form FK (eqs. 1-4): returns (poses, joints, assembles).

    ``poses[..., :] = (x_mm, y_mm, phi_rad)``, ``joints[..., k, :]`` = P2, P3, P4.
    No limit check (the map builder samples inside the limits).
    """
    p2, p4 = crank_positions(theta1_rad, theta2_rad, geometry)
    p3, ok = bilaterate(p2, p4, geometry.link2_mm, geometry.link3_mm, left=True)
    centroid = (p2 + p3 + p4) / 3.0
    d = p4 - p2
    phi = np.arctan2(d[..., 1], d[..., 0])
    poses = np.concatenate([centroid, phi[..., None]], axis=-1)
    return poses, np.stack([p2, p3, p4], axis=-2), ok


def check_joint_limits(theta1_rad: float, theta2_rad: float,
                       geometry: FiveBarGeometry = RUTH_PALM) -> None:
    """Raise :class:`JointLimitError` unless both cranks are strictly inside their ranges."""
    for name, value, (lo, hi) in (("theta1", theta1_rad, geometry.theta1_limits_rad),
                                  ("theta2", theta2_rad, geometry.theta2_limits_rad)):
        if not (math.isfinite(value) and lo < value < hi):
            raise JointLimitError(name, value, (lo, hi))


def forward_kinematics(theta1_rad: float, theta2_rad: float,
                       geometry: FiveBarGeometry = RUTH_PALM) -> FiveBarPose:
    """Closed-form FK of one configuration with limit and assembly checks (eqs. 1-4)."""
    check_joint_limits(theta1_rad, theta2_rad, geometry)
    # The same arithmetic as forward_kinematics_many, on floats: the control loop
    # estimates the object pose every cycle, and numpy's per-call overhead on 2-vectors
    # made this ~0.3 ms of ruth's 5 ms cycle (scalar: ~15 µs; equal to the array form
    # within a few ulp, tested)
    g = geometry
    p2x, p2y = g.crank1_mm * math.cos(theta1_rad), g.crank1_mm * math.sin(theta1_rad)
    p4x = g.motor_distance_mm + g.crank2_mm * math.cos(theta2_rad)
    p4y = g.crank2_mm * math.sin(theta2_rad)
    vx, vy = p4x - p2x, p4y - p2y
    s_ij = vx * vx + vy * vy
    s_ik, s_jk = g.link2_mm * g.link2_mm, g.link3_mm * g.link3_mm
    radicand = (s_ij + s_ik + s_jk) ** 2 - 2.0 * (s_ij ** 2 + s_ik ** 2 + s_jk ** 2)
    if not (radicand >= -_RADICAND_TOL_MM4 and s_ij > 0.0):
        raise AssemblyError(f"theta=({theta1_rad:.4f}, {theta2_rad:.4f}) rad",
                            math.sqrt(s_ij), (abs(g.link2_mm - g.link3_mm),
                                              g.link2_mm + g.link3_mm))
    area = 0.25 * math.sqrt(max(radicand, 0.0))
    along = (s_ij + s_ik - s_jk) / (2.0 * s_ij)
    across = 4.0 * area / (2.0 * s_ij)
    p3x = p2x + along * vx + across * -vy
    p3y = p2y + along * vy + across * vx
    centroid = np.array([(p2x + p3x + p4x) / 3.0, (p2y + p3y + p4y) / 3.0])
    return FiveBarPose(np.array([p2x, p2y]), np.array([p3x, p3y]), np.array([p4x, p4y]),
                       centroid, math.atan2(vy, vx))


def _wrap(angle_rad: float, low_rad: float) -> float:
    """Angle shifted by whole turns into [low, low + 2π)."""
    return (angle_rad - low_rad) % (2.0 * math.pi) + low_rad


def inverse_kinematics_p3(p3_mm: npt.ArrayLike, crank1_left: bool, crank2_left: bool,
                          geometry: FiveBarGeometry = RUTH_PALM) -> tuple[float, float]:
    """Crank angles that put the apex joint P3 at ``p3_mm`` (classic five-bar IK, Alici 2002).

    P2 is the circle intersection of (P1, crank) and (P3, link 2); ``crank1_left``
    picks P2 left of P1→P3, likewise ``crank2_left`` for P4 w.r.t. P5→P3 — the
    four working modes. :func:`working_mode` gives the mode of a configuration.
    Angles are returned in [−π/2, 3π/2), the span of both input ranges; raises
    :class:`AssemblyError` if P3 is out of reach of a crank.
    """
    p3 = np.asarray(p3_mm, dtype=float)
    out: list[float] = []
    for base, crank, link, left, name in (
            (geometry.p1_mm, geometry.crank1_mm, geometry.link2_mm, crank1_left, "P2"),
            (geometry.p5_mm, geometry.crank2_mm, geometry.link3_mm, crank2_left, "P4")):
        pk, ok = bilaterate(base, p3, crank, link, left=left)
        if not bool(ok):
            raise AssemblyError(f"inverse kinematics for {name}", float(np.linalg.norm(p3 - base)),
                                (abs(crank - link), crank + link))
        d = pk - base
        out.append(_wrap(math.atan2(float(d[1]), float(d[0])), -0.5 * math.pi))
    return out[0], out[1]


def working_mode(pose: FiveBarPose, geometry: FiveBarGeometry = RUTH_PALM) -> tuple[bool, bool]:
    """(crank1_left, crank2_left) of a configuration, for :func:`inverse_kinematics_p3`."""
    def left_of(a: FloatArray, b: FloatArray, p: FloatArray) -> bool:
        ab, ap = b - a, p - a
        return bool(ab[0] * ap[1] - ab[1] * ap[0] > 0.0)
    return (left_of(geometry.p1_mm, pose.p3_mm, pose.p2_mm),
            left_of(geometry.p5_mm, pose.p3_mm, pose.p4_mm))


def solve_loop_closure(theta1_rad: float, theta2_rad: float, psi_guess_rad: tuple[float, float],
                       geometry: FiveBarGeometry = RUTH_PALM
                       ) -> tuple[FiveBarPose, tuple[float, float]]:
    """Numerical reference solution of the five-bar (no bilateration formula).

    Unknowns are the absolute angles ψ2, ψ3 of links 2 (P2→P3) and 3 (P4→P3);
    the vector loop ``P1 + l1 e(θ1) + l2 e(ψ2) = P5 + l4 e(θ2) + l3 e(ψ3)`` is
    solved by ``scipy.optimize.least_squares`` from ``psi_guess_rad`` (warm start
    from the previous configuration, as a real mechanism moves continuously).
    Returns the pose and (ψ2, ψ3). Raises :class:`AssemblyError` if the loop
    does not close to 1e-9 mm.
    """
    check_joint_limits(theta1_rad, theta2_rad, geometry)
    g = geometry
    a = np.array([g.crank1_mm * math.cos(theta1_rad), g.crank1_mm * math.sin(theta1_rad)])
    b = np.array([g.motor_distance_mm + g.crank2_mm * math.cos(theta2_rad),
                  g.crank2_mm * math.sin(theta2_rad)])

    def residual(psi: FloatArray) -> FloatArray:
        e2 = np.array([math.cos(psi[0]), math.sin(psi[0])])
        e3 = np.array([math.cos(psi[1]), math.sin(psi[1])])
        return np.asarray(a + g.link2_mm * e2 - b - g.link3_mm * e3)

    def jacobian(psi: FloatArray) -> FloatArray:
        return np.array([[-g.link2_mm * math.sin(psi[0]), g.link3_mm * math.sin(psi[1])],
                         [g.link2_mm * math.cos(psi[0]), -g.link3_mm * math.cos(psi[1])]])

    sol = least_squares(residual, np.asarray(psi_guess_rad, dtype=float), jac=jacobian,
                        method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    closure_mm = float(np.max(np.abs(residual(sol.x))))
    if closure_mm > 1e-9:
        raise AssemblyError(f"numerical loop closure at theta=({theta1_rad:.4f}, "
                            f"{theta2_rad:.4f}) rad (residual {closure_mm:.2e} mm)",
                            float(np.linalg.norm(b - a)),
                            (abs(g.link2_mm - g.link3_mm), g.link2_mm + g.link3_mm))
    psi2, psi3 = float(sol.x[0]), float(sol.x[1])
    p3 = a + g.link2_mm * np.array([math.cos(psi2), math.sin(psi2)])
    centroid = (a + p3 + b) / 3.0
    phi = math.atan2(float(b[1] - a[1]), float(b[0] - a[0]))
    return FiveBarPose(a, p3, b, centroid, phi), (psi2, psi3)


def psi_of(pose: FiveBarPose) -> tuple[float, float]:
    """Absolute link angles (ψ2, ψ3) of a configuration (warm start of the numerical solve)."""
    d2 = pose.p3_mm - pose.p2_mm
    d3 = pose.p3_mm - pose.p4_mm
    return math.atan2(float(d2[1]), float(d2[0])), math.atan2(float(d3[1]), float(d3[0]))
