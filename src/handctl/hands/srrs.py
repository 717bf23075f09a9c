"""The 3-RRS spherical hand (seed 002) as one :class:`~handctl.hands.base.Hand`.

Three Dynamixel XM430-W350 on one bus (``configs/srrs.toml``), joints
``finger1..3``: each finger's actuated R1 angle θ1 (rad, 0 at the design's
home grasp, positive closes; current-based position mode, effort = motor
current in A).

* :func:`load_profile` validates the file: the shared sections, the three
  joints, ``[design]`` (seed 002 Table 1: R_sph, L1/R_sph, β_init, the R1
  and R2 ranges) and ``[grasp]`` (the closing travel, torque per ampere,
  friction, object mass): what the supervisor's :class:`SrrsModel` is made
  from. The finger limits must lie inside the design's R1 range and the
  closing travel inside the limits.
* :func:`build` opens the bus; :class:`SrrsHand`'s :meth:`~SrrsHand.estimate`
  takes the grasp the fingers hold (all three pressing at a standstill) as
  reference, its contact triangle from the motor angles (R2 at β_init, seed
  002 §V.A), and gives the object's rotation about the fixed centre O since
  then by the hand's forward kinematics
  (:func:`~handctl.kinematics.srrs.hand_forward`) of the measured angles.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from handctl.actuator import Actuators, Sample, Setpoint
from handctl.config import load_toml
from handctl.errors import ConfigError, DeviceError, HandctlError
from handctl.grasp.srrs_grasp import MU_MAX, OBJECT_MASS_KG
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
from handctl.hands.srrs_model import XM430_TORQUE_PER_AMP_NM, SrrsModel
from handctl.kinematics.srrs import (
    FINGER_AZIMUTHS_RAD,
    SrrsDesign,
    hand_forward,
    type2_condition,
)
from handctl.kinematics.srrs_compliance import GraspCompliance
from handctl.manipulation.srrs_rotation import SrrsGrasp

#: the joints, in the hand's order (fixed by the supervisor: handctl.supervisor.srrs)
JOINTS = ("finger1", "finger2", "finger3")


class DesignSection(msgspec.Struct, forbid_unknown_fields=True):
    """The 3-RRS design (seed 002 §III, Table 1), as the world's ``[design]``."""

    r_sph_mm: float
    l1_ratio: float
    beta_init_deg: tuple[float, float, float]
    #: the home contacts' azimuths; handctl.kinematics.srrs has them fixed (0, 120, 240°)
    finger_azimuths_deg: tuple[float, float, float]
    #: how β_init is absorbed: the R1 axis turned by r1_axis_turn·acos(...); the
    #: controller's kinematics turns it by −acos (seed 002 §III.B)
    r1_axis_turn: int
    theta1_limits_deg: tuple[float, float]
    beta_limits_deg: tuple[float, float]


class GraspSection(msgspec.Struct, forbid_unknown_fields=True):
    """What the supervisor's grasp model assumes (SrrsModel fields, degrees here)."""

    open_deg: float
    closed_deg: float
    torque_per_amp_nm: float = XM430_TORQUE_PER_AMP_NM
    mu: float = MU_MAX
    object_mass_kg: float = OBJECT_MASS_KG
    max_type2_condition: float = 1e3
    #: the fingers hold something when all three press this hard (|current|, A) ...
    contact_current_a: float = 0.22
    #: ... at a standstill (every finger slower than this, °/s): the estimate's grasp
    still_deg_s: float = 3.0
    #: the held grasp's stiffnesses (handctl.kinematics.srrs_compliance): R2 return
    #: springs, fingertip pads, and the servos' position loop (Goal Current per rad of
    #: position error in current-based position mode); all four or none
    r2_spring_nm_per_rad: float | None = None
    pad_normal_n_per_mm: float | None = None
    pad_shear_n_per_mm: float | None = None
    position_gain_a_per_rad: float | None = None


class SrrsProfileFile(CommonProfile, forbid_unknown_fields=True):
    """The whole ``configs/srrs.toml``."""

    joint: dict[str, DynamixelJointSection] = msgspec.field(default_factory=dict)
    design: DesignSection | None = None
    grasp: GraspSection | None = None


@dataclass(frozen=True)
class SrrsProfile(HandProfile):
    """A validated 3-RRS profile (``model`` is its :class:`SrrsModel`)."""

    @property
    def sections(self) -> SrrsProfileFile:
        """The decoded file with its 3-RRS sections."""
        assert isinstance(self.file, SrrsProfileFile)
        return self.file


def load_profile(path: str | Path) -> SrrsProfile:
    """Read and validate a 3-RRS profile; ConfigError names file, key, value and rule."""
    return profile_from_data(path, load_toml(path))


def profile_from_data(path: str | Path, data: dict[str, Any]) -> SrrsProfile:
    """Validate already parsed profile TOML (``path`` names it in errors)."""
    p = str(path)
    raw = decode_profile(p, data, SrrsProfileFile)
    check_common(p, raw, "srrs")
    check_joint_names(p, raw.joint, JOINTS, "srrs")
    check_dynamixel_joints(p, raw, raw.joint)
    for key in ("design", "grasp"):
        if getattr(raw, key) is None:
            raise ConfigError(p, key, f"missing [{key}] table (see configs/srrs.toml)")
    return SrrsProfile(p, raw, _model(p, raw), joint_table(raw.joint, JOINTS))


def _symmetric(p: str, key: str, limits: tuple[float, float]) -> float:
    lo, hi = limits
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > 0 and abs(lo + hi) < 1e-9):
        raise ConfigError(p, key, f"{list(limits)}: the design's ranges are symmetric "
                                  "about home, [-a, a] with a > 0")
    return math.radians(hi)


def _model(p: str, raw: SrrsProfileFile) -> SrrsModel:
    d, g = raw.design, raw.grasp
    assert d is not None and g is not None
    if [round(a, 9) for a in d.finger_azimuths_deg] != \
            [round(math.degrees(a), 9) for a in FINGER_AZIMUTHS_RAD]:
        raise ConfigError(p, "design.finger_azimuths_deg", f"{list(d.finger_azimuths_deg)}; "
                          "handctl.kinematics.srrs places the fingers at [0, 120, 240]°")
    if d.r1_axis_turn != -1:
        raise ConfigError(p, "design.r1_axis_turn", f"{d.r1_axis_turn}; the controller's "
                          "kinematics turns the R1 axis by −acos(...) (allowed: -1)")
    theta_limit = _symmetric(p, "design.theta1_limits_deg", d.theta1_limits_deg)
    beta_limit = _symmetric(p, "design.beta_limits_deg", d.beta_limits_deg)
    try:
        design = SrrsDesign(d.l1_ratio, tuple(math.radians(b) for b in d.beta_init_deg),  # type: ignore[arg-type]
                            d.r_sph_mm, beta_limit, theta_limit)
    except ValueError as exc:
        raise ConfigError(p, "design", str(exc)) from None
    for name in JOINTS:
        j = raw.joint[name]
        if not -d.theta1_limits_deg[1] <= j.lower_deg < j.upper_deg <= d.theta1_limits_deg[1]:
            raise ConfigError(p, f"joint.{name}.lower_deg", f"limits {j.lower_deg:g}.."
                              f"{j.upper_deg:g}° leave the design's R1 range "
                              f"{list(d.theta1_limits_deg)}° (design.theta1_limits_deg)")
        for key in ("open_deg", "closed_deg"):
            value = finite(p, f"grasp.{key}", getattr(g, key))
            if not j.lower_deg <= value <= j.upper_deg:
                raise ConfigError(p, f"grasp.{key}", f"{value:g}° outside {name}'s limits "
                                  f"{j.lower_deg:g}..{j.upper_deg:g}°")
    if not g.open_deg < g.closed_deg:
        raise ConfigError(p, "grasp.closed_deg", f"{g.closed_deg:g}° must exceed open_deg "
                                                 f"{g.open_deg:g}° (positive θ1 closes)")
    for key in ("torque_per_amp_nm", "mu", "object_mass_kg", "max_type2_condition",
                "contact_current_a", "still_deg_s"):
        finite(p, f"grasp.{key}", getattr(g, key), positive=True)
    limit = min(raw.joint[n].max_current_a or math.inf for n in JOINTS)
    if not g.contact_current_a < limit:
        raise ConfigError(p, "grasp.contact_current_a", f"{g.contact_current_a:g} A must be "
                          f"below the fingers' current limit {limit:g} A (max_current_a)")
    return SrrsModel(design=design, open_rad=math.radians(g.open_deg),
                     closed_rad=math.radians(g.closed_deg),
                     torque_per_amp_nm=g.torque_per_amp_nm, mu=g.mu,
                     object_mass_kg=g.object_mass_kg,
                     max_type2_condition=g.max_type2_condition,
                     compliance=_compliance(p, g))


_COMPLIANCE_KEYS = ("r2_spring_nm_per_rad", "pad_normal_n_per_mm", "pad_shear_n_per_mm",
                    "position_gain_a_per_rad")


def _compliance(p: str, g: GraspSection) -> GraspCompliance | None:
    """The grasp's stiffnesses, if the profile gives them (all four keys or none)."""
    given = [k for k in _COMPLIANCE_KEYS if getattr(g, k) is not None]
    if not given:
        return None
    if len(given) != len(_COMPLIANCE_KEYS):
        missing = [k for k in _COMPLIANCE_KEYS if k not in given]
        raise ConfigError(p, f"grasp.{missing[0]}", "missing: the grasp's stiffnesses are "
                          f"given all together ({', '.join(_COMPLIANCE_KEYS)}) or not at all")
    values = {k: finite(p, f"grasp.{k}", getattr(g, k), positive=True) for k in given}
    return GraspCompliance(values["r2_spring_nm_per_rad"], values["pad_normal_n_per_mm"],
                           values["pad_shear_n_per_mm"],
                           values["position_gain_a_per_rad"] * g.torque_per_amp_nm)


class SrrsHand(Hand):
    """The 3-RRS hand; ``model`` is its :class:`SrrsModel`.

    ``contact_current_a`` and ``still_rad_s`` (from ``[grasp]``) decide when the
    fingers hold something: all three press (|current| ≥ the threshold) at a
    standstill. That grasp becomes the reference of the rotation estimate
    until a finger lets go (:meth:`estimate`).
    """

    name = "srrs"
    model: SrrsModel
    contact_current_a: float = 0.22
    still_rad_s: float = 0.05

    def __init__(self, groups: Mapping[str, Actuators], **kwargs: Any) -> None:
        super().__init__(groups, **kwargs)
        self.reference: SrrsGrasp | None = None
        self._rotation = np.eye(3)
        self._solved: tuple[tuple[float, ...], dict[str, Any]] | None = None
        self._rows: list[int] | None = None

    def set_reference(self, theta1_rad: npt.ArrayLike | None) -> None:
        """Measure the object's rotation from the grasp held at these θ1 (rad, 3), or
        forget the reference (None)."""
        self.reference = None if theta1_rad is None else SrrsGrasp.from_motor_angles(
            self.model.design, theta1_rad)
        self._rotation = np.eye(3)
        self._solved = None

    def estimate(self, sample: Sample) -> dict[str, Any]:
        """The grasp, the object's rotation about O and the contact triangle.

        A grasp is taken as reference when all three fingers press at a
        standstill (see the class docstring) and kept while they press; its
        motor angles give the contact triangle (R2 at β_init, seed 002 §V.A).
        The rotation since then is the hand's forward kinematics of the
        measured angles (Newton from the last estimate). Keys (NaN where
        unknown): ``motor_current_a`` (3,), ``grasped`` (bool),
        ``grasp_theta1_rad`` (3,), ``object_rotvec_rad`` (3,, hand frame),
        ``object_rotation_deg``, ``contact_triangle_mm`` (3 × 3, the contacts
        now, from O), ``type2_condition`` (of the loop Jacobian there: near a
        Type-2 singularity two poses share the motor angles and the estimate may
        follow the other; above ``max_type2_condition`` it says so),
        ``estimate_problem`` ("" or why the rotation is unknown or ambiguous).
        """
        if self._rows is None:
            self._rows = [sample.index(j) for j in JOINTS]
        rows = self._rows
        position, velocity, current = (sample.position[rows], sample.velocity[rows],
                                       sample.effort[rows])
        measured = bool(np.all(np.isfinite(position)) and np.all(np.isfinite(current)))
        pressing = measured and bool(np.all(np.abs(current) >= self.contact_current_a))
        if self.reference is not None and not pressing:
            self.set_reference(None)  # a finger let go: the grasp is over
        if (self.reference is None and pressing and np.all(np.isfinite(velocity))
                and bool(np.all(np.abs(velocity) <= self.still_rad_s))):
            # angles the grasp model cannot hold give no reference (reported below)
            with contextlib.suppress(HandctlError):
                self.set_reference(self.model.theta(position))
        out = {"motor_current_a": current, "grasped": self.reference is not None,
               "grasp_theta1_rad": np.full(3, np.nan), "object_rotvec_rad": np.full(3, np.nan),
               "object_rotation_deg": math.nan, "contact_triangle_mm": np.full((3, 3), np.nan),
               "type2_condition": math.nan, "estimate_problem": ""}
        if self.reference is None:
            out["estimate_problem"] = ("finger angle or current not measured" if not measured
                                       else "no grasp held (all three fingers pressing at rest)")
            return out
        out["grasp_theta1_rad"] = np.asarray(self.reference.theta1_grasp_rad)
        key = tuple(float(v) for v in position)
        if self._solved is not None and self._solved[0] == key:
            return {**out, **self._solved[1]}  # the same angles: the same answer, no solve
        try:
            rot = hand_forward(self.model.design, self.reference.contacts_mm,
                               self.model.theta(position), rotation_guess=self._rotation)
        except (HandctlError, np.linalg.LinAlgError) as exc:
            solved: dict[str, Any] = {"estimate_problem": str(exc)}
        else:
            self._rotation = rot
            rotvec = Rotation.from_matrix(rot).as_rotvec()
            tips = np.asarray(self.reference.contacts_mm) @ rot.T
            condition = type2_condition(self.model.design, tips, self.model.theta(position))
            solved = {"object_rotvec_rad": rotvec,
                      "object_rotation_deg": math.degrees(float(np.linalg.norm(rotvec))),
                      "contact_triangle_mm": tips, "type2_condition": condition}
            if not condition <= self.model.max_type2_condition:
                # near a Type-2 singularity two poses share these motor angles
                solved["estimate_problem"] = (f"near a Type-2 singularity (condition "
                                              f"{condition:.3g}): the pose is ambiguous")
        self._solved = (key, solved)
        return {**out, **solved}


class GraspHold:
    """The fingers' actuator group, whose ``hold`` holds the grasp.

    The fingers run in current-based position mode, and a held object's goals lie
    beyond the contacts (the squeeze): the adapter's hold (goal = present position)
    takes the squeeze away and lets the object go, on every transient hold (the
    supervisor's hold on a stale read, the daemon's hold on a loaded bus), and it
    needs a fresh read first (a timeout there faulted the daemon). This hold re-sends
    the last goals and Goal Currents instead: the supervisor ramps its goals, so a
    moving finger's last goal is at most one ramp step ahead of it and it stops there;
    a held object keeps its squeeze. Until a goal has been sent (after ``enable`` or the
    safe state) it is the adapter's hold, whose joints not read keep their goals.
    Everything else is the adapter's.
    """

    def __init__(self, group: Actuators) -> None:
        self.inner = group
        self._last: dict[str, Setpoint] = {}

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def command(self, setpoints: Mapping[str, Setpoint]) -> None:
        self.inner.command(setpoints)
        self._last.update(setpoints)

    def hold(self) -> None:
        if {j.name for j in self.inner.joints} <= set(self._last):
            self.inner.command(dict(self._last))
            return
        self._last.clear()
        try:
            self.inner.hold()
        except DeviceError as exc:
            # the adapter holds the joints it read and leaves the others' goals unchanged,
            # then says so: unchanged goals are this hold's meaning, and the read faults
            # are reported by the reads themselves
            if not str(exc.why).startswith("hold:"):
                raise

    def enable(self) -> None:
        self._last.clear()  # enabling holds where the fingers are: no old goal applies
        self.inner.enable()

    def safe_stop(self) -> None:
        self._last.clear()  # the safe state is the adapter's
        self.inner.safe_stop()

    def recover(self, joint: str) -> str:
        self._last.clear()  # a rebooted servo holds where it is
        return self.inner.recover(joint)


def build(profile: SrrsProfile, endpoints: Mapping[str, str] | None = None) -> SrrsHand:
    """Open the hand's bus (the profile's endpoint, or ``endpoints[bus]``); the fingers'
    group holds the grasp (:class:`GraspHold`)."""
    raw = profile.sections
    opened_groups, opened = open_groups(raw, raw.joint, JOINTS, endpoints)
    groups: dict[str, Actuators] = {bus: GraspHold(g) for bus, g in opened_groups.items()}
    hand = SrrsHand(groups, loop_rate_hz=raw.loop_rate_hz, safe_state=raw.safe_state,
                    profile=profile, model=profile.model, endpoints=opened)
    assert raw.grasp is not None
    hand.contact_current_a = raw.grasp.contact_current_a
    hand.still_rad_s = math.radians(raw.grasp.still_deg_s)
    return hand


__all__ = ["JOINTS", "GraspHold", "SrrsHand", "SrrsProfile", "build", "load_profile",
           "profile_from_data"]
