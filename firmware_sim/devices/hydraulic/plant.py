"""Physics of one hydraulic drive: motor + gear rack -> 4 m hose -> finger cylinder.

The simulator's own model (README.md in this directory has the equations and
parameter sources); it deliberately is *not* the oil model of seeds/004
eq. 6.4 that the controller estimates with. Lumped states:

* rack: x_A (m), v_A (m/s); the motor is a velocity servo with a first-order
  lag and refuses to push above its pressure limit;
* station node p_s (Pa): station cylinder + half the hose, compliance
  C_s = V_s / β_e;
* finger node p_f (Pa): other half of the hose + finger cylinder,
  C_f = V_f / β_e, laminar hose flow Q = (p_s − p_f) / R_h between the two,
  optional seal leakage Q_L = G_L·p_f;
* finger piston x_F (m), massless (its 20 g against ~1e5 N/m hydraulic
  stiffness resonates near 360 Hz, far above anything sampled at 200 Hz):
  A_F·p_f = F_s0 + k_s·x_F + F_bar(x_F) + F_fric, with Karnopp-style friction:
  stuck while |net force| <= F_S = K_brk·F_C(p_f), otherwise sliding with
  F_fric = F_C(p_f)·sgn(v) + b·v, F_C(p_f) = F_C0 + c_f·p_f (Coulomb level
  grows with pressure);
* contact: F_bar = k_bar·max(0, x_F − x_bar) (bending bar or object), plus
  an optional constant external load ``external_force_n``;
* **external load hook** (:attr:`DrivePlant.external_load`, for a world model:
  the finger linkage and a grasped object): when set it *replaces* the bar.
  It is called once per integration substep with the finger piston position
  and velocity ``(x_f_m, v_f_m_s)`` and returns the external force on the
  piston in N, positive resisting extension — either a number, or a pair
  ``(force_n, stiffness_n_per_m)`` where the stiffness is dF/dx_F at that
  point: the step then treats the load as ``F + k·(x − x_F)`` implicitly,
  which keeps a stiff contact stable at the 1 ms substep (a number alone is
  held constant over the substep, fine for loads softer than about 1e4 N/m).

Integration is implicit Euler in (p_s, p_f, x_F) for the current friction and
contact mode, with the mode re-chosen when the solution contradicts it (the
piston would reverse, break away, hit a stop or leave the bar). The linear
system is solved in closed form, so a substep costs a few microseconds and a
1 ms substep is stable: a calibration runs many times faster than real time.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import dataclass

from firmware_sim.devices.hydraulic.params import PlantParams

PA_PER_BAR = 1e5
#: Lowest gauge pressure, Pa: below it the oil cavitates (absolute pressure ~0).
CAVITATION_PA = -0.95e5
#: |v_A| below this is "motor stopped" for the reported direction, m/s.
DIRECTION_THRESHOLD_M_S = 1e-5

#: A world's load on the finger piston: (x_f_m, v_f_m_s) -> N, or (N, dN/dx in N/m).
ExternalLoad = Callable[[float, float], "float | tuple[float, float]"]


@dataclass(frozen=True)
class PlantTruth:
    """Ground truth (the backdoor): SI units as named."""

    t_s: float
    x_a_m: float
    v_a_m_s: float
    pressure_bar: float  # station pressure (where the drive's sensor sits)
    finger_pressure_bar: float
    x_f_m: float
    v_f_m_s: float
    bar_force_n: float
    external_load_n: float  # the external load hook's force now, N (0 when none is set)
    stuck: bool
    motor_direction: int
    overpressure: bool
    end_stop: bool


@dataclass(frozen=True)
class PlantMeasurement:
    """What the drive node's sensors read: quantised odometer, noisy pressure."""

    x_a_m: float
    pressure_bar: float


class DrivePlant:
    """One drive's physics, stepped by explicit simulated time (``step(dt_s)``)."""

    def __init__(self, params: PlantParams | None = None, *, seed: int | None = None) -> None:
        self.params = params or PlantParams.default()
        p = self.params
        self._rng = random.Random(seed)
        self.t_s = 0.0
        self.x_a_m = 0.0
        self.v_a_m_s = 0.0
        self.p_s_pa = 0.0
        self.p_f_pa = 0.0
        self.x_f_m = 0.0
        self.v_f_m_s = 0.0
        self.stuck = True
        self.overpressure = False
        self._v_target = 0.0
        self.pressure_noise_bar = p.pressure_noise_bar
        self.bar_position_m: float | None = p.contact_position_m
        self.bar_stiffness_n_per_m = p.contact_stiffness_n_per_m
        #: Extra constant load on the finger piston opposing extension, N.
        self.external_force_n = 0.0
        #: A world's load on the piston, replacing the bar when set (module docstring).
        self.external_load: ExternalLoad | None = None
        self._ext_n = 0.0  # the hook's force at the start of this substep
        self._ext_k = 0.0  # and its stiffness
        self._ext_x = 0.0  # at this position
        self._anchor_m = 0.0  # pre-sliding anchor of the seal (effects.presliding)
        self._area_a = p.rack_area_m2
        self._area_f = p.finger_area_m2
        self._g_hose = 1.0 / p.hose_resistance_pa_s_per_m3
        self._g_leak = p.leak_m3_per_s_per_bar / PA_PER_BAR
        self._c_fric = p.coulomb_n_per_bar / PA_PER_BAR  # N/Pa
        self._half_hose = 0.5 * p.hose_volume_m3
        self._lag_h = -1.0  # the substep the motor's lag factor was computed for
        self._lag = 0.0
        self._split: tuple[float, int, float] = (math.nan, 1, 0.0)  # dt -> (n, h) of step()

    # -- inputs -----------------------------------------------------------------------------
    def set_motor(self, velocity_m_s: float) -> None:
        """Rack velocity setpoint (m/s, + pushes oil); clipped to the motor's maximum."""
        if not math.isfinite(velocity_m_s):
            raise ValueError(f"motor setpoint must be finite, got {velocity_m_s}")
        vmax = self.params.motor_max_velocity_m_s
        self._v_target = max(-vmax, min(vmax, velocity_m_s))

    @property
    def motor_setpoint_m_s(self) -> float:
        """The (clipped) rack velocity setpoint."""
        return self._v_target

    def set_contact(self, position_m: float | None,
                    stiffness_n_per_m: float | None = None) -> None:
        """Place the bending bar / object at ``position_m`` of x_F (None removes it)."""
        if position_m is not None and not math.isfinite(position_m):
            raise ValueError(f"contact position must be finite, got {position_m}")
        if stiffness_n_per_m is not None:
            if not stiffness_n_per_m > 0:
                raise ValueError(f"contact stiffness must be > 0, got {stiffness_n_per_m}")
            self.bar_stiffness_n_per_m = stiffness_n_per_m
        self.bar_position_m = position_m

    # -- outputs ----------------------------------------------------------------------------
    @property
    def pressure_bar(self) -> float:
        """True station pressure, bar."""
        return self.p_s_pa / PA_PER_BAR

    @property
    def finger_pressure_bar(self) -> float:
        """True finger-cylinder pressure, bar."""
        return self.p_f_pa / PA_PER_BAR

    @property
    def bar_force_n(self) -> float:
        """Force on the bending bar / object, N."""
        return self._bar_force(self.x_f_m)

    @property
    def motor_direction(self) -> int:
        """Sign of the rack speed (the odometer's direction), -1/0/+1."""
        if self.v_a_m_s > DIRECTION_THRESHOLD_M_S:
            return 1
        if self.v_a_m_s < -DIRECTION_THRESHOLD_M_S:
            return -1
        return 0

    @property
    def end_stop(self) -> bool:
        """True when the rack sits at a travel limit."""
        return self.x_a_m <= 0.0 or self.x_a_m >= self.params.rack_stroke_m

    def truth(self) -> PlantTruth:
        """Snapshot of the true state."""
        return PlantTruth(
            t_s=self.t_s, x_a_m=self.x_a_m, v_a_m_s=self.v_a_m_s,
            pressure_bar=self.pressure_bar, finger_pressure_bar=self.finger_pressure_bar,
            x_f_m=self.x_f_m, v_f_m_s=self.v_f_m_s, bar_force_n=self.bar_force_n,
            external_load_n=(self._load_force(self.x_f_m) if self.external_load is not None
                             else 0.0),
            stuck=self.stuck, motor_direction=self.motor_direction,
            overpressure=self.overpressure, end_stop=self.end_stop,
        )

    def measure(self) -> PlantMeasurement:
        """Sensor readings now: odometer quantised, pressure with noise and ADC steps."""
        p = self.params
        x = self.x_a_m
        if p.odometer_resolution_m > 0:
            x = math.floor(x / p.odometer_resolution_m + 0.5) * p.odometer_resolution_m
        pressure = self.pressure_bar + p.pressure_offset_bar
        if self.pressure_noise_bar > 0:
            pressure += self._rng.gauss(0.0, self.pressure_noise_bar)
        if p.pressure_resolution_bar > 0:
            pressure = (math.floor(pressure / p.pressure_resolution_bar + 0.5)
                        * p.pressure_resolution_bar)
        return PlantMeasurement(x_a_m=x, pressure_bar=pressure)

    # -- integration ------------------------------------------------------------------------
    def step(self, dt_s: float) -> None:
        """Advance by ``dt_s`` seconds of simulated time (split into substeps)."""
        if dt_s == self._split[0]:  # the same step as last time (checked then): its split
            n, h = self._split[1], self._split[2]
        else:
            if not dt_s >= 0 or not math.isfinite(dt_s):
                raise ValueError(f"dt_s must be a finite time >= 0, got {dt_s}")
            n = max(1, math.ceil(dt_s / self.params.max_substep_s - 1e-9))
            h = dt_s / n
            self._split = (dt_s, n, h)
        if h <= 0:
            return
        for _ in range(n):
            self._substep(h)
        self.t_s += dt_s

    def _bar_force(self, x_f: float) -> float:
        if self.external_load is not None:
            return 0.0  # the world's load replaces the bar
        if self.bar_position_m is None or x_f <= self.bar_position_m:
            return 0.0
        return self.bar_stiffness_n_per_m * (x_f - self.bar_position_m)

    def _load_force(self, x_f: float) -> float:
        """Contact force at x_F: the bar's, or the world's linearised load."""
        if self.external_load is None:
            return self._bar_force(x_f)
        return self._ext_n + self._ext_k * (x_f - self._ext_x)

    def _sample_external_load(self) -> None:
        assert self.external_load is not None
        out = self.external_load(self.x_f_m, self.v_f_m_s)
        force, stiffness = out if isinstance(out, tuple) else (out, 0.0)
        if not (math.isfinite(force) and math.isfinite(stiffness) and stiffness >= 0.0):
            raise ValueError(f"external load returned force {force!r} N, stiffness "
                             f"{stiffness!r} N/m: both must be finite, stiffness >= 0")
        self._ext_n, self._ext_k, self._ext_x = float(force), float(stiffness), self.x_f_m

    def _substep(self, h: float) -> None:
        # One implicit Euler substep (module docstring). Written for speed: the TUM hand
        # runs 12 000 of these per simulated second. Parameters are read into locals, and
        # what does not depend on the friction mode (the motor, the compliances, the
        # contact's linearisation, the station node's elimination) is computed once, not
        # per mode tried; every expression keeps the operation order of the plain
        # formulation, so the result is the same to the last bit
        # (tests/firmware_sim/hydraulic/test_plant_stepping.py holds it against that
        # formulation, kept there as its reference).
        p = self.params
        # Motor: velocity servo with lag; the drive refuses to push past its limit.
        target = self._v_target
        self.overpressure = over = (target > 0
                                    and self.p_s_pa / PA_PER_BAR >= p.motor_max_pressure_bar)
        if over:
            target = min(target, 0.0)
        if h != self._lag_h:
            self._lag_h, self._lag = h, 1.0 - math.exp(-h / p.motor_time_constant_s)
        v_a_old = self.v_a_m_s
        self.v_a_m_s = v_a_old = v_a_old + (target - v_a_old) * self._lag
        x_a_old = self.x_a_m
        stroke = p.rack_stroke_m
        x_a = x_a_old + v_a_old * h
        if x_a <= 0.0 or x_a >= stroke:
            x_a = min(max(x_a, 0.0), stroke)
            self.v_a_m_s = 0.0
        v_a = (x_a - x_a_old) / h
        self.x_a_m = x_a

        # Volumes -> compliances (the station cylinder empties as the rack advances);
        # with entrained air the bulk modulus depends on each node's pressure.
        ps_old, pf_old, x = self.p_s_pa, self.p_f_pa, self.x_f_m
        half_hose = self._half_hose
        a_f = self._area_f
        if p.air_fraction <= 0.0:
            e_s = e_f = p.effective_bulk_modulus_pa
        else:
            e_s, e_f = p.bulk_modulus_pa(ps_old), p.bulk_modulus_pa(pf_old)
        c_s = (p.station_dead_volume_m3 + self._area_a * (stroke - x_a) + half_hose) / e_s
        c_f = (p.finger_dead_volume_m3 + a_f * x + half_hose) / e_f
        if p.temperature_drift_c_per_s:
            # The oil warms up: its viscosity, and with it the hose resistance, falls.
            self._g_hose = 1.0 / (p.hose_resistance_pa_s_per_m3 * p.viscosity_factor(self.t_s))
        g = self._g_hose

        # Contact: F = k_b·x − c_b, linear in the new x_F. The bar from the contact state
        # at the start of the step; the world's load linearised.
        external = self.external_load is not None
        if external:
            self._sample_external_load()
            k_b = self._ext_k
            c_b = k_b * self._ext_x - self._ext_n
        else:
            bar = self.bar_position_m
            if bar is not None and x > bar:
                k_b = self.bar_stiffness_n_per_m
                c_b = k_b * bar
            else:
                k_b = c_b = 0.0
        preload = p.spring_preload_n
        ext_force = self.external_force_n
        spring = p.spring_n_per_m
        sigma0 = p.presliding_stiffness_n_per_m
        mode = 0 if self.stuck else (1 if self.v_f_m_s > 0 else -1)
        if mode != 0 and sigma0 > 0:
            # Where the seal's bristles would be anchored if the piston stuck now: its
            # friction (the net force) then sits in a pre-sliding deflection.
            self._anchor_m = x - self._net_force(pf_old, x) / sigma0
        # Station: C_s (P_s − p_s)/h = A_A v_A − G (P_s − P_f)  ->  P_s = a0 + a1 P_f
        cs_h = c_s / h
        den = cs_h + g
        a0 = (cs_h * ps_old + self._area_a * v_a) / den
        a1 = g / den
        # Finger: C_f (P_f − p_f)/h = G (P_s − P_f) − G_L P_f − A_F (X − x)/h, with the
        # piston X = alpha + beta·P_f of the friction mode: the mode-free parts.
        cf_h = c_f / h
        num0 = cf_h * pf_old + g * a0
        den0 = cf_h + g * (1.0 - a1) + self._g_leak
        finger_stroke = p.finger_stroke_m
        x_hold: float | None = None
        for attempt in range(5):
            if mode == 0 and (x_hold is not None or sigma0 <= 0):
                alpha, beta = (x if x_hold is None else x_hold), 0.0
            elif mode == 0:
                # Pre-sliding (LuGre sigma_0, elasto-plastic form): stuck, the seal
                # deflects like a spring from its anchor: sigma0·(x − anchor) = net force.
                d = sigma0 + spring + k_b
                alpha = (sigma0 * self._anchor_m - preload - ext_force + c_b) / d
                beta = a_f / d
            else:
                b_h = p.viscous_n_s_per_m / h
                d = b_h + spring + k_b
                alpha = (b_h * x - preload - ext_force + c_b - mode * p.coulomb_n) / d
                beta = (a_f - mode * self._c_fric) / d
            p_f = (num0 - a_f * (alpha - x) / h) / (den0 + a_f * beta / h)
            p_s = a0 + a1 * p_f
            x_new = alpha + beta * p_f
            if x_hold is not None:
                break  # held at a stop: solved once more, done
            if x_new < 0.0 or x_new > finger_stroke:
                # Hit a stop: held there (stuck against the stop).
                mode = 0
                x_hold = min(max(x_new, 0.0), finger_stroke)
                continue
            if mode == 0:
                # Stuck: the friction carries the net force (pre-sliding deflection
                # included), up to the breakaway level.
                if external:
                    load = self._ext_n + self._ext_k * (x_new - self._ext_x)
                elif bar is not None and x_new > bar:
                    load = self.bar_stiffness_n_per_m * (x_new - bar)
                else:
                    load = 0.0
                net = a_f * p_f - preload - ext_force - spring * x_new - load
                if abs(net) <= p.breakaway_ratio * max(0.0, p.coulomb_n + self._c_fric * p_f):
                    break
                mode = 1 if net > 0 else -1  # breaks away
            elif (x_new - x) * mode > 0:
                break
            else:
                mode = 0  # would reverse: the piston stops and sticks
            if attempt == 3:
                break  # four modes tried: the last solution stands (the mode as re-chosen)
        # Oil cannot be pulled below vapour pressure: the column cavitates instead.
        self.p_s_pa, self.p_f_pa = max(p_s, CAVITATION_PA), max(p_f, CAVITATION_PA)
        self.v_f_m_s = (x_new - x) / h
        self.x_f_m = x_new
        self.stuck = mode == 0

    def _coulomb_n(self, p_f_pa: float) -> float:
        return max(0.0, self.params.coulomb_n + self._c_fric * p_f_pa)

    def _net_force(self, p_f: float, x_f: float) -> float:
        """Pressure force minus spring and contact force on the finger piston, N."""
        p = self.params
        return (self._area_f * p_f - p.spring_preload_n - self.external_force_n
                - p.spring_n_per_m * x_f - self._load_force(x_f))
