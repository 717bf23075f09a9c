"""The TUM hydraulic hand's profile (seeds/004 §6.3), validated: ``configs/tum.toml``.

The shared sections (:mod:`handctl.hands.profile`) with a CAN bus of drive
nodes (``[bus.can]``) and, for the oil-model calibration, the load-cell
transmitter (``[bus.loadcell]``, Modbus); twelve ``[joint.f{k}_{cylinder}]``
drive tables (:class:`~handctl.hands.profile_joints.HydraulicJointSection`:
node, finger, cylinder, the finger piston's travel and the force, pressure
and rack-speed limits, and per drive the oil-model coefficients, hose loss
and where they came from, which ``handctl calibrate oil`` rewrites), and:

* ``[hardware]`` — physical facts of the drives that bound every limit (the
  node's pressure cut-off, the piston's travel, the motor's top rack speed,
  the seed's individual finger force): each joint's limits must lie inside;
* ``[sensors]`` — plausible sensor ranges and the Kalman noise levels;
* ``[control]`` — the gains of the drive adapter's force and position laws;
* ``[finger]``, ``[hand]``, ``[grasp]`` — the finger linkage (TumFingerGeometry),
  the hand layout and the grasp model the supervisor's :class:`TumModel` is
  made from (as ``firmware_sim/world/tum.toml`` describes the same hand).

:class:`TumProfile` keeps the accessors the drivers, the calibration and the
tools use (``drive``, ``make_drive``, ``coefficients_for`` ...).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec

from handctl.actuator import Joint
from handctl.config import load_toml
from handctl.drivers.hydraulic import DriveNetwork, DriveSettings, HydraulicDrive
from handctl.drivers.hydraulic_actuators import drive_joint
from handctl.drivers.hydraulic_control import DriveLimits
from handctl.drivers.kalman import KalmanTuning
from handctl.errors import ConfigError
from handctl.hands.base import HandProfile
from handctl.hands.profile import (
    CanBusSection,
    CommonProfile,
    ModbusBusSection,
    check_common,
    check_joint_names,
    decode_profile,
    finite,
    refuse_old_layout,
)
from handctl.hands.profile_joints import (
    CalibrationInfo,
    HydraulicJointSection,
    check_coefficient_tables,
    check_hydraulic_joints,
)
from handctl.hands.tum_model import DRIVES, TumModel
from handctl.kinematics.tum_finger import TumFingerGeometry
from protocols.hydraulic.frames import COMMAND_VELOCITY_MAX_M_S
from protocols.hydraulic.oil_model import OilCoefficients


class HardwareSettings(msgspec.Struct, forbid_unknown_fields=True):
    """Physical facts of the drives that bound every limit (not settings to tune)."""

    pressure_cutoff_bar: float = 40.0
    finger_stroke_m: float = 0.015
    motor_max_velocity_m_s: float = 0.05
    max_finger_force_n: float = 30.0


class SensorSettings(msgspec.Struct, forbid_unknown_fields=True):
    """Plausible sensor ranges and filter noise levels of the drive nodes."""

    x_a_min_m: float = -0.002
    x_a_max_m: float = 0.032
    pressure_min_bar: float = -2.0
    pressure_max_bar: float = 60.0
    x_a_noise_m: float = 5e-6
    pressure_noise_bar: float = 0.02
    x_a_accel_m_s2: float = 2.0
    pressure_accel_bar_s2: float = 2000.0


class ControlSettings(msgspec.Struct, forbid_unknown_fields=True):
    """Gains of the drive adapter's force and position laws (drivers/hydraulic_control.py)."""

    force_gain_m_s_per_n: float = 2.0e-4
    position_gain_per_s: float = 30.0


class FingerSection(msgspec.Struct, forbid_unknown_fields=True):
    """One finger's linkage (every finger is the same, seed 004 §6.3.1), mm and degrees."""

    lever_height_mm: float
    lever_offset_mm: float
    base_distance_mm: float
    crank_base_mm: float
    crank_radius_mm: float
    crank_phase_deg: float
    tip_coupling: float
    link_lengths_mm: tuple[float, float, float]
    flexion_limits_deg: tuple[float, float]
    abduction_limits_deg: tuple[float, float]
    middle_limits_deg: tuple[float, float]
    #: finger piston x_F at the neutral pose (all angles 0): basic 1, basic 2, middle
    neutral_piston_mm: tuple[float, float, float]


class HandSection(msgspec.Struct, forbid_unknown_fields=True):
    """Where the four fingers stand (seed 004 Fig. 6.4 gives no dimensions)."""

    palm_radius_mm: float
    finger_azimuths_deg: tuple[float, float, float, float]


class GraspSection(msgspec.Struct, forbid_unknown_fields=True):
    """The grasp model's friction and default object mass."""

    mu: float
    object_mass_kg: float


class TumProfileFile(CommonProfile, forbid_unknown_fields=True):
    """The whole ``configs/tum.toml``."""

    joint: dict[str, HydraulicJointSection] = msgspec.field(default_factory=dict)
    hardware: HardwareSettings = msgspec.field(default_factory=HardwareSettings)
    sensors: SensorSettings = msgspec.field(default_factory=SensorSettings)
    control: ControlSettings = msgspec.field(default_factory=ControlSettings)
    finger: FingerSection | None = None
    hand: HandSection | None = None
    grasp: GraspSection | None = None


@dataclass(frozen=True)
class SharedLimits:
    """The limits all drives of a profile share (SI units; :meth:`TumProfile.limits`)."""

    max_pressure_bar: float
    max_force_n: float
    stroke_min_m: float
    stroke_max_m: float
    max_velocity_m_s: float

    def to_limits(self) -> DriveLimits:
        """As the controller's :class:`DriveLimits`."""
        return DriveLimits(self.max_pressure_bar, self.max_force_n,
                           (self.stroke_min_m, self.stroke_max_m), self.max_velocity_m_s)


@dataclass(frozen=True)
class TumProfile(HandProfile):
    """A validated TUM profile; ``model`` is its :class:`TumModel`."""

    @property
    def sections(self) -> TumProfileFile:
        """The decoded file with its TUM sections."""
        assert isinstance(self.file, TumProfileFile)
        return self.file

    # -- the buses ----------------------------------------------------------------------
    @property
    def can_bus(self) -> str:
        """Name of the drives' CAN bus."""
        return next(iter(self.tables))

    @property
    def can(self) -> CanBusSection:
        """The drives' CAN bus section."""
        section = self.file.bus[self.can_bus]
        assert isinstance(section, CanBusSection)
        return section

    @property
    def loadcell_bus(self) -> str | None:
        """Name of the load cell's Modbus bus (None: the profile has none)."""
        return next((n for n, b in self.file.bus.items() if isinstance(b, ModbusBusSection)),
                    None)

    @property
    def loadcell(self) -> ModbusBusSection:
        """The calibration load cell's bus (ConfigError if the profile has none)."""
        name = self.loadcell_bus
        if name is None:
            raise ConfigError(self.path, "bus", "no load cell: add a [bus.loadcell] table "
                                                "(kind = \"modbus\")")
        section = self.file.bus[name]
        assert isinstance(section, ModbusBusSection)
        return section

    # -- the drives -----------------------------------------------------------------------
    @property
    def drive(self) -> dict[str, HydraulicJointSection]:
        """Drive name -> its joint table (node, finger, cylinder, limits, calibration)."""
        return self.sections.joint

    @property
    def hardware(self) -> HardwareSettings:
        return self.sections.hardware

    @property
    def sensors(self) -> SensorSettings:
        return self.sections.sensors

    @property
    def control(self) -> ControlSettings:
        return self.sections.control

    @property
    def calibration(self) -> dict[str, CalibrationInfo]:
        """Drive name -> where its coefficients came from."""
        return {n: j.calibration for n, j in self.drive.items()}

    def drive_named(self, name: str, path: str | None = None) -> HydraulicJointSection:
        """A drive's table, or a ConfigError listing the known drives."""
        if name not in self.drive:
            raise ConfigError(path or self.path, f"joint.{name}", f"no such drive; known: "
                              f"{', '.join(sorted(self.drive))}")
        return self.drive[name]

    def drive_for_node(self, node: int) -> str | None:
        """The drive name with CAN node ``node`` (None if none)."""
        return next((n for n, j in self.drive.items() if j.node == node), None)

    def coefficients_for(self, name: str) -> OilCoefficients:
        """The drive's oil-model coefficients."""
        return self.drive_named(name).coefficients

    def hose_loss_for(self, name: str) -> float:
        """The drive's hose loss h, bar·s/m (0 if never calibrated)."""
        return self.drive_named(name).hose_loss.bar_s_per_m

    def limits_for(self, name: str) -> DriveLimits:
        """The drive's limits as the controller's :class:`DriveLimits` (SI)."""
        j = self.drive_named(name)
        return DriveLimits(j.max_pressure_bar, j.max_force_n,
                           (j.lower_mm / 1e3, j.upper_mm / 1e3), j.max_velocity_mm_s / 1e3)

    @property
    def limits(self) -> SharedLimits:
        """The limits every drive shares (the shipped profile's drives are alike);
        ConfigError if the drives' limits differ: then use :meth:`limits_for`."""
        each = {self.limits_for(n) for n in self.drive}
        if len(each) != 1:
            raise ConfigError(self.path, "joint", "the drives' limits differ; ask for one "
                                                  "drive's (limits_for)")
        d = each.pop()
        return SharedLimits(d.max_pressure_bar, d.max_force_n, d.stroke_m[0], d.stroke_m[1],
                            d.max_velocity_m_s)

    def drive_settings(self, name: str | None = None) -> DriveSettings:
        """Host driver settings of drive ``name`` (default: the first) from the profile."""
        s = self.sensors
        limits = self.limits_for(name or next(iter(self.drive)))
        return DriveSettings(sample_period_s=1.0 / self.can.rate_hz,
                             x_a_range_m=(s.x_a_min_m, s.x_a_max_m),
                             pressure_range_bar=(s.pressure_min_bar, s.pressure_max_bar),
                             max_velocity_m_s=limits.max_velocity_m_s,
                             max_feedback_age_s=self.max_feedback_age_s)

    def kalman_tuning(self) -> KalmanTuning:
        """Kalman noise levels from the profile."""
        s = self.sensors
        return KalmanTuning(s.x_a_noise_m, s.pressure_noise_bar, s.x_a_accel_m_s2,
                            s.pressure_accel_bar_s2)

    def make_drive(self, network: DriveNetwork, name: str, *,
                   guard: bool = True) -> HydraulicDrive:
        """A HydraulicDrive for drive ``name`` on ``network`` with its profile settings.

        ``guard``: every command is checked against the drive's limits on its
        estimates. The calibration turns it off and limits on measured values
        instead (the estimates are what it calibrates).
        """
        j = self.drive_named(name)
        return HydraulicDrive(network, j.node, j.coefficients,
                              hose_bar_s_per_m=j.hose_loss.bar_s_per_m,
                              settings=self.drive_settings(name), tuning=self.kalman_tuning(),
                              guard=self.limits_for(name) if guard else None)

    def make_drives(self, network: DriveNetwork) -> dict[str, HydraulicDrive]:
        """Every drive of the profile on one bus, by name (in the hand's order)."""
        return {name: self.make_drive(network, name) for name in self.drive_order}

    @property
    def drive_order(self) -> tuple[str, ...]:
        """Drive names in the hand's order (finger by finger: basic_1, basic_2, middle)."""
        return tuple(n for n in DRIVES if n in self.drive)


def load_profile(path: str | Path) -> TumProfile:
    """Read and validate a TUM profile; ConfigError names file, key, value and rule."""
    return validate(str(path), load_toml(path))


def profile_from_data(path: str | Path, data: dict[str, Any]) -> TumProfile:
    """Validate already parsed profile TOML (``path`` names it in errors)."""
    return validate(str(path), data)


_MOVED = {
    "can": "[can] is [bus.can] (kind = \"can\", endpoint = the channel, bitrate_bps, rate_hz)",
    "loadcell": "[loadcell] is [bus.loadcell] (kind = \"modbus\", endpoint = the url, unit = "
                "the device_id)",
    "drive": "each [drive.X] is a [joint.X] table (bus, node, model, finger, cylinder, limits)",
    "limits": "the limits are in each [joint.X] table (lower_mm, upper_mm, max_force_n, "
              "max_pressure_bar, max_velocity_mm_s)",
    "coefficients": "[coefficients.X] is [joint.X.coefficients]",
    "hose_loss": "[hose_loss.X] is [joint.X.hose_loss]",
    "calibration": "[calibration.X] is [joint.X.calibration]",
}


def validate(path: str, data: dict[str, Any]) -> TumProfile:
    """Validate parsed TOML as a TUM profile; ConfigError names file, key and why."""
    refuse_old_layout(path, data, _MOVED)
    check_coefficient_tables(path, data)
    raw = decode_profile(path, data, TumProfileFile)
    check_common(path, raw, "tum")
    check_joint_names(path, raw.joint, DRIVES, "tum")
    check_hydraulic_joints(path, raw, raw.joint)
    buses = {j.bus for j in raw.joint.values()}
    if len(buses) != 1:
        raise ConfigError(path, "joint", f"the drives are on buses {sorted(buses)}; the TUM "
                                         "hand's drives share one CAN bus")
    modbus = [n for n, b in raw.bus.items() if isinstance(b, ModbusBusSection)]
    if len(modbus) > 1:
        raise ConfigError(path, f"bus.{modbus[1]}", "one load cell (Modbus bus) at most")
    _check_limits(path, raw)
    for key in ("force_gain_m_s_per_n", "position_gain_per_s"):
        finite(path, f"control.{key}", getattr(raw.control, key), positive=True)
    for key in ("finger", "hand", "grasp"):
        if getattr(raw, key) is None:
            raise ConfigError(path, key, f"missing [{key}] table (see configs/tum.toml)")
    bus = buses.pop()
    order = tuple(n for n in DRIVES if n in raw.joint)
    table: tuple[Joint, ...] = tuple(
        drive_joint(n, raw.joint[n].node, _limits(raw.joint[n]), bus) for n in order)
    profile = TumProfile(path, raw, _model(path, raw), {bus: table})
    _check_poses(path, profile)
    return profile


def _limits(j: HydraulicJointSection) -> DriveLimits:
    return DriveLimits(j.max_pressure_bar, j.max_force_n, (j.lower_mm / 1e3, j.upper_mm / 1e3),
                       j.max_velocity_mm_s / 1e3)


def _check_limits(path: str, raw: TumProfileFile) -> None:
    """Every limit inside the drives' physical range (issue 9: inf passed)."""
    hw, sen = raw.hardware, raw.sensors
    for key in ("pressure_cutoff_bar", "finger_stroke_m", "motor_max_velocity_m_s",
                "max_finger_force_n"):
        finite(path, f"hardware.{key}", getattr(hw, key), positive=True)
    top_pressure = min(hw.pressure_cutoff_bar, sen.pressure_max_bar)
    top_velocity = min(hw.motor_max_velocity_m_s, COMMAND_VELOCITY_MAX_M_S) * 1e3
    for name, j in raw.joint.items():
        bounds = {
            "max_pressure_bar": (top_pressure, "the node's cut-off and the sensor range"),
            "max_force_n": (hw.max_finger_force_n, "hardware.max_finger_force_n"),
            "max_velocity_mm_s": (top_velocity, "the motor's top speed and the command "
                                                "frame's range"),
            "upper_mm": (hw.finger_stroke_m * 1e3, "hardware.finger_stroke_m"),
        }
        for key, (high, what) in bounds.items():
            value = getattr(j, key)
            if not value <= high + 1e-9:
                raise ConfigError(path, f"joint.{name}.{key}", f"{value:g} must be <= "
                                                              f"{high:g} ({what})")


def _model(path: str, raw: TumProfileFile) -> TumModel:
    f, h, g = raw.finger, raw.hand, raw.grasp
    assert f is not None and h is not None and g is not None
    for key in ("lever_height_mm", "lever_offset_mm", "base_distance_mm", "crank_base_mm",
                "crank_radius_mm", "tip_coupling"):
        finite(path, f"finger.{key}", getattr(f, key), positive=True)
    for k, value in enumerate(f.link_lengths_mm):
        finite(path, f"finger.link_lengths_mm[{k}]", value, positive=True)
    for key in ("flexion_limits_deg", "abduction_limits_deg", "middle_limits_deg"):
        lo, hi = getattr(f, key)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ConfigError(path, f"finger.{key}", f"{[lo, hi]} must be finite, low < high")
    finite(path, "hand.palm_radius_mm", h.palm_radius_mm, positive=True)
    finite(path, "grasp.mu", g.mu, positive=True)
    finite(path, "grasp.object_mass_kg", g.object_mass_kg, positive=True)
    rad = math.radians
    proximal, middle, distal = (v / 1e3 for v in f.link_lengths_mm)
    geometry = TumFingerGeometry(
        lever_height_m=f.lever_height_mm / 1e3, lever_offset_m=f.lever_offset_mm / 1e3,
        base_distance_m=f.base_distance_mm / 1e3, crank_base_m=f.crank_base_mm / 1e3,
        crank_radius_m=f.crank_radius_mm / 1e3, crank_phase_rad=rad(f.crank_phase_deg),
        tip_coupling=f.tip_coupling, proximal_m=proximal, middle_m=middle, distal_m=distal,
        flexion_range_rad=(rad(f.flexion_limits_deg[0]), rad(f.flexion_limits_deg[1])),
        abduction_range_rad=(rad(f.abduction_limits_deg[0]), rad(f.abduction_limits_deg[1])),
        middle_range_rad=(rad(f.middle_limits_deg[0]), rad(f.middle_limits_deg[1])))
    return TumModel(finger=geometry, base_radius_m=h.palm_radius_mm / 1e3,
                    azimuths_rad=tuple(rad(a) for a in h.finger_azimuths_deg),
                    stroke_offsets_m=tuple(v / 1e3 for v in f.neutral_piston_mm),  # type: ignore[arg-type]
                    mu=g.mu, object_mass_kg=g.object_mass_kg)


def _check_poses(path: str, profile: TumProfile) -> None:
    """The finger's neutral pose and its range ends lie inside every piston's travel."""
    m = profile.model
    f = m.finger
    poses = {"neutral": (0.0, 0.0, 0.0), "flexed": (f.flexion_range_rad[1], 0.0, 0.0),
             "middle flexed": (0.0, 0.0, f.middle_range_rad[1])}
    for what, angles in poses.items():
        x = m.positions(*angles)
        for cyl, value in zip(("basic_1", "basic_2", "middle"), x, strict=True):
            for finger in ("f1", "f2", "f3", "f4"):
                name = f"{finger}_{cyl}"
                if name not in profile.drive:
                    continue
                lo, hi = profile.limits_for(name).stroke_m
                if not lo - 1e-9 <= value <= hi + 1e-9:
                    raise ConfigError(path, f"joint.{name}.upper_mm", f"the finger's {what} "
                                      f"pose needs x_F = {value * 1e3:.2f} mm, outside "
                                      f"{lo * 1e3:g}..{hi * 1e3:g} mm (finger.neutral_piston_mm "
                                      "and the linkage set it)")


__all__ = ["CalibrationInfo", "ControlSettings", "HardwareSettings", "SensorSettings",
           "SharedLimits", "TumProfile",
           "TumProfileFile", "load_profile", "profile_from_data", "validate"]
