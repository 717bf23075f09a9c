"""Backdoor operations of a simulated Dynamixel bus (the one JSON protocol of
:mod:`firmware_sim.backdoor`; ``python -m firmware_sim dynamixel`` serves them on
an owner-only Unix socket).

=============  ====================================================================
op             parameters -> result
=============  ====================================================================
``servos``     -> ``{"servos": [{id, model, model_number, mode, torque, position,
               position_rad, velocity_rad_s, current_a, temperature_c,
               hardware_error, muted, truncates, load_nm}, ...], "sim_time_s"}``
``inject``     ``fault``: ``overload`` | ``overheat`` | ``voltage`` | ``encoder`` |
               ``shock`` (hardware error, latched until REBOOT) or ``mute`` |
               ``unmute`` | ``truncate`` | ``untruncate`` (with ``id``); ``corrupt``
               | ``drop`` (with ``rate``, a probability per reply byte, 0 stops it)
               or ``latency_ms`` (with ``ms``) for the whole bus -> ``{"fault", "id"|"rate"|"ms"}``
``set_load``   ``id``, ``torque_nm`` (constant external torque on the output shaft,
               positive towards increasing Present Position; 0 removes it)
``supply``     ``id``, ``volts``: the servo's supply voltage (Input Voltage error
               outside Min/Max Voltage Limit)
``step``       ``dt_s``: advance simulated time (``SimulatedDynamixelBus.step``)
=============  ====================================================================

Values are the simulator's truth (physics state), not what a host would read:
``position`` is the Present Position register, the rest are SI.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from firmware_sim.backdoor import Backdoor, BackdoorError, integer, number

from .physics import (
    HW_ELECTRICAL_SHOCK,
    HW_INPUT_VOLTAGE,
    HW_MOTOR_ENCODER,
    HW_OVERHEATING,
    HW_OVERLOAD,
)

if TYPE_CHECKING:
    from .bus import SimulatedDynamixelBus
    from .servo import SimulatedServo

#: ``inject`` fault name -> Hardware Error Status bit
HARDWARE_FAULTS = {"overload": HW_OVERLOAD, "overheat": HW_OVERHEATING,
                   "voltage": HW_INPUT_VOLTAGE, "encoder": HW_MOTOR_ENCODER,
                   "shock": HW_ELECTRICAL_SHOCK}
SERVO_FAULTS = ("mute", "unmute", "truncate", "untruncate")
BYTE_FAULTS = ("corrupt", "drop", "latency_ms")


def servo_truth(servo: SimulatedServo) -> dict[str, Any]:
    """One servo's state as the backdoor reports it."""
    mode_item = "Operating Mode" if "Operating Mode" in servo.memory.items else None
    return {
        "id": servo.id,
        "model": servo.model.name,
        "model_number": servo.model_number,
        "mode": servo.read_item(mode_item) if mode_item else None,
        "torque": servo.torque_on,
        "position": servo.read_item("Present Position"),
        "position_rad": servo.position_rad,
        "velocity_rad_s": servo.velocity_rad_s,
        "current_a": servo.current_a,
        "temperature_c": servo.temperature_c,
        "hardware_error": servo.hardware_error,
        "muted": servo.muted,
        "truncates": servo.truncates,
        "load_nm": servo.last_load_nm,
    }


def dynamixel_backdoor(bus: SimulatedDynamixelBus) -> Backdoor:
    """The operations table of ``bus`` (see the module docstring)."""

    def servo_of(request: dict[str, Any]) -> SimulatedServo:
        sid = integer(request, "id")
        servo = bus.servos.get(sid)
        if servo is None:
            raise BackdoorError(f"no servo with ID {sid}; IDs: {sorted(bus.servos)}")
        return servo

    def servos(request: dict[str, Any]) -> dict[str, Any]:
        """State of every servo: mode, torque, position, velocity, current, temperature, errors."""
        return {"servos": [servo_truth(bus.servos[i]) for i in sorted(bus.servos)],
                "sim_time_s": bus.sim_time_s}

    def inject(request: dict[str, Any]) -> dict[str, Any]:
        """Inject a fault: hardware error or mute/unmute on a servo, byte faults on the bus."""
        fault = request.get("fault")
        if fault in HARDWARE_FAULTS:
            servo = servo_of(request)
            servo.inject_hardware_error(HARDWARE_FAULTS[fault])
            return {"fault": fault, "id": servo.id, "hardware_error": servo.hardware_error}
        if fault in SERVO_FAULTS:
            servo = servo_of(request)
            if fault in ("mute", "unmute"):
                servo.muted = fault == "mute"
            else:
                servo.truncates = fault == "truncate"
            return {"fault": fault, "id": servo.id}
        faults = bus.endpoint.faults
        if fault in ("corrupt", "drop"):
            rate = number(request, "rate", minimum=0.0)
            if rate > 1.0:
                raise BackdoorError(f"'rate' is a probability in [0, 1], got {rate}")
            setattr(faults, fault, rate)
            return {"fault": fault, "rate": rate}
        if fault == "latency_ms":
            ms = number(request, "ms", minimum=0.0)
            faults.latency_ms = ms
            return {"fault": fault, "ms": ms}
        known = [*HARDWARE_FAULTS, *SERVO_FAULTS, *BYTE_FAULTS]
        raise BackdoorError(f"unknown fault {fault!r}; known: {', '.join(known)}")

    def set_load(request: dict[str, Any]) -> dict[str, Any]:
        """Constant external torque on a servo's output shaft, N·m (0 removes it)."""
        servo = servo_of(request)
        torque = number(request, "torque_nm")
        servo.load_torque_fn = None if torque == 0.0 else (lambda angle, velocity: torque)
        return {"id": servo.id, "torque_nm": torque}

    def supply(request: dict[str, Any]) -> dict[str, Any]:
        """Supply voltage at a servo, V."""
        servo = servo_of(request)
        volts = number(request, "volts", minimum=0.0)
        servo.supply_voltage_v = volts  # refuses values outside 0..30 V
        return {"id": servo.id, "volts": volts}

    def step(request: dict[str, Any]) -> dict[str, Any]:
        """Advance simulated time by dt_s seconds."""
        bus.step(number(request, "dt_s", minimum=0.0))
        return {"sim_time_s": bus.sim_time_s}

    return Backdoor({"servos": servos, "inject": inject, "set_load": set_load,
                     "supply": supply, "step": step})
