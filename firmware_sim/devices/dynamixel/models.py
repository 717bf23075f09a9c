"""Per-model constants of the simulated servos and ``--model`` names.

Datasheet facts (stall torque/current and no-load speed at the rated voltage,
gear ratio, current unit, fast-read support) and the firmware turnaround come
from ``protocols.dynamixel``'s model table (``tables/models.toml``, shared with
the host); the simulator's own assumptions (inertia, friction, thermal model,
timings) from ``motors.toml``. ``--model`` names map to model numbers:
XM430-W350 -> 1020 and XM430-W210 -> 1030 (both protocols: the X430 firmware
switches framing with Protocol Type); XL330-M288-T -> 1200 and XC330-M288-T ->
1240 (Protocol 2.0 only); MX-64 -> 311 on Protocol 2.0 firmware, 310 on
Protocol 1.0 firmware. Names match without the ``-T``/``-R`` interface suffix.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path

from protocols.dynamixel import ControlTable, ModelInfo

from .memory import Item
from .motor import MotorConstants

_DATA = Path(__file__).with_name("motors.toml")

#: optional gear-train friction keys of motors.toml (absent: MotorConstants' defaults,
#: the simulator's earlier Coulomb-only assumption)
_FRICTION_KEYS = ("static_friction_ratio", "stribeck_friction_nm", "stribeck_speed_rad_s",
                  "stribeck_exponent", "load_friction", "load_friction_stribeck",
                  "viscous_friction_nm_s_per_rad")

#: --model name -> {firmware protocol: model number}
MODEL_NUMBERS: dict[str, dict[int, int]] = {
    "XM430-W350": {2: 1020, 1: 1020},
    "XM430-W210": {2: 1030, 1: 1030},
    "XL330-M288-T": {2: 1200},
    "XC330-M288-T": {2: 1240},
    "MX-64": {2: 311, 1: 310},
}


def _bare(name: str) -> str:
    """Model name without the interface suffix (-T TTL, -R RS-485), upper case."""
    name = name.strip().upper()
    return name[:-2] if name.endswith(("-T", "-R")) else name


class UnknownModelError(ValueError):
    """A model name or number this simulator does not have."""


@dataclass(frozen=True, slots=True)
class ServoModel:
    """Everything model-specific the simulator needs."""

    number: int
    name: str
    info: ModelInfo
    items: tuple[Item, ...]
    motor: MotorConstants
    firmware_version: int
    overload_time_s: float
    processing_time_s: float  # firmware turnaround t_proc before Return Delay Time
    boot_time_s: float
    in_position_pulses: int


def model_number(name: str, protocol: int) -> int:
    """Model number for ``--model NAME`` on the given protocol."""
    for key, numbers in MODEL_NUMBERS.items():
        if _bare(key) == _bare(name):
            if protocol not in numbers:
                raise UnknownModelError(f"{key} has no Protocol {protocol}.0 firmware")
            return numbers[protocol]
    raise UnknownModelError(f"unknown model {name!r}; known: {', '.join(MODEL_NUMBERS)}")


def _items(table: ControlTable) -> tuple[Item, ...]:
    return tuple(
        Item(name=i.name, address=i.address, size=i.size, writable=i.writable,
             eeprom=i.area.upper() == "EEPROM", default=i.default or 0,
             minimum=i.minimum, maximum=i.maximum, signed=i.signed,
             allowed=None if i.allowed is None else frozenset(i.allowed))
        for i in table.items())


@cache
def servo_model(number: int) -> ServoModel:
    """Constants and control-table layout of model ``number``."""
    with _DATA.open("rb") as fh:
        data = tomllib.load(fh)
    row = data["models"].get(str(number))
    if row is None:
        raise UnknownModelError(f"no simulator constants for model number {number} in {_DATA}")
    table = ControlTable.for_model(number)
    info = table.model_info
    motor = MotorConstants(
        stall_torque_nm=info.stall_torque_nm,
        stall_current_a=info.stall_current_a,
        no_load_speed_rad_s=info.no_load_speed_rad_s,
        gear_ratio=info.gear_ratio,
        nominal_voltage_v=info.rated_voltage_v,
        coulomb_friction_fraction=float(row["coulomb_friction_fraction"]),
        **{key: float(row[key]) for key in _FRICTION_KEYS if key in row},
        thermal_resistance_k_per_w=float(row["thermal_resistance_k_per_w"]),
        thermal_capacity_j_per_k=float(row["thermal_capacity_j_per_k"]),
    )
    if "inertia_kg_m2" in row:
        # J given: the time constant follows from J = tau_m * k_t * k_e / R.
        tau_m = (float(row["inertia_kg_m2"]) * motor.resistance_ohm
                 / (motor.torque_constant_nm_per_a * motor.back_emf_v_s_per_rad))
    else:
        tau_m = float(row["mechanical_time_constant_s"])
    motor = replace(motor, mechanical_time_constant_s=tau_m)
    return ServoModel(
        number=number,
        name=info.name,
        info=info,
        items=_items(table),
        motor=motor,
        firmware_version=int(row["firmware_version"]),
        overload_time_s=float(row["overload_time_s"]),
        processing_time_s=info.turnaround_s,
        boot_time_s=float(row["boot_time_s"]),
        in_position_pulses=int(row["in_position_pulses"]),
    )
