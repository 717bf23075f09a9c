"""The Dynamixel hands (ruth, srrs): one bus of servos on a pty, a world in lock-step.

The servos are the simulator's own (:class:`SimulatedDynamixelBus`), built from
the profile's bus and joints (model, IDs, protocol, baud) and set up as the
hand's builder left them (EEPROM, which survives power cycles):

* **Shutdown = the factory mask without Overload** (X/MX(2.0): 0x34 -> 0x14;
  MX(1.0): 0x24 -> 0x04). A current-limited grasp is a held stall: the
  firmware then flags Overload after 1 s at the current limit (the
  simulator's rule, ``firmware_sim/devices/dynamixel/README.md``), and with
  the factory mask that would turn torque off and drop the object a second
  into every grasp. Hands that grasp by current take Overload off the mask
  (jsk_aerial_robot#281: frequent Overload at a current limit in mode 5,
  harmless; reference/dynamixel.md §4); Overheating and Electrical Shock stay,
  so a stall at too high a current still ends in a shutdown, by the thermal
  model. Consequence a host must know: the Overload *bit* (and the Alert bit
  of every status) still appears after 1 s at the limit, with torque on; a host
  that holds a grasp at the present position (not at a goal far beyond the
  object) stays below the limit and sees no alert. A host may write the factory
  mask back (EEPROM: torque off first).
* **Return Delay Time** as the profile says the servos are set
  (``return_delay_us``; absent: the factory 500 µs);
* **Operating Mode** as the profile's joint ``mode`` (the host's enable sets
  it again; a hand set up once keeps it in EEPROM);
* every shaft at the world's start pose (``initial_shaft_angles``), as after a
  power-up there.

The world is coupled with :meth:`SimulatedDynamixelBus.attach_world`: every
1 ms servo tick it takes the shaft angles and velocities and returns the load
torques.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, ClassVar

from firmware_sim.backdoor import BackdoorError
from firmware_sim.devices.dynamixel import FAULT_KEYS, SimulatedDynamixelBus, dynamixel_backdoor
from firmware_sim.devices.dynamixel.backdoor import HARDWARE_FAULTS
from firmware_sim.devices.dynamixel.models import UnknownModelError
from firmware_sim.hands.base import HandBus, HandOptions, SimulatedHand, delegate, hand_faults
from firmware_sim.hands.profile import (
    DYNAMIXEL_MODES,
    BusSpec,
    HandProfile,
    JointSpec,
    ProfileError,
)
from firmware_sim.world.objects import ObjectSpec
from protocols.endpoint import format_endpoint

#: Overload in the Shutdown mask (the same bit in the X/MX(2.0) and the MX(1.0) layouts)
OVERLOAD_BIT = HARDWARE_FAULTS["overload"]


class DynamixelHandBus(HandBus):
    """A Dynamixel bus of a hand: the servos of its joints on one pty."""

    kind = "dynamixel"
    FAULTS: ClassVar[Mapping[str, str]] = {
        "overload": "hardware_error", "overheat": "hardware_error", "mute": "mute",
        "unmute": "mute", "unplug": "unplug", "replug": "unplug"}

    def __init__(self, profile: HandProfile, spec: BusSpec, joints: list[JointSpec],
                 faults: Mapping[str, Any], options: HandOptions) -> None:
        super().__init__(spec.name)
        if not joints:
            raise ProfileError(profile.path, f"bus.{spec.name}", "no joint is on this bus")
        models = {j.model for j in joints}
        if None in models:
            bad = next(j for j in joints if j.model is None)
            raise ProfileError(profile.path, f"joint.{bad.name}.model",
                               "missing: the simulator builds the servo of this model")
        if len(models) != 1:
            raise ProfileError(profile.path, f"bus.{spec.name}",
                               f"the simulated bus holds servos of one model; joints name "
                               f"{sorted(m for m in models if m)}")
        s = spec.settings
        self.faults = dict(faults)
        try:
            self.bus = SimulatedDynamixelBus(
                model=str(joints[0].model), ids=[j.unit for j in joints],
                protocol=s["protocol"], baud=s["baud"], wire_timing=options.wire_timing,
                faults=self.faults, clock=options.clock)
        except UnknownModelError as exc:
            raise ProfileError(profile.path, f"joint.{joints[0].name}.model", str(exc)) from None
        self.joints = joints
        self.return_delay_us = s["return_delay_us"]
        self.endpoint = format_endpoint("serial", self.bus.path, baud=s["baud"])

    def set_up(self, start_rad: Mapping[int, float]) -> None:
        """EEPROM as the hand's builder left it, shafts at ``start_rad`` (module docstring)."""
        for j in self.joints:
            servo = self.bus.servos[j.unit]
            with servo.lock:
                servo.write_item(servo.SHUTDOWN, servo.read_item(servo.SHUTDOWN) & ~OVERLOAD_BIT)
                if self.return_delay_us is not None:
                    servo.write_item(servo.RETURN_DELAY, round(self.return_delay_us / 2.0))
                if j.mode is not None and "Operating Mode" in servo.memory.items:
                    servo.write_item("Operating Mode", int(DYNAMIXEL_MODES[j.mode]))
                servo.motor.position_rad = float(start_rad[j.unit])
                servo.boot()  # power-up at that angle: RAM defaults, goal = present
        # boot() cleared the hardware errors the fault spec asked for at start: inject again
        for key, bits in HARDWARE_FAULTS.items():
            for sid in self.faults.get(key, []):
                self.bus.servos[sid].inject_hardware_error(bits)

    def ops(self) -> dict[str, Any]:
        return delegate(dynamixel_backdoor(self.bus))

    def _servo_ids(self, unit: int | None) -> list[int]:
        return sorted(self.bus.servos) if unit is None else [unit]

    def hardware_error(self, fault: str, unit: int | None) -> dict[str, Any]:
        """A latched hardware error (Alert bit; torque off if in the Shutdown mask)."""
        if unit is None:
            raise BackdoorError(f"{fault} is a servo's fault: give 'joint'")
        servo = self.bus.servos[unit]
        servo.inject_hardware_error(HARDWARE_FAULTS[fault])
        return {"fault": fault, "id": unit, "hardware_error": servo.hardware_error,
                "torque": servo.torque_on}

    def mute(self, fault: str, unit: int | None) -> dict[str, Any]:
        """Servos that hear and act but never answer (mute) or answer again (unmute)."""
        ids = self._servo_ids(unit)
        for sid in ids:
            self.bus.servos[sid].muted = fault == "mute"
        return {"fault": fault, "ids": ids}

    def _set_connected(self, connected: bool) -> None:
        self.bus.endpoint.connected = connected

    def sync(self) -> None:
        if self.bus.clock.realtime:
            self.bus.step(0.0)  # catch up with the wall clock

    def sim_time_s(self) -> float:
        return self.bus.sim_time_s

    def close(self) -> None:
        self.bus.close()


def build_dynamixel_hand(profile: HandProfile, options: HandOptions, obj: ObjectSpec | None,
                         make_world: Callable[[ObjectSpec | None], Any],
                         describe: dict[str, Any]) -> SimulatedHand:
    """The profile's Dynamixel bus with ``make_world(object)`` attached to its servos."""
    spec = profile.bus_of_kind("dynamixel")
    extra = [b for b in profile.buses if b != spec.name]
    if extra:
        raise ProfileError(profile.path, f"bus.{extra[0]}",
                           f"this hand is one Dynamixel bus; the simulator has no {extra[0]!r}")
    faults = hand_faults(options.faults, profile, {spec.name: FAULT_KEYS})
    world = make_world(obj)  # refuses a bad realism setting before any port opens
    hb = DynamixelHandBus(profile, spec, profile.joints_on(spec.name),
                          faults.devices[spec.name], options)
    try:
        hb.set_up(world.initial_shaft_angles())
        hb.bus.attach_world(world, ids=[j.unit for j in hb.joints])
        hand = SimulatedHand(profile, {spec.name: hb}, world, world.truth,
                             world.backdoor_ops(), lambda: float(world.t_s), options.clock,
                             describe)
        hand.apply_start_faults(faults)
    except BaseException:
        hb.close()
        raise
    return hand
