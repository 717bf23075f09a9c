"""The 3-RRS hand's large rotations: what a release-regrasp-rotate sequence has done so far.

A light-bulb task (seed 002 §V.D) cannot expect a regrasp to land on the grasp the
previous cycle was planned from: the socket's support gives while the fingers close,
its let-go jolts the object, and the fingers' squeeze itself turns it (about the palm
normal the squeeze and a yaw are nearly one motion of the three motors). So each
cycle is planned from the grasp the hand actually has (the contact triangle estimated
from the motor angles at contact, checked), and the rotation done so far is what the
hand can know of it, accumulated here:

* each rotating cycle: the rotation its motor angles give through the compliant grasp's
  statics (``A Δθ1``, :meth:`SrrsModel.response`; equal to the commanded rotation when
  the fingers reached the plan, less when they fell short), or the commanded rotation
  where no compliance is known (the rigid IK: the motors are the object);
* each regrasp: the turn of the object between the fingers' contact and the start of the
  next cycle (the squeeze building against the socket, the socket's let-go), from the
  same statics and the motor angles over that time — the fingers press in current mode
  and follow the object. Without a compliance model it is taken as none (stated in the
  report).

Never the world's truth: the hand does not measure the object's pose. Rotation vectors
in the hand frame, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from handctl.hands.srrs_model import SrrsModel
from handctl.kinematics.srrs import rotvec_matrix
from handctl.manipulation.srrs_rotation import SrrsGrasp


def estimated_turn(model: SrrsModel, grasp: SrrsGrasp, orientation: np.ndarray,
                   theta_from: np.ndarray, theta_to: np.ndarray) -> np.ndarray | None:
    """The object's rotation vector (hand frame, rad) for the motors going from
    ``theta_from`` to ``theta_to`` (θ1, rad) in ``grasp`` turned by ``orientation``: the
    compliant grasp's linear statics (None without a compliance model, or if a motor angle
    is not measured)."""
    d = np.asarray(theta_to, dtype=float) - np.asarray(theta_from, dtype=float)
    if not np.all(np.isfinite(d)):
        return None
    resp = model.response(grasp, orientation)
    if resp is None:
        return None
    return np.asarray(resp.rotation @ d)


@dataclass
class RotationProgress:
    """A rotate request's progress: the estimated orientation since its start and the
    per-cycle and per-regrasp rotations it is made of (see the module docstring)."""

    #: unit axis and signed angle of the request (hand frame, rad)
    axis: np.ndarray
    total_rad: float
    #: the orientation the hand estimates the object has turned by since the request
    estimate: np.ndarray = field(default_factory=lambda: np.eye(3))
    #: (what, commanded rad about the axis, estimated rotation vector) per cycle/regrasp
    records: list[tuple[str, float, np.ndarray]] = field(default_factory=list)
    #: the remaining angle (rad, magnitude) when each cycle started
    remaining_at_start: list[float] = field(default_factory=list)

    #: regrasps whose turn could not be estimated (no compliance model): taken as none
    unestimated: int = 0
    #: the request was planned in more than one grasp (a socket holds the object while
    #: the hand reopens); False: its one cycle ends it, whatever the estimate says
    regrasps: bool = True

    def add(self, what: str, commanded_rad: float, rotvec: np.ndarray | None) -> None:
        """A finished cycle (``what="cycle"``) or regrasp (``"regrasp"``, commanded 0);
        ``rotvec`` None: not estimated (a cycle counts as commanded, a regrasp as none)."""
        if rotvec is None:
            if what == "regrasp":
                self.unestimated += 1
            rotvec = self.axis * commanded_rad
        rv = np.asarray(rotvec, dtype=float)
        self.estimate = rotvec_matrix(rv) @ self.estimate
        self.records.append((what, commanded_rad, rv))

    @property
    def rotated_rad(self) -> float:
        """The estimated rotation about the request's axis so far, rad (signed)."""
        return float(Rotation.from_matrix(self.estimate).as_rotvec() @ self.axis)

    @property
    def off_axis_rad(self) -> float:
        """The estimated rotation's part off the request's axis, rad (magnitude)."""
        rv = Rotation.from_matrix(self.estimate).as_rotvec()
        return float(np.linalg.norm(rv - (rv @ self.axis) * self.axis))

    @property
    def remaining_rad(self) -> float:
        """What is left to turn about the axis, rad (signed like ``total_rad``; of the
        other sign once the estimate has passed the target)."""
        return self.total_rad - self.rotated_rad

    def done(self, tolerance_rad: float) -> bool:
        """The requested angle is reached (within ``tolerance_rad``) or passed."""
        return math.copysign(1.0, self.total_rad) * self.remaining_rad <= tolerance_rad

    def part(self, what: str) -> float:
        """The estimated rotation about the axis of every ``what`` record, rad."""
        return float(sum(rv @ self.axis for w, _, rv in self.records if w == what))

    @property
    def commanded_rad(self) -> float:
        """The rotation the cycles commanded about the axis, rad."""
        return float(sum(c for w, c, _ in self.records if w == "cycle"))

    @property
    def cycles(self) -> int:
        """Cycles done."""
        return sum(1 for w, _, _ in self.records if w == "cycle")

    def stalled(self) -> bool:
        """A whole cycle and its regrasp have not brought the target nearer: the regrasps
        turn the object back as far as a cycle turns it (about +z: the squeeze)."""
        starts = self.remaining_at_start
        return len(starts) >= 1 and abs(self.remaining_rad) >= starts[-1] - 1e-9

    def summary(self) -> str:
        """One line: estimated, commanded, and what the regrasps did, in degrees."""
        return (f"estimated {math.degrees(self.rotated_rad):.1f}° of "
                f"{math.degrees(self.total_rad):.1f}° about the axis (cycles commanded "
                f"{math.degrees(self.commanded_rad):.1f}°, estimated "
                f"{math.degrees(self.part('cycle')):.1f}°; regrasps "
                f"{math.degrees(self.part('regrasp')):+.1f}°"
                + (f", {self.unestimated} not estimated" if self.unestimated else "")
                + f"; off the axis {math.degrees(self.off_axis_rad):.1f}°)")

    def as_dict(self) -> dict[str, float | int]:
        """The figures of :meth:`summary`, degrees."""
        return {"estimated_deg": math.degrees(self.rotated_rad),
                "target_deg": math.degrees(self.total_rad),
                "commanded_deg": math.degrees(self.commanded_rad),
                "cycles_estimated_deg": math.degrees(self.part("cycle")),
                "regrasps_deg": math.degrees(self.part("regrasp")),
                "off_axis_deg": math.degrees(self.off_axis_rad), "cycles_done": self.cycles}
