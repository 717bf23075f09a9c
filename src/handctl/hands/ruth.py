"""The RUTH gripper (seed 003) as one :class:`~handctl.hands.base.Hand`.

Three Dynamixel MX-64 on one bus (``configs/ruth.toml``): ``palm_left`` and
``palm_right`` are the five-bar's cranks θ1, θ2 (rad, anticlockwise from +x,
seed 003 §3.2; position mode), ``tendon`` the tendon drum (rad wound from
the open hand; current-based position mode, effort = motor current in A).

* :func:`load_profile` validates the file (the shared sections of
  :mod:`handctl.hands.profile`, the three joints, and ``[palm]``, ``[tendon]``,
  ``[contact]``: the mechanism the supervisor's :class:`RuthModel` is made
  from) and checks it is consistent: the crank limits inside the five-bar's
  collision-free ranges, the palm's home pose assembles, the tendon's open
  and closed angles inside its limits.
* :func:`build` opens the bus and returns a :class:`RuthHand` whose
  :meth:`~RuthHand.estimate` gives the palm pose (the object pose of eqs. 1-4:
  centroid of P2 P3 P4 and the angle of P2→P4) from the measured cranks by
  the five-bar's forward kinematics, the tendon current and the tendon wound.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec

from handctl.actuator import Sample
from handctl.config import load_toml
from handctl.errors import ConfigError
from handctl.hands.base import Hand, HandProfile
from handctl.hands.dynamixel_group import joint_table, open_groups
from handctl.hands.profile import (
    CommonProfile,
    check_common,
    check_joint_names,
    decode_profile,
    finite,
)
from handctl.hands.profile_joints import DynamixelJointSection, check_dynamixel_joints
from handctl.hands.ruth_model import RuthModel
from handctl.kinematics.five_bar import FiveBarError, FiveBarGeometry
from handctl.manipulation.ruth_map import DEFAULT_GRID_N

#: the joints, in the hand's order (fixed by the supervisor: handctl.supervisor.ruth)
JOINTS = ("palm_left", "palm_right", "tendon")
PALM = JOINTS[:2]


class PalmSection(msgspec.Struct, forbid_unknown_fields=True):
    """The five-bar palm (seed 003 §2.1, Fig. 7): lengths in mm, the cranks' ranges."""

    crank_mm: float
    distal_link_mm: float
    motor_distance_mm: float
    theta1_limits_deg: tuple[float, float]
    theta2_limits_deg: tuple[float, float]
    #: grid of the manipulation map (Algorithm 1: intervals per crank)
    map_grid_n: int = DEFAULT_GRID_N


class TendonSection(msgspec.Struct, forbid_unknown_fields=True):
    """The tendon's travel in joint angle and how far it closes the fingers."""

    open_deg: float
    closed_deg: float
    closing_mm_per_rad: float


class ContactSection(msgspec.Struct, forbid_unknown_fields=True):
    """The grasp check's contact model (RuthModel: assumptions, seed 003 gives none)."""

    contact_heights_mm: tuple[float, float]
    min_radius_mm: float
    mu: float


class RuthProfileFile(CommonProfile, forbid_unknown_fields=True):
    """The whole ``configs/ruth.toml``."""

    joint: dict[str, DynamixelJointSection] = msgspec.field(default_factory=dict)
    palm: PalmSection | None = None
    tendon: TendonSection | None = None
    contact: ContactSection | None = None


@dataclass(frozen=True)
class RuthProfile(HandProfile):
    """A validated RUTH profile (``model`` is its :class:`RuthModel`)."""

    @property
    def sections(self) -> RuthProfileFile:
        """The decoded file with its RUTH sections."""
        assert isinstance(self.file, RuthProfileFile)
        return self.file


def load_profile(path: str | Path) -> RuthProfile:
    """Read and validate a RUTH profile; ConfigError names file, key, value and rule."""
    return profile_from_data(path, load_toml(path))


def profile_from_data(path: str | Path, data: dict[str, Any]) -> RuthProfile:
    """Validate already parsed profile TOML (``path`` names it in errors)."""
    p = str(path)
    raw = decode_profile(p, data, RuthProfileFile)
    check_common(p, raw, "ruth")
    check_joint_names(p, raw.joint, JOINTS, "ruth")
    check_dynamixel_joints(p, raw, raw.joint)
    for key in ("palm", "tendon", "contact"):
        if getattr(raw, key) is None:
            raise ConfigError(p, key, f"missing [{key}] table (see configs/ruth.toml)")
    model = _model(p, raw)
    return RuthProfile(p, raw, model, joint_table(raw.joint, JOINTS))


def _model(p: str, raw: RuthProfileFile) -> RuthModel:
    palm, tendon, contact = raw.palm, raw.tendon, raw.contact
    assert palm is not None and tendon is not None and contact is not None
    for key in ("crank_mm", "distal_link_mm", "motor_distance_mm"):
        finite(p, f"palm.{key}", getattr(palm, key), positive=True)
    if not 4 <= palm.map_grid_n <= 2000:
        raise ConfigError(p, "palm.map_grid_n", f"{palm.map_grid_n} outside 4..2000")
    try:
        geometry = FiveBarGeometry(
            palm.crank_mm, palm.crank_mm, palm.distal_link_mm, palm.distal_link_mm,
            palm.motor_distance_mm,
            tuple(math.radians(v) for v in palm.theta1_limits_deg),  # type: ignore[arg-type]
            tuple(math.radians(v) for v in palm.theta2_limits_deg))  # type: ignore[arg-type]
    except ValueError as exc:
        raise ConfigError(p, "palm", str(exc)) from None
    # The cranks' limits lie strictly inside the collision-free (open) ranges (§3.2).
    for joint, (lo, hi), key in (("palm_left", palm.theta1_limits_deg, "theta1_limits_deg"),
                                 ("palm_right", palm.theta2_limits_deg, "theta2_limits_deg")):
        j = raw.joint[joint]
        if not lo < j.lower_deg < j.upper_deg < hi:
            raise ConfigError(p, f"joint.{joint}.lower_deg", f"limits {j.lower_deg:g}.."
                              f"{j.upper_deg:g}° must lie inside the palm's open range "
                              f"({lo:g}, {hi:g})° (palm.{key})")
    t = raw.joint["tendon"]
    for key in ("open_deg", "closed_deg"):
        value = finite(p, f"tendon.{key}", getattr(tendon, key))
        if not t.lower_deg <= value <= t.upper_deg:
            raise ConfigError(p, f"tendon.{key}", f"{value:g}° outside the tendon joint's "
                              f"limits {t.lower_deg:g}..{t.upper_deg:g}°")
    if tendon.open_deg == tendon.closed_deg:
        raise ConfigError(p, "tendon.closed_deg", "equals open_deg: the tendon has no travel")
    finite(p, "tendon.closing_mm_per_rad", tendon.closing_mm_per_rad, positive=True)
    finite(p, "contact.min_radius_mm", contact.min_radius_mm, positive=True)
    finite(p, "contact.mu", contact.mu, positive=True)
    for h in contact.contact_heights_mm:
        finite(p, "contact.contact_heights_mm", h, positive=True)
    model = RuthModel(geometry=geometry, grid_n=palm.map_grid_n,
                      tendon_open_rad=math.radians(tendon.open_deg),
                      tendon_closed_rad=math.radians(tendon.closed_deg),
                      closing_mm_per_rad=tendon.closing_mm_per_rad,
                      min_radius_mm=contact.min_radius_mm,
                      contact_heights_mm=contact.contact_heights_mm, mu=contact.mu)
    homes = [raw.joint[j].home_deg for j in PALM]
    if all(h is not None for h in homes):
        try:
            model.pose(*(math.radians(h) for h in homes if h is not None))
        except FiveBarError as exc:
            raise ConfigError(p, "joint.palm_left.home_deg", f"the palm's home pose: "
                                                             f"{exc}") from None
    return model


class RuthHand(Hand):
    """The RUTH gripper; ``model`` is its :class:`RuthModel`."""

    name = "ruth"
    model: RuthModel

    def estimate(self, sample: Sample) -> dict[str, Any]:
        """Palm pose by the five-bar FK of the measured cranks; tendon current and wound.

        Keys (NaN where not measured): ``palm_x_mm``, ``palm_y_mm`` (centroid C of
        P2 P3 P4), ``palm_phi_rad`` (angle of P2→P4), ``tendon_current_a``,
        ``tendon_wound_rad`` (from the open angle, towards closing), and
        ``palm_pose_problem`` ("" or why the pose is unknown).
        """
        nan = math.nan
        out: dict[str, Any] = {"palm_x_mm": nan, "palm_y_mm": nan, "palm_phi_rad": nan,
                               "tendon_current_a": nan, "tendon_wound_rad": nan,
                               "palm_pose_problem": ""}
        m = self.model
        current = sample.value("tendon", "effort")
        tendon = sample.value("tendon", "position")
        if current is not None:
            out["tendon_current_a"] = current
        if tendon is not None:
            out["tendon_wound_rad"] = (tendon - m.tendon_open_rad) * m.closing_sign
        t1, t2 = (sample.value(j, "position") for j in PALM)
        if t1 is None or t2 is None:
            out["palm_pose_problem"] = "crank angle not measured"
            return out
        try:
            x, y, phi = m.pose(t1, t2)
        except FiveBarError as exc:
            out["palm_pose_problem"] = str(exc)
            return out
        out.update(palm_x_mm=float(x), palm_y_mm=float(y), palm_phi_rad=float(phi))
        return out


def build(profile: RuthProfile, endpoints: Mapping[str, str] | None = None) -> RuthHand:
    """Open the hand's bus (the profile's endpoint, or ``endpoints[bus]``)."""
    raw = profile.sections
    groups, opened = open_groups(raw, raw.joint, JOINTS, endpoints)
    return RuthHand(groups, loop_rate_hz=raw.loop_rate_hz, safe_state=raw.safe_state,
                    profile=profile, model=profile.model, endpoints=opened)
