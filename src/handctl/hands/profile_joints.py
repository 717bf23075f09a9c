"""The ``[joint.<name>]`` tables of a hand profile, one schema per kind of bus.

* **Dynamixel** (:class:`DynamixelJointSection`): ``id``, ``model`` (a model
  with a control table in ``protocols/dynamixel/tables``), ``mode`` (Operating
  Mode by name), ``lower_deg``/``upper_deg`` (joint angle), ``zero_deg``/``sign``
  (joint = sign · (shaft angle − zero), the shaft angle 0..360° over pulses
  0..4095), ``max_velocity_deg_s``, ``max_current_a``, ``home_deg``.
* **Maestro** (:class:`MaestroJointSection`): ``channel``, ``model`` (the hobby
  servo), the servo's calibration: ``points`` = measured ``[pulse_us,
  shaft_angle_deg]`` pairs and ``min_pulse_us``/``max_pulse_us``; the joint is
  the shaft angle and its limits are the calibrated range (a hobby servo has
  no other: :class:`~handctl.drivers.maestro_calibration.ServoCalibration`).
  ``handctl servo calibrate --out PROFILE`` rewrites these three keys.
* **Hydraulic drive** (:class:`HydraulicJointSection`): ``node``, ``model``,
  ``finger``/``cylinder``, the finger piston's ``lower_mm``/``upper_mm``,
  ``max_force_n``, ``max_pressure_bar``, ``max_velocity_mm_s`` (rack), and the
  drive's oil-model calibration in sub-tables ``[joint.X.coefficients]`` (the
  fields of :class:`protocols.hydraulic.oil_model.OilCoefficients`),
  ``[joint.X.hose_loss]`` and ``[joint.X.calibration]``, which ``handctl
  calibrate oil`` rewrites.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import msgspec

from handctl.drivers.maestro_calibration import CalibrationError, ServoCalibration
from handctl.errors import ConfigError
from handctl.hands.profile import (
    CanBusSection,
    CommonProfile,
    DynamixelBusSection,
    MaestroBusSection,
    bus_of_kind,
    finite,
)
from protocols.dynamixel.control_table import ControlTable, ControlTableError
from protocols.dynamixel.items import OperatingMode
from protocols.hydraulic.oil_model import CoefficientError, OilCoefficients

DynamixelMode = Literal["position", "current_position", "current", "velocity", "extended_position"]
#: profile mode name -> Operating Mode (11)
MODES: dict[str, int] = {
    "current": OperatingMode.CURRENT, "velocity": OperatingMode.VELOCITY,
    "position": OperatingMode.POSITION, "extended_position": OperatingMode.EXTENDED_POSITION,
    "current_position": OperatingMode.CURRENT_BASED_POSITION,
}
#: hobby servos whose pulse/angle behaviour protocols/servo_pwm describes
MAESTRO_SERVO_MODELS = ("MG995",)
#: the hydraulic drive node of seeds/004 §6.3 (protocols/hydraulic: its frames and DBC)
DRIVE_MODELS = ("tum-drive",)
Cylinder = Literal["basic_1", "basic_2", "middle"]


class DynamixelJointSection(msgspec.Struct, forbid_unknown_fields=True):
    """A joint driven by one Dynamixel servo (angles of the output shaft)."""

    bus: str
    id: int
    model: str
    lower_deg: float
    upper_deg: float
    mode: DynamixelMode = "position"
    #: joint = sign · (shaft angle − zero): the shaft angle (0..360° over 0..4095) at joint 0
    zero_deg: float = 0.0
    sign: Literal[-1, 1] = 1
    max_velocity_deg_s: float | None = None
    #: current limit (Goal Current bound) for current-based modes, A
    max_current_a: float | None = None
    #: where the joint is sent by ``open``/``release``
    home_deg: float | None = None


class MaestroJointSection(msgspec.Struct, forbid_unknown_fields=True):
    """A joint driven by a hobby servo on a Maestro channel (the shaft angle, no feedback)."""

    bus: str
    channel: int
    model: str
    #: the servo's calibration: measured [pulse_us, shaft_angle_deg] pairs
    points: list[tuple[float, float]]
    min_pulse_us: float | None = None
    max_pulse_us: float | None = None


class HoseLossTable(msgspec.Struct, forbid_unknown_fields=True):
    """Laminar hose loss of one drive: p_finger = p_station − h·ẋ_A (oil_fit docstring)."""

    bar_s_per_m: float = 0.0


class CalibrationInfo(msgspec.Struct, forbid_unknown_fields=True):
    """Where a drive's coefficients came from."""

    source: Literal["nominal", "calibrated"]
    date: str = ""
    force_rms_n: float = math.nan
    force_range_n: float = math.nan
    position_rms_m: float = math.nan
    record: str = ""


class HydraulicJointSection(msgspec.Struct, forbid_unknown_fields=True):
    """One hydraulic drive: node, finger and cylinder, limits, oil-model calibration."""

    bus: str
    node: int
    model: str
    finger: str
    cylinder: Cylinder
    #: finger piston travel x_F, mm
    lower_mm: float
    upper_mm: float
    #: finger force F_K (oil-model estimate) a command may ask for, N
    max_force_n: float
    #: station pressure a push may reach, bar
    max_pressure_bar: float
    #: rack speed, mm/s
    max_velocity_mm_s: float
    #: the fields of OilCoefficients (its one definition)
    coefficients: OilCoefficients
    hose_loss: HoseLossTable = msgspec.field(default_factory=HoseLossTable)
    calibration: CalibrationInfo = msgspec.field(
        default_factory=lambda: CalibrationInfo(source="nominal"))


# -- checks -----------------------------------------------------------------------------
def check_dynamixel_joints(path: str, common: CommonProfile,
                           joints: dict[str, DynamixelJointSection]) -> None:
    """IDs unique per bus and in 0..252, the model known on the bus's protocol, limits
    finite and ordered (and inside one turn of the shaft in position mode), positive
    bounds, a current limit where the mode needs one and the model can take it."""
    seen: dict[tuple[str, int], str] = {}
    for name, j in joints.items():
        key = f"joint.{name}"
        bus = bus_of_kind(path, common, name, j.bus, DynamixelBusSection)
        assert isinstance(bus, DynamixelBusSection)
        if not 0 <= j.id <= 252:
            raise ConfigError(path, f"{key}.id", f"{j.id} outside 0..252")
        if (j.bus, j.id) in seen:
            raise ConfigError(path, f"{key}.id", f"servo {j.id} on bus {j.bus!r} is already "
                                                 f"joint {seen[(j.bus, j.id)]!r}")
        seen[(j.bus, j.id)] = name
        try:
            table = ControlTable.by_name(j.model, bus.protocol)
        except ControlTableError as exc:
            raise ConfigError(path, f"{key}.model", f"{j.model!r}: {exc}") from None
        if not (math.isfinite(j.lower_deg) and math.isfinite(j.upper_deg)
                and j.lower_deg < j.upper_deg):
            raise ConfigError(path, f"{key}.lower_deg", f"limits {j.lower_deg}..{j.upper_deg} "
                                                        "must be finite with lower < upper")
        finite(path, f"{key}.zero_deg", j.zero_deg, low=-360.0, high=720.0)
        if j.mode == "position":
            shaft = sorted((j.zero_deg + j.sign * j.lower_deg, j.zero_deg + j.sign * j.upper_deg))
            if shaft[0] < 0.0 or shaft[1] > 360.0:
                raise ConfigError(path, f"{key}.upper_deg", f"the limits put the shaft at "
                                  f"{shaft[0]:g}..{shaft[1]:g}°; position mode reaches 0..360° "
                                  "(use extended_position or current_position for more)")
        for field_name in ("max_velocity_deg_s", "max_current_a"):
            value = getattr(j, field_name)
            if value is not None:
                finite(path, f"{key}.{field_name}", value, positive=True)
        if j.mode in ("current_position", "current"):
            if "Goal Current" not in table:
                raise ConfigError(path, f"{key}.mode", f"{j.mode!r}: the {j.model} on protocol "
                                  f"{bus.protocol} has no Goal Current (allowed: position, "
                                  "velocity, extended_position)")
            if j.max_current_a is None:
                raise ConfigError(path, f"{key}.max_current_a", f"mode {j.mode!r} needs a "
                                                                "current limit")
        if j.max_current_a is not None and "Goal Current" in table:
            item = table.item("Current Limit") if "Current Limit" in table else \
                table.item("Goal Current")
            top = (item.maximum or item.raw_max) * item.scale
            if j.max_current_a > top + 1e-9:
                raise ConfigError(path, f"{key}.max_current_a", f"{j.max_current_a} A is more "
                                  f"than the {j.model} takes ({top:.3g} A)")
        if j.home_deg is not None and not j.lower_deg <= j.home_deg <= j.upper_deg:
            raise ConfigError(path, f"{key}.home_deg", f"{j.home_deg} outside "
                                                       f"{j.lower_deg}..{j.upper_deg}")


def maestro_calibration(path: str, name: str, j: MaestroJointSection) -> ServoCalibration:
    """The joint's servo calibration (ConfigError naming the joint's keys)."""
    try:
        return ServoCalibration.from_points(j.points, min_pulse_us=j.min_pulse_us,
                                            max_pulse_us=j.max_pulse_us, name=name)
    except CalibrationError as exc:
        raise ConfigError(path, f"joint.{name}.points", str(exc)) from None


def check_maestro_joints(path: str, common: CommonProfile,
                         joints: dict[str, MaestroJointSection]) -> dict[str, ServoCalibration]:
    """Channels on the board and unique per bus, a known servo model, a usable
    calibration; returns each joint's calibration."""
    seen: dict[tuple[str, int], str] = {}
    out: dict[str, ServoCalibration] = {}
    for name, j in joints.items():
        key = f"joint.{name}"
        bus = bus_of_kind(path, common, name, j.bus, MaestroBusSection)
        assert isinstance(bus, MaestroBusSection)
        if not 0 <= j.channel < bus.channels:
            raise ConfigError(path, f"{key}.channel", f"{j.channel} is not a channel of the "
                              f"{bus.channels}-channel Maestro (0..{bus.channels - 1})")
        if (j.bus, j.channel) in seen:
            raise ConfigError(path, f"{key}.channel", f"channel {j.channel} on bus {j.bus!r} is "
                              f"already joint {seen[(j.bus, j.channel)]!r}")
        seen[(j.bus, j.channel)] = name
        if j.model not in MAESTRO_SERVO_MODELS:
            raise ConfigError(path, f"{key}.model", f"{j.model!r}; known hobby servos: "
                                                    f"{', '.join(MAESTRO_SERVO_MODELS)}")
        out[name] = maestro_calibration(path, name, j)
    return out


def check_coefficient_tables(path: str, data: dict[str, Any]) -> None:
    """Validate every ``[joint.X.coefficients]`` table before the whole file is decoded,
    so an error names the drive and the coefficient (msgspec alone would not)."""
    joints = data.get("joint")
    if not isinstance(joints, dict):
        return
    for name, table in joints.items():
        raw = table.get("coefficients") if isinstance(table, dict) else None
        if raw is None:
            continue
        key = f"joint.{name}.coefficients"
        if not isinstance(raw, dict):
            raise ConfigError(path, key, f"must be a table, got {raw!r}")
        try:
            OilCoefficients.from_mapping(raw)
        except CoefficientError as exc:
            raise ConfigError(path, f"{key}.{exc.key}", exc.why) from None


def check_hydraulic_joints(path: str, common: CommonProfile,
                           joints: dict[str, HydraulicJointSection]) -> None:
    """Nodes unique per bus and in 1..127, the name = finger_cylinder, a known model,
    limits finite and ordered, a finite non-negative hose loss."""
    seen: dict[tuple[str, int], str] = {}
    for name, j in joints.items():
        key = f"joint.{name}"
        bus_of_kind(path, common, name, j.bus, CanBusSection)
        if not 1 <= j.node <= 127:
            raise ConfigError(path, f"{key}.node", f"{j.node} outside 1..127")
        if (j.bus, j.node) in seen:
            raise ConfigError(path, f"{key}.node", f"node {j.node} on bus {j.bus!r} is already "
                                                   f"joint {seen[(j.bus, j.node)]}")
        seen[(j.bus, j.node)] = name
        if name != f"{j.finger}_{j.cylinder}":
            raise ConfigError(path, f"{key}.finger", f"finger {j.finger!r} and cylinder "
                              f"{j.cylinder!r} make {j.finger}_{j.cylinder}, not {name}")
        if j.model not in DRIVE_MODELS:
            raise ConfigError(path, f"{key}.model", f"{j.model!r}; known drives: "
                                                    f"{', '.join(DRIVE_MODELS)}")
        finite(path, f"{key}.lower_mm", j.lower_mm, low=0.0)
        finite(path, f"{key}.upper_mm", j.upper_mm)
        if not j.lower_mm < j.upper_mm:
            raise ConfigError(path, f"{key}.lower_mm", f"limits {j.lower_mm}..{j.upper_mm} mm "
                                                       "need lower < upper")
        for field_name in ("max_force_n", "max_pressure_bar", "max_velocity_mm_s"):
            finite(path, f"{key}.{field_name}", getattr(j, field_name), positive=True)
        finite(path, f"{key}.hose_loss.bar_s_per_m", j.hose_loss.bar_s_per_m, low=0.0)
