"""DC gear-motor, gear-train friction and winding-temperature model of one Dynamixel servo.

Everything is referred to the output shaft (after the gearbox), in SI units.
The constants come from the datasheet point at the rated voltage
(reference/dynamixel.md §2.4: stall torque, stall current, no-load speed), the
friction identified by Rhoban/bam where a measurement exists (MX-64), plus a
few assumptions that neither gives (mechanical time constant where no inertia
is measured, thermal resistance and capacity); they are listed with their
sources in ``motors.toml`` and the README next to this file.

Friction (the gear train's, after Rhoban/bam, Duclusaud & Passault,
arXiv 2410.08650, models M1-M6): a *budget* ``F`` that friction may spend to
oppose motion, growing with the torque the motor pushes through the gears::

    s(w) = exp(-(|w| / w_s)^alpha)       Stribeck weight: 1 at rest, -> 0 moving
                                         (w_s = 0: 1 only at rest, 0 moving)
    F(w, tau_m) = tau_c + s(w) * tau_s + (k_l + s(w) * k_ls) * |tau_m|
    viscous                   tau_v = b * w

``tau_c`` Coulomb, ``tau_s`` the static excess (``(r_s - 1) * tau_c +
stribeck_friction_nm``), ``k_l`` the load-dependent ("efficiency") friction per
N·m of motor torque ``tau_m``, ``k_ls`` its static excess, ``b`` viscous. At rest
the shaft sticks while the driving torque stays within ``F(0, tau_m)`` (static
>= kinetic by construction); moving, friction is ``F`` against the motion and
never reverses it: a tick whose friction would turn the speed round ends at
zero speed instead. The external side of the gear train adds no friction here
(bam's M6 ``load_friction_external`` is 2e-8; its external Stribeck and
quadratic terms are left out, see the README).

Datasheet consistency: the datasheet stall torque is taken as the output torque
at the *kinetic* stall (the end of the torque-speed line): ``tau_stall =
k_t * I_stall * (1 - k_l)``, so ``k_t = tau_stall / (I_stall * (1 - k_l))``
(motor torque per ampere before the gear losses). The no-load speed ``w_0`` is
exact: the motor torque that holds it is ``tau_0 = (tau_c + s(w_0) * tau_s + b * w_0)
/ (1 - k_l - s(w_0) * k_ls)`` and ``k_e = (V_nom - R * tau_0 / k_t) / w_0``.

Equations (quasi-static armature, the electrical time constant L/R of a small
coreless motor is well below the 1 ms control tick):

* winding resistance            ``R = V_nom / I_stall``
* armature current              ``i = (V - k_e * omega) / R``; motor torque ``tau_m = k_t * i``
* shaft                         ``J * domega/dt = tau_m + tau_ext - b * omega - friction``
  with ``J`` measured, or ``J = tau_m * k_t * k_e / R`` from a mechanical time constant
* winding temperature           ``C_th * dT/dt = i^2 R - (T - T_amb) / R_th``

The shaft equation is integrated semi-implicitly (back-EMF and viscous damping
implicit), which is unconditionally stable for the stiff damping terms; the
friction budget is evaluated at the start of the tick (bounded, dissipative,
clipped at zero speed), so it cannot destabilise the step either. At rest
friction holds the shaft exactly (a held servo reaches an exact rest state,
which lets the simulator fast-forward idle time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: below this speed a shaft that static friction can hold is taken as stopped, rad/s
REST_SPEED_RAD_S = 1e-6


@dataclass(frozen=True, slots=True)
class MotorConstants:
    """Datasheet, measured and assumed constants of one servo model (output shaft, SI).

    The friction fields' defaults are the simulator's earlier assumption (Coulomb
    friction only, breakaway 1.2 times it); models with a measurement set them.
    """

    stall_torque_nm: float  # at nominal_voltage_v, output shaft (kinetic stall)
    stall_current_a: float  # at nominal_voltage_v
    no_load_speed_rad_s: float  # at nominal_voltage_v
    gear_ratio: float
    nominal_voltage_v: float = 12.0
    mechanical_time_constant_s: float = 0.015
    coulomb_friction_fraction: float = 0.01  # tau_c, of stall torque
    static_friction_ratio: float = 1.2  # breakaway of the Coulomb part / tau_c (>= 1)
    stribeck_friction_nm: float = 0.0  # further static excess of the constant part, N·m
    stribeck_speed_rad_s: float = 0.0  # w_s; 0 = the static excess acts at rest only
    stribeck_exponent: float = 1.0  # alpha
    load_friction: float = 0.0  # k_l, N·m of friction per N·m of motor torque
    load_friction_stribeck: float = 0.0  # k_ls, its static excess
    viscous_friction_nm_s_per_rad: float = 0.0  # b
    thermal_resistance_k_per_w: float = 3.0
    thermal_capacity_j_per_k: float = 60.0
    ambient_temperature_c: float = 25.0

    def __post_init__(self) -> None:
        for name in ("stall_torque_nm", "stall_current_a", "no_load_speed_rad_s", "gear_ratio",
                     "nominal_voltage_v", "mechanical_time_constant_s", "stribeck_exponent",
                     "thermal_resistance_k_per_w", "thermal_capacity_j_per_k"):
            if not getattr(self, name) > 0:
                raise ValueError(f"motor constant {name} must be > 0, got {getattr(self, name)}")
        for name in ("stribeck_friction_nm", "stribeck_speed_rad_s", "load_friction",
                     "load_friction_stribeck", "viscous_friction_nm_s_per_rad"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"motor constant {name} must be >= 0, got {getattr(self, name)}")
        if not 0 <= self.coulomb_friction_fraction < 0.5:
            raise ValueError("coulomb_friction_fraction must be in [0, 0.5)")
        if not self.static_friction_ratio >= 1:
            raise ValueError("static_friction_ratio must be >= 1 (static >= kinetic)")
        if not self.load_friction + self.load_friction_stribeck < 1:
            # otherwise the motor could never break its own gear train loose
            raise ValueError("load_friction + load_friction_stribeck must be < 1")
        if not self.no_load_motor_torque_nm < self.stall_torque_nm:
            raise ValueError("friction at the no-load speed exceeds the stall torque")

    @property
    def resistance_ohm(self) -> float:
        """Winding resistance R = V_nom / I_stall, Ω."""
        return self.nominal_voltage_v / self.stall_current_a

    @property
    def torque_constant_nm_per_a(self) -> float:
        """Motor torque per ampere before the gear losses, N·m/A.

        k_t = tau_stall / (I_stall (1 - k_l)): the datasheet stall is the kinetic one.
        """
        return self.stall_torque_nm / (self.stall_current_a * (1.0 - self.load_friction))

    @property
    def output_torque_per_a(self) -> float:
        """Output torque per ampere at a kinetic stall, k_t (1 - k_l) = tau_stall / I_stall."""
        return self.torque_constant_nm_per_a * (1.0 - self.load_friction)

    @property
    def friction_torque_nm(self) -> float:
        """Coulomb friction tau_c on the output shaft, N·m."""
        return self.coulomb_friction_fraction * self.stall_torque_nm

    @property
    def static_excess_nm(self) -> float:
        """Static excess of the constant friction, tau_s = (r_s - 1) tau_c + stribeck, N·m."""
        return ((self.static_friction_ratio - 1.0) * self.friction_torque_nm
                + self.stribeck_friction_nm)

    def stribeck_weight(self, velocity_rad_s: float) -> float:
        """s(w): 1 at rest, decaying with speed (0 while moving when w_s = 0)."""
        if velocity_rad_s == 0.0:
            return 1.0
        if self.stribeck_speed_rad_s == 0.0:
            return 0.0
        return math.exp(-((abs(velocity_rad_s) / self.stribeck_speed_rad_s)
                          ** self.stribeck_exponent))

    def friction_budget_nm(self, velocity_rad_s: float, motor_torque_nm: float) -> float:
        """Largest friction torque F(w, tau_m) the gear train opposes motion with, N·m.

        At ``velocity_rad_s`` = 0 it is the static (breakaway) budget.
        """
        s = self.stribeck_weight(velocity_rad_s)
        return (self.friction_torque_nm + s * self.static_excess_nm
                + (self.load_friction + s * self.load_friction_stribeck) * abs(motor_torque_nm))

    @property
    def no_load_motor_torque_nm(self) -> float:
        """Motor torque that holds the no-load speed against the friction, N·m."""
        w0 = self.no_load_speed_rad_s
        s = self.stribeck_weight(w0)
        return ((self.friction_torque_nm + s * self.static_excess_nm
                 + self.viscous_friction_nm_s_per_rad * w0)
                / (1.0 - self.load_friction - s * self.load_friction_stribeck))

    @property
    def back_emf_v_s_per_rad(self) -> float:
        """Back-EMF constant k_e referred to the output shaft, V·s/rad."""
        r = self.resistance_ohm
        drop_v = r * self.no_load_motor_torque_nm / self.torque_constant_nm_per_a
        return (self.nominal_voltage_v - drop_v) / self.no_load_speed_rad_s

    @property
    def inertia_kg_m2(self) -> float:
        """Reflected inertia J = tau_m * k_t * k_e / R on the output shaft, kg·m²."""
        return (self.mechanical_time_constant_s * self.torque_constant_nm_per_a
                * self.back_emf_v_s_per_rad / self.resistance_ohm)


class GearMotor:
    """State of the motor: output angle, velocity, current, winding temperature."""

    def __init__(self, constants: MotorConstants) -> None:
        self.k = constants
        self._r = constants.resistance_ohm
        self._kt = constants.torque_constant_nm_per_a
        self._ke = constants.back_emf_v_s_per_rad
        self._j = constants.inertia_kg_m2
        self._tau_c = constants.friction_torque_nm
        self._excess = constants.static_excess_nm
        self._kl = constants.load_friction
        self._kls = constants.load_friction_stribeck
        self._b = constants.viscous_friction_nm_s_per_rad
        self._ws = constants.stribeck_speed_rad_s
        self._alpha = constants.stribeck_exponent
        # breakaway budget's constant part and motor-torque factor (at rest, s = 1)
        self._static_c = self._tau_c + self._excess
        self._static_l = self._kl + self._kls
        self.position_rad = 0.0
        self.velocity_rad_s = 0.0
        self.current_a = 0.0
        self.voltage_applied_v = 0.0
        #: motor torque before the gear losses in the last tick (output frame), N·m
        self.motor_torque_nm = 0.0
        self.temperature_c = constants.ambient_temperature_c
        self._tau_th = constants.thermal_resistance_k_per_w * constants.thermal_capacity_j_per_k
        self._decay: tuple[float, float] = (0.0, 1.0)  # (dt, exp(-dt / tau_th)) last used

    def voltage_for_current(self, current_a: float) -> float:
        """Armature voltage that drives ``current_a`` at the present speed, V."""
        return current_a * self._r + self._ke * self.velocity_rad_s

    def _kinetic_budget(self, omega: float, tau_m: float) -> float:
        """F(w, tau_m) while moving (w = 0 here: just breaking away), N·m."""
        ws = self._ws
        if ws == 0.0:
            s = 0.0  # the static excess acts at rest only
        elif omega == 0.0:
            s = 1.0
        else:
            s = math.exp(-((abs(omega) / ws) ** self._alpha))
        return self._tau_c + s * self._excess + (self._kl + s * self._kls) * abs(tau_m)

    def step(self, dt_s: float, voltage_v: float, load_torque_nm: float,
             free: bool = False, current_a: float | None = None) -> None:
        """Advance by ``dt_s`` with ``voltage_v`` on the armature.

        ``load_torque_nm`` is the external torque on the output shaft (positive
        in the +angle direction). ``free`` = torque off: the bridge is open, so
        no current flows and no back-EMF braking acts. ``current_a`` given = a
        current loop holds the armature current there (the voltage follows).
        """
        omega = self.velocity_rad_s
        kt = self._kt
        if current_a is not None and not free:
            tau_m = kt * current_a
            drive = tau_m + load_torque_nm
            damping = self._b
        elif free:
            tau_m = 0.0
            drive = load_torque_nm
            damping = self._b
            self.voltage_applied_v = 0.0
        else:
            # motor torque at the start of the tick sizes the load-dependent friction
            tau_m = kt * (voltage_v - self._ke * omega) / self._r
            drive = kt * voltage_v / self._r + load_torque_nm
            damping = kt * self._ke / self._r + self._b  # N·m per rad/s: back-EMF + viscous
            self.voltage_applied_v = voltage_v
        static = self._static_c + self._static_l * abs(tau_m)
        j = self._j
        if omega == 0.0 and abs(drive) <= static:
            new_omega = 0.0  # static friction holds
        else:
            direction = omega if omega != 0.0 else drive
            friction = math.copysign(self._kinetic_budget(omega, tau_m), direction)
            new_omega = (omega * j + dt_s * (drive - friction)) / (j + dt_s * damping)
            if omega != 0.0 and (new_omega > 0.0) != (omega > 0.0):
                # Friction does not reverse motion: the shaft stops at zero speed.
                new_omega = 0.0
            elif abs(new_omega) < REST_SPEED_RAD_S and (omega == 0.0 or abs(drive) <= static):
                # Creeping to rest where static friction can hold it, or a breakaway by a
                # rounding error (a shaft pressed to exactly its static limit stays put).
                new_omega = 0.0
        self.velocity_rad_s = new_omega
        self.position_rad += new_omega * dt_s
        if free:
            self.current_a = 0.0
        elif current_a is not None:
            self.current_a = current_a
            self.voltage_applied_v = current_a * self._r + self._ke * new_omega
        else:
            self.current_a = (voltage_v - self._ke * new_omega) / self._r
        self.motor_torque_nm = kt * self.current_a
        self.heat(dt_s, self.current_a)

    def heat(self, dt_s: float, current_a: float) -> None:
        """Integrate the winding temperature exactly over ``dt_s`` at constant current."""
        dt, decay = self._decay
        if dt != dt_s:  # ticks repeat the same dt: one exp per new span length
            decay = math.exp(-dt_s / self._tau_th)
            self._decay = (dt_s, decay)
        steady = self.steady_temperature_c(current_a)
        self.temperature_c = steady + (self.temperature_c - steady) * decay

    def steady_temperature_c(self, current_a: float) -> float:
        """Temperature the winding tends to at constant ``current_a``, °C."""
        k = self.k
        heat_w = current_a * current_a * self._r
        return k.ambient_temperature_c + heat_w * k.thermal_resistance_k_per_w

    def time_to_temperature_s(self, current_a: float, limit_c: float) -> float:
        """Time until the winding reaches ``limit_c`` at constant current (inf if never)."""
        steady = self.steady_temperature_c(current_a)
        if self.temperature_c >= limit_c:
            return 0.0
        if steady <= limit_c:
            return math.inf
        k = self.k
        tau = k.thermal_resistance_k_per_w * k.thermal_capacity_j_per_k
        return -tau * math.log((steady - limit_c) / (steady - self.temperature_c))
