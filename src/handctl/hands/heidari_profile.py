"""The Heidari gripper's profile (seeds/001), validated: ``configs/heidari.toml``.

The shared sections (:mod:`handctl.hands.profile`) with one Maestro bus
(``[bus.maestro]``) and the two servos ``[joint.thumb]``, ``[joint.index]``
(channel, model and calibration points,
:class:`~handctl.hands.profile_joints.MaestroJointSection`), and the
gripper's own sections: ``[gripper]`` (palm, pulley, tendon, servo torque),
``[finger.thumb]``/``[finger.index]`` (the seed's finger model, the servo horn
at the open hand) and ``[grasp]`` (the open-loop grasp's defaults).
:func:`profile_from_data` builds the :class:`GripperModel`; an error names
the file, the key, the value and what is allowed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec

from handctl.config import load_toml
from handctl.drivers.maestro_actuators import maestro_joint
from handctl.drivers.maestro_calibration import ServoCalibration
from handctl.drivers.maestro_profile import MaestroConfig, maestro_config
from handctl.errors import ConfigError
from handctl.hands.base import HandProfile, check_profile_text
from handctl.hands.heidari_model import FingerDrive, GripperModel
from handctl.hands.profile import (
    CommonProfile,
    check_common,
    check_joint_names,
    decode_profile,
    finite,
    refuse_old_layout,
)
from handctl.hands.profile_joints import MaestroJointSection, check_maestro_joints
from handctl.kinematics.tendon_finger import FingerModelError, TendonFinger

#: the joints, in the hand's order (fixed by the supervisor: handctl.supervisor.heidari)
JOINTS = ("thumb", "index")
#: TendonFinger field -> profile key (SI inside, mm and degrees in the file)
_TOML_KEYS = {"link_lengths_m": "link_lengths_mm", "rest_angles_rad": "rest_angles_deg",
              "stiffness_nm_per_rad": "stiffness_nmm_per_rad", "moment_arms_m": "moment_arms_mm",
              "joint_max_rad": "joint_max_deg"}
_MOVED = {"profile": "the hand is named by name = \"heidari\"",
          "maestro": "[maestro] is [bus.maestro] (kind = \"maestro\", endpoint = the port) and "
                     "each [[maestro.servo]] is a [joint.thumb] / [joint.index] table"}


class GripperSection(msgspec.Struct, forbid_unknown_fields=True):
    palm_width_mm: float
    pulley_radius_mm: float
    tendon_stiffness_n_per_mm: float
    tendon_slack_mm: float
    stall_torque_nm: float
    friction: float = 0.0
    normalising_link_mm: float = 56.2


class FingerSection(msgspec.Struct, forbid_unknown_fields=True):
    link_lengths_mm: list[float]
    rest_angles_deg: list[float]
    stiffness_nmm_per_rad: list[float]
    moment_arms_mm: list[float]
    joint_max_deg: list[float]
    open_angle_deg: float
    wind_sign: int


class FingersSection(msgspec.Struct, forbid_unknown_fields=True):
    thumb: FingerSection
    index: FingerSection


class GraspSection(msgspec.Struct, forbid_unknown_fields=True):
    excursion_mm: float
    speed_mm_s: float
    hold_s: float = 1.0
    settle_s: float = 0.3


class HeidariProfileFile(CommonProfile, forbid_unknown_fields=True):
    """The whole ``configs/heidari.toml``."""

    joint: dict[str, MaestroJointSection] = msgspec.field(default_factory=dict)
    gripper: GripperSection | None = None
    finger: FingersSection | None = None
    grasp: GraspSection | None = None


@dataclass(frozen=True)
class HeidariProfile(HandProfile):
    """A validated profile: the Maestro, the calibrations, the model and grasp defaults."""

    maestro: MaestroConfig
    #: joint -> Maestro channel
    channels: dict[str, int]
    #: joint -> its servo's calibration
    calibrations: dict[str, ServoCalibration]
    grasp: GraspSection

    @property
    def sections(self) -> HeidariProfileFile:
        """The decoded file with the gripper's sections."""
        assert isinstance(self.file, HeidariProfileFile)
        return self.file

    @property
    def maestro_bus(self) -> str:
        """Name of the Maestro's bus."""
        return self.maestro.section


def load_profile(path: str | Path) -> HeidariProfile:
    """Read and validate a Heidari hand profile; :class:`ConfigError` on any problem."""
    return profile_from_data(path, load_toml(path))


def check_heidari_text(path: str | Path, text: str) -> HeidariProfile:
    """Validate profile text before it is written to ``path`` (ConfigError names ``path``)."""
    profile = check_profile_text(path, text)
    if not isinstance(profile, HeidariProfile):
        raise ConfigError(str(path), "name", f"is {profile.name!r}; this loader reads 'heidari'")
    return profile


def profile_from_data(path: str | Path, data: dict[str, Any]) -> HeidariProfile:
    """Validate an already parsed profile (``path`` names it in errors)."""
    p = str(path)
    refuse_old_layout(p, data, _MOVED)
    raw = decode_profile(p, data, HeidariProfileFile)
    check_common(p, raw, "heidari")
    check_joint_names(p, raw.joint, JOINTS, "heidari")
    cals = check_maestro_joints(p, raw, raw.joint)
    for key in ("gripper", "finger", "grasp"):
        if getattr(raw, key) is None:
            raise ConfigError(p, key, f"missing [{key}] table (see configs/heidari.toml)")
    g, fingers_raw, grasp = raw.gripper, raw.finger, raw.grasp
    assert g is not None and fingers_raw is not None and grasp is not None
    for key in ("palm_width_mm", "pulley_radius_mm", "tendon_stiffness_n_per_mm",
                "stall_torque_nm", "normalising_link_mm"):
        finite(p, f"gripper.{key}", getattr(g, key), positive=True)
    finite(p, "gripper.tendon_slack_mm", g.tendon_slack_mm, low=0.0)
    finite(p, "gripper.friction", g.friction, low=0.0)
    for key in ("excursion_mm", "speed_mm_s"):
        finite(p, f"grasp.{key}", getattr(grasp, key), positive=True)
    fingers: dict[str, TendonFinger] = {}
    drives: dict[str, FingerDrive] = {}
    for name in JOINTS:
        f: FingerSection = getattr(fingers_raw, name)
        key = f"finger.{name}"
        if f.wind_sign not in (-1, 1):
            raise ConfigError(p, f"{key}.wind_sign", f"{f.wind_sign}; allowed: -1 | 1")
        try:
            fingers[name] = TendonFinger(
                name, g.palm_width_mm / 2e3, tuple(v / 1e3 for v in f.link_lengths_mm),
                tuple(math.radians(v) for v in f.rest_angles_deg),
                tuple(v / 1e3 for v in f.stiffness_nmm_per_rad),
                tuple(v / 1e3 for v in f.moment_arms_mm),
                tuple(math.radians(v) for v in f.joint_max_deg))
        except FingerModelError as exc:
            field_name, _, index = exc.what.partition("[")
            toml_key = _TOML_KEYS.get(field_name, field_name) + ("[" + index if index else "")
            raise ConfigError(p, f"{key}.{toml_key}", exc.why) from None
        drives[name] = FingerDrive(f.open_angle_deg, f.wind_sign)
        cal = cals[name]
        if not cal.min_angle_deg <= f.open_angle_deg <= cal.max_angle_deg:
            raise ConfigError(p, f"{key}.open_angle_deg", f"{f.open_angle_deg}° is outside "
                              f"the servo's calibrated {cal.min_angle_deg:g}.."
                              f"{cal.max_angle_deg:g}° (joint.{name}.points)")
    model = GripperModel(fingers["thumb"], fingers["index"], drives["thumb"], drives["index"],
                         g.pulley_radius_mm / 1e3, g.tendon_stiffness_n_per_mm * 1e3,
                         g.tendon_slack_mm / 1e3, g.stall_torque_nm, g.friction,
                         g.normalising_link_mm / 1e3)
    for name, drive in drives.items():
        angle = drive.angle_deg(grasp.excursion_mm / 1e3, model.pulley_radius_m)
        cal = cals[name]
        if not cal.min_angle_deg - 1e-9 <= angle <= cal.max_angle_deg + 1e-9:
            raise ConfigError(p, "grasp.excursion_mm", f"{grasp.excursion_mm} mm needs the "
                              f"{name} servo at {angle:.1f}°, outside its calibrated "
                              f"{cal.min_angle_deg:g}..{cal.max_angle_deg:g}°")
    buses = {raw.joint[n].bus for n in JOINTS}
    if len(buses) != 1:
        raise ConfigError(p, "joint.index.bus", f"the servos are on buses {sorted(buses)}; "
                                                "the gripper has one Maestro")
    bus = buses.pop()
    maestro = maestro_config(p, data, bus)
    channels = {n: raw.joint[n].channel for n in JOINTS}
    table = tuple(maestro_joint(n, channels[n], cals[n], bus) for n in JOINTS)
    return HeidariProfile(p, raw, model, {bus: table}, maestro, channels,
                          {n: cals[n] for n in JOINTS}, grasp)
