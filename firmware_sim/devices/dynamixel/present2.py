"""Present items of the X / MX(2.0) firmware: the simulated state as the host reads it.

Realtime Tick .. Present Temperature (120..146) are packed in one struct call
when the table has them back to back; they are recomputed only after something
changed (a tick, a write, a boot), otherwise only the clock and the winding
temperature move [inc:moving_status, inc:present_position].
"""

from __future__ import annotations

import math
import struct

from .control import MODE_VELOCITY, POSITION_MODES, Controller
from .memory import Memory
from .models import ServoModel
from .motor import GearMotor
from .profile import ProfileType

PULSE_RAD = 2 * math.pi / 4096  # 0.088° per pulse [inc:goal_position_2]
VELOCITY_UNIT_RAD_S = 0.229 * 2 * math.pi / 60  # 0.229 rev/min


class PresentValues2:
    """Mixin of :class:`~.firmware2.Firmware2Servo`."""

    memory: Memory
    motor: GearMotor
    model: ServoModel
    ctrl: Controller
    sim_time_s: float
    current_unit_a: float
    _direction: float
    _torque: bool
    _homing_offset: int
    _mode: int
    _moving_threshold: int
    _supply_v: float
    _input_current: bool  # Present Current is the supply current (XC330)
    _present_dirty: bool
    _present_struct: struct.Struct | None
    _present_address: int
    _tick_address: int  # Realtime Tick (2 bytes, little-endian)
    _temperature_address: int  # Present Temperature (1 byte)

    def _present_layout(self) -> struct.Struct | None:
        """One struct for Realtime Tick .. Present Temperature if they are contiguous.

        The X / MX(2.0) tables place them back to back (120..146); packing them
        in one call keeps the per-read cost low. None if a table differs.
        """
        items = [self.memory.items[name] for name in _PRESENT_ORDER]
        address = items[0].address
        codes = {(1, False): "B", (2, False): "H", (2, True): "h", (4, False): "I", (4, True): "i"}
        fmt = "<"
        for item in items:
            if item.address != address or (item.size, item.signed) not in codes:
                return None
            fmt += codes[(item.size, item.signed)]
            address += item.size
        return struct.Struct(fmt)

    def _reads_clock_items(self, address: int, length: int) -> bool:
        # At rest only Realtime Tick and Present Temperature move (see _refresh_present);
        # a read of neither (current, velocity, position: a control loop's) needs no
        # refresh while nothing is dirty.
        end = address + length
        tick = self._tick_address
        return (address < tick + 2 and end > tick) or address <= self._temperature_address < end \
            or self.memory.touches_indirect(address, length)

    def _refresh_present(self) -> None:
        mem = self.memory
        motor = self.motor
        if not self._present_dirty:
            # At rest only the clock and the winding temperature move.
            data = mem.data
            tick = int(self.sim_time_s * 1000) % 32768
            data[self._tick_address] = tick & 0xFF
            data[self._tick_address + 1] = tick >> 8
            data[self._temperature_address] = max(0, min(0xFF, round(motor.temperature_c)))
            return
        self._present_dirty = False
        d = self._direction
        ctrl = self.ctrl
        torque = self._torque
        offset = self._homing_offset
        # Registers wrap like the firmware's 32-bit integers; 16-bit items saturate.
        present = ((round(d * motor.position_rad * _PER_PULSE) + offset + _W) & _M32) - _W
        velocity = ((round(d * motor.velocity_rad_s * _PER_VELOCITY_UNIT) + _W) & _M32) - _W
        if torque:
            amps = motor.current_a
            if self._input_current:  # the supply side: |duty| x phase current
                amps *= min(1.0, abs(motor.voltage_applied_v) / self._supply_v)
            current = max(-0x8000, min(0x7FFF, round(d * amps / self.current_unit_a)))
            pwm = max(-0x8000, min(0x7FFF, round(ctrl.pwm_output)))
        else:
            current = pwm = 0
        mode = self._mode
        status = 0
        ongoing = False
        if torque and mode in POSITION_MODES:
            prof = ctrl.position_profile
            ongoing = prof.ongoing
            position_traj = ((round(prof.position_rad * _PER_PULSE) + offset + _W) & _M32) - _W
            velocity_traj = ((round(prof.velocity_rad_s * _PER_VELOCITY_UNIT) + _W) & _M32) - _W
            if not ongoing and abs(mem.get("Goal Position") - present) <= \
                    self.model.in_position_pulses:
                status |= 0x01
            if prof.kind != ProfileType.NONE:
                status |= int(prof.kind) << 4
        else:
            position_traj = mem.get("Position Trajectory")  # kept from the last position move
            if torque and mode == MODE_VELOCITY:
                ongoing = ctrl.velocity_profile.ongoing
                velocity_traj = _i32(round(ctrl.velocity_profile.velocity_rad_s
                                           / VELOCITY_UNIT_RAD_S))
            else:
                velocity_traj = mem.get("Velocity Trajectory")
        if ongoing:
            status |= 0x02
        moving = 1 if ongoing or abs(velocity) > self._moving_threshold else 0
        values = (int(self.sim_time_s * 1000) % 32768, moving, status, pwm, current, velocity,
                  present, velocity_traj, position_traj,
                  min(0xFFFF, round(self._supply_v * 10)),
                  max(0, min(0xFF, round(motor.temperature_c))))
        if self._present_struct is not None:
            self._present_struct.pack_into(mem.data, self._present_address, *values)
        else:
            for name, value in zip(_PRESENT_ORDER, values, strict=True):
                mem.set(name, value)


_PER_PULSE = 1.0 / PULSE_RAD
_PER_VELOCITY_UNIT = 1.0 / VELOCITY_UNIT_RAD_S
_W = 0x8000_0000
_M32 = 0xFFFF_FFFF

_PRESENT_ORDER = ("Realtime Tick", "Moving", "Moving Status", "Present PWM", "Present Current",
                  "Present Velocity", "Present Position", "Velocity Trajectory",
                  "Position Trajectory", "Present Input Voltage", "Present Temperature")


def _i32(value: int) -> int:
    """Wrap to a signed 32-bit register value."""
    return ((value + 0x8000_0000) & 0xFFFF_FFFF) - 0x8000_0000
