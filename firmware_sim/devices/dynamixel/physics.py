"""Time stepping of one servo: fixed control ticks and analytic fast-forward.

:class:`ServoPhysics` is the ``process(dt)`` half of the lewis *device*
(:mod:`.servo` has the state and firmware rules). Time advances in 1 ms ticks:
controller, motor, overload/overheating/voltage checks, Bus Watchdog. While a
tick leaves the shaft, current and controller state exactly unchanged (a held
or idle servo) the remaining time is skipped in closed form -- winding
temperature (exact exponential), overload and watchdog timers -- up to the next
event, so an idle simulator, or ten minutes of a stalled grasp, costs almost
no CPU. Constant motion without a load hook (velocity or PWM mode spinning
freely) is skipped the same way, the angle advancing at the constant speed.
A load-torque hook is re-evaluated before every skip; if its value changed
(the world moved), ticking resumes.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from protocols.dynamixel.status import HardwareErrorBit

from .models import ServoModel
from .motor import GearMotor

TICK_S = 0.001  # control and physics tick, s

# Hardware Error Status(70) bits [inc:shutdown]
HW_INPUT_VOLTAGE = int(HardwareErrorBit.INPUT_VOLTAGE)
HW_OVERHEATING = int(HardwareErrorBit.OVERHEATING)
HW_MOTOR_ENCODER = int(HardwareErrorBit.MOTOR_ENCODER)
HW_ELECTRICAL_SHOCK = int(HardwareErrorBit.ELECTRICAL_SHOCK)
HW_OVERLOAD = int(HardwareErrorBit.OVERLOAD)

LoadTorqueFn = Callable[[float, float], float]


class ServoPhysics:
    """Tick loop and fast-forward; the servo class supplies the firmware hooks."""

    model: ServoModel
    motor: GearMotor
    sim_time_s: float
    _load_fn: LoadTorqueFn | None
    _last_load_nm: float
    _carry_s: float
    _settled: bool
    _present_dirty: bool  # Present items need a full refresh (not only time and temperature)
    _overload_s: float
    _saturated_at_rest: bool
    _steady_motion: bool = False
    _hw_errors: int
    _torque: bool
    _temperature_limit_c: float
    _voltage_limits_01v: tuple[int, int]
    _supply_v: float

    def _drive(self, dt_s: float) -> tuple[float, bool, float | None]:
        """One tick with torque on, motor frame: (voltage, saturated, current or None).

        ``current`` is set when a current loop holds the armature current.
        """
        raise NotImplementedError

    def _controller_state(self) -> tuple[float, ...]:
        """Internal controller variables, compared between ticks to detect rest."""
        return ()

    def _watchdog_tick(self, dt_s: float) -> float:
        """Advance the Bus Watchdog by ``dt_s``; return time until it fires (inf if off)."""
        return math.inf

    def _raise_hardware_error(self, bits: int) -> None:
        raise NotImplementedError
    def process(self, dt_s: float) -> None:
        """Advance the servo by ``dt_s`` seconds of simulated time, on its own.

        Whole ticks run; the remainder (< 1 tick) is carried to the next call.
        Rest states are skipped in closed form (:meth:`_skip`).
        """
        if dt_s <= 0:
            return
        remaining = self._carry_s + dt_s
        while remaining >= TICK_S:
            if self._settled:
                skipped = self._skip(remaining - remaining % TICK_S)
                if skipped > 0:
                    remaining -= skipped
                    continue
            self._tick(TICK_S)
            remaining -= TICK_S
        self._carry_s = remaining

    @property
    def carry_s(self) -> float:
        """Simulated time received but not yet ticked (< one tick), s."""
        return self._carry_s

    @carry_s.setter
    def carry_s(self, value: float) -> None:
        self._carry_s = value

    def unsettle(self) -> None:
        """Something changed: the next span is ticked, not skipped, and the Present
        items are recomputed in full at the next read."""
        self._settled = False
        self._present_dirty = True

    def tick(self, dt_s: float, external_nm: float) -> None:
        """One control tick with ``external_nm`` on the output shaft (a world in lock-step).

        ``external_nm`` adds to the servo's own ``load_torque_fn``; it is N·m in
        the direction of increasing shaft angle. No fast-forward: a world moves
        every tick.
        """
        self._tick(dt_s, external_nm)

    def _tick(self, dt: float, external_nm: float = 0.0) -> None:
        self._present_dirty = True
        motor = self.motor
        p0, v0, i0 = motor.position_rad, motor.velocity_rad_s, motor.current_a
        c0 = self._controller_state()
        fn = self._load_fn
        load = external_nm + fn(p0, v0) if fn else external_nm
        self._last_load_nm = load
        saturated = False
        torque0 = self._torque
        if torque0:
            volts, saturated, current = self._drive(dt)
            motor.step(dt, volts, load, current_a=current)
        else:
            motor.step(dt, 0.0, load, free=True)
        self.sim_time_s += dt
        v1 = motor.velocity_rad_s
        stalled = abs(v1) < 0.05 * motor.k.no_load_speed_rad_s
        if saturated and stalled:
            self._overload_s += dt
            if self._overload_s >= self.model.overload_time_s:
                self._overload_s = 0.0
                self._raise_hardware_error(HW_OVERLOAD)
        elif self._overload_s:
            self._overload_s = max(0.0, self._overload_s - dt)
        if motor.temperature_c > self._temperature_limit_c:
            self._raise_hardware_error(HW_OVERHEATING)
        self._check_voltage()
        self._watchdog_tick(dt)
        i1 = motor.current_a
        c1 = self._controller_state()
        # A tick that switched torque (a shutdown) is not a rest state: the next one differs.
        at_rest = (v1 == 0.0 and motor.position_rad == p0 and i1 == i0 and c1 == c0
                   and self._torque == torque0)
        # Constant motion with nothing outside to hit (no load hook): velocity,
        # current and controller state no longer change, only the angle grows.
        self._steady_motion = (not at_rest and fn is None
                               and abs(v1 - v0) <= 1e-9 * max(1.0, abs(v1))
                               and _close((v1, i1), (v0, i0)) and _close(c1, c0))
        self._settled = at_rest or self._steady_motion
        self._saturated_at_rest = saturated and stalled

    def voltage_ok(self) -> bool:
        """Supply within Min/Max Voltage Limit (0.1 V units)."""
        lo, hi = self._voltage_limits_01v
        return lo <= self._supply_v * 10 <= hi

    def _check_voltage(self) -> None:
        """Input Voltage error when the supply is outside the voltage limits."""
        if not self._hw_errors & HW_INPUT_VOLTAGE and not self.voltage_ok():
            self._raise_hardware_error(HW_INPUT_VOLTAGE)

    def _skip(self, span_s: float) -> float:
        """Jump over ``span_s`` while nothing but timers can change; return time skipped."""
        motor = self.motor
        if self._steady_motion and self._load_fn is not None:
            self._settled = False  # a load hook appeared: it may depend on the angle
            return 0.0
        if self._load_fn is not None:
            load = self._load_fn(motor.position_rad, motor.velocity_rad_s)
            if load != self._last_load_nm:
                self._settled = False
                return 0.0
        horizon = span_s
        if (motor.current_a == 0.0 and motor.temperature_c == motor.k.ambient_temperature_c
                and not self._steady_motion and not self._overload_s
                and not self._saturated_at_rest and self._watchdog_tick(0.0) > span_s + TICK_S):
            # Cold and idle (the usual held servo): only the clock and the watchdog move.
            self._watchdog_tick(span_s)
            self.sim_time_s += span_s
            return span_s
        event = min(self._watchdog_tick(0.0),
                    motor.time_to_temperature_s(motor.current_a, self._temperature_limit_c))
        saturated = self._saturated_at_rest and self._torque
        if saturated:
            event = min(event, self.model.overload_time_s - self._overload_s)
        if event <= span_s + TICK_S:
            # An event falls in (or just after) the span: stop one tick short of it so
            # that it fires in a normal tick.
            horizon = math.floor(event / TICK_S) * TICK_S - TICK_S
            if horizon < TICK_S:
                return 0.0
        motor.heat(horizon, motor.current_a)
        if self._steady_motion:
            motor.position_rad += motor.velocity_rad_s * horizon
            self._present_dirty = True
        if saturated:
            self._overload_s += horizon
        else:
            self._overload_s = max(0.0, self._overload_s - horizon)
        self._watchdog_tick(horizon)
        self.sim_time_s += horizon
        return horizon



def _close(a: tuple[float, ...], b: tuple[float, ...], tol: float = 1e-9) -> bool:
    """Element-wise equality within ``tol`` relative to the magnitude (floor 1)."""
    # A plain loop, not all() over a generator: this runs every tick of every servo.
    for x, y in zip(a, b, strict=True):
        ax = abs(x)
        if not abs(x - y) <= tol * (ax if ax > 1.0 else 1.0):
            return False
    return True
