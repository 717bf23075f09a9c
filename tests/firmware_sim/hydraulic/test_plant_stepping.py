"""The optimised plant substep agrees with the plain formulation over whole trajectories.

``ReferencePlant`` (below) is the substep as it was written before the speed
work (commit b4918cc), kept verbatim. Both plants get the same inputs every millisecond through
trajectories that visit every branch of the step: sliding both ways, sticking
and breaking away, the bar contact, the world's load hook (with and without a
stiffness), a finger-stroke stop, the rack's end stop, the drive's pressure
cut-off, cavitation, entrained air, pre-sliding, leakage and warming oil.
Tolerance: 1e-12 relative (plus 1e-18 absolute) on every state after every
step; the rewrite keeps each expression's operation order, so in practice they
agree to the last bit, and any real change of the physics shows as far more.
"""

import math

import pytest

from firmware_sim.devices.hydraulic.params import PlantParams
from firmware_sim.devices.hydraulic.plant import CAVITATION_PA, DrivePlant


class ReferencePlant(DrivePlant):
    """:class:`DrivePlant` with the original substep (and its helpers)."""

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

    def _coulomb_n(self, p_f_pa: float) -> float:
        return max(0.0, self.params.coulomb_n + self._c_fric * p_f_pa)

    def _substep(self, h: float) -> None:
        p = self.params
        # Motor: velocity servo with lag; the drive refuses to push past its limit.
        target = self._v_target
        self.overpressure = target > 0 and self.pressure_bar >= p.motor_max_pressure_bar
        if self.overpressure:
            target = min(target, 0.0)
        self.v_a_m_s += (target - self.v_a_m_s) * (1.0 - math.exp(-h / p.motor_time_constant_s))
        x_a = self.x_a_m + self.v_a_m_s * h
        if x_a <= 0.0 or x_a >= p.rack_stroke_m:
            x_a = min(max(x_a, 0.0), p.rack_stroke_m)
            self.v_a_m_s = 0.0
        v_a = (x_a - self.x_a_m) / h
        self.x_a_m = x_a

        # Volumes -> compliances (the station cylinder empties as the rack advances);
        # with entrained air the bulk modulus depends on each node's pressure.
        half_hose = 0.5 * p.hose_volume_m3
        c_s = ((p.station_dead_volume_m3 + self._area_a * (p.rack_stroke_m - x_a) + half_hose)
               / p.bulk_modulus_pa(self.p_s_pa))
        c_f = ((p.finger_dead_volume_m3 + self._area_f * self.x_f_m + half_hose)
               / p.bulk_modulus_pa(self.p_f_pa))
        if p.temperature_drift_c_per_s:
            # The oil warms up: its viscosity, and with it the hose resistance, falls.
            self._g_hose = 1.0 / (p.hose_resistance_pa_s_per_m3 * p.viscosity_factor(self.t_s))

        if self.external_load is not None:
            self._sample_external_load()
        x = self.x_f_m
        mode = 0 if self.stuck else (1 if self.v_f_m_s > 0 else -1)
        if mode != 0 and p.presliding_stiffness_n_per_m > 0:
            # Where the seal's bristles would be anchored if the piston stuck now: its
            # friction (the net force) then sits in a pre-sliding deflection.
            self._anchor_m = x - self._net_force(self.p_f_pa, x) / p.presliding_stiffness_n_per_m
        for _ in range(4):
            p_s, p_f, x_new = self._solve(h, v_a, c_s, c_f, mode)
            if x_new < 0.0 or x_new > p.finger_stroke_m:
                # Hit a stop: held there (stuck against the stop).
                mode = 0
                p_s, p_f, x_new = self._solve(h, v_a, c_s, c_f, 0,
                                              x_hold=min(max(x_new, 0.0), p.finger_stroke_m))
                break
            if mode == 0:
                # Stuck: the friction carries the net force (pre-sliding deflection
                # included), up to the breakaway level.
                net = self._net_force(p_f, x_new)
                if abs(net) <= p.breakaway_ratio * self._coulomb_n(p_f):
                    break
                mode = 1 if net > 0 else -1  # breaks away
                continue
            if (x_new - x) * mode > 0:
                break
            mode = 0  # would reverse: the piston stops and sticks
        # Oil cannot be pulled below vapour pressure: the column cavitates instead.
        self.p_s_pa, self.p_f_pa = max(p_s, CAVITATION_PA), max(p_f, CAVITATION_PA)
        self.v_f_m_s = (x_new - x) / h
        self.x_f_m = x_new
        self.stuck = mode == 0

    def _net_force(self, p_f: float, x_f: float) -> float:
        """Pressure force minus spring and contact force on the finger piston, N."""
        p = self.params
        return (self._area_f * p_f - p.spring_preload_n - self.external_force_n
                - p.spring_n_per_m * x_f - self._load_force(x_f))

    def _solve(self, h: float, v_a: float, c_s: float, c_f: float, mode: int,
               x_hold: float | None = None) -> tuple[float, float, float]:
        """Implicit Euler step for friction mode (0 stuck, ±1 sliding): (p_s, p_f, x_F)."""
        p = self.params
        x = self.x_f_m
        a_f = self._area_f
        g = self._g_hose
        # Contact: F = k_b·x − c_b, linear in the new x_F. The bar from the
        # contact state at the start of the step; the world's load linearised.
        if self.external_load is not None:
            k_b = self._ext_k
            c_b = k_b * self._ext_x - self._ext_n
        else:
            contact = self.bar_position_m is not None and x > self.bar_position_m
            k_b = self.bar_stiffness_n_per_m if contact else 0.0
            c_b = k_b * (self.bar_position_m or 0.0) if contact else 0.0
        sigma0 = p.presliding_stiffness_n_per_m
        if mode == 0 and (x_hold is not None or sigma0 <= 0):
            alpha, beta = (x if x_hold is None else x_hold), 0.0
        elif mode == 0:
            # Pre-sliding (LuGre sigma_0, elasto-plastic form): stuck, the seal deflects
            # like a spring from its anchor: sigma0·(x − anchor) = net force.
            d = sigma0 + p.spring_n_per_m + k_b
            alpha = (sigma0 * self._anchor_m - p.spring_preload_n - self.external_force_n
                     + c_b) / d
            beta = a_f / d
        else:
            b_h = p.viscous_n_s_per_m / h
            d = b_h + p.spring_n_per_m + k_b
            alpha = (b_h * x - p.spring_preload_n - self.external_force_n + c_b
                     - mode * p.coulomb_n) / d
            beta = (a_f - mode * self._c_fric) / d
        # Station: C_s (P_s − p_s)/h = A_A v_A − G (P_s − P_f)  ->  P_s = a0 + a1 P_f
        cs_h = c_s / h
        den = cs_h + g
        a0 = (cs_h * self.p_s_pa + self._area_a * v_a) / den
        a1 = g / den
        # Finger: C_f (P_f − p_f)/h = G (P_s − P_f) − G_L P_f − A_F (X − x)/h
        cf_h = c_f / h
        p_f = ((cf_h * self.p_f_pa + g * a0 - a_f * (alpha - x) / h)
               / (cf_h + g * (1.0 - a1) + self._g_leak + a_f * beta / h))
        p_s = a0 + a1 * p_f
        return p_s, p_f, alpha + beta * p_f


REL, ABS = 1e-12, 1e-18
STATE = ("x_a_m", "v_a_m_s", "p_s_pa", "p_f_pa", "x_f_m", "v_f_m_s", "_anchor_m")
FLAGS = ("stuck", "overpressure")


def _drive(plant: DrivePlant, script, dt_s: float = 1e-3):
    """Apply the script [(seconds, motor m/s), ...]; the states after every step."""
    out = []
    for seconds, speed in script:
        plant.set_motor(speed)
        for _ in range(round(seconds / dt_s)):
            plant.step(dt_s)
            out.append((tuple(getattr(plant, k) for k in STATE),
                        tuple(getattr(plant, k) for k in FLAGS)))
    return out


def _agree(params: PlantParams, script, setup=None, dt_s: float = 1e-3) -> int:
    new, ref = DrivePlant(params, seed=1), ReferencePlant(params, seed=1)
    if setup is not None:
        setup(new)
        setup(ref)
    a, b = _drive(new, script, dt_s), _drive(ref, script, dt_s)
    switches = 0
    for k, ((sa, fa), (sb, fb)) in enumerate(zip(a, b, strict=True)):
        assert fa == fb, f"step {k}: flags {dict(zip(FLAGS, fa, strict=True))} vs reference"
        for name, x, y in zip(STATE, sa, sb, strict=True):
            assert x == pytest.approx(y, rel=REL, abs=ABS), f"step {k}: {name} {x} vs {y}"
        if k and fa != a[k - 1][1]:
            switches += 1
    return switches


QUIET = PlantParams.default().replace(pressure_noise_bar=0.0)
PRESS_AND_RELEASE = [(0.3, 0.01), (0.2, 0.0), (0.3, 0.03), (0.2, -0.02), (0.3, 0.002),
                     (0.4, -0.05), (0.2, 0.0)]


def test_bar_contact_stick_slip_and_cutoff():
    # mode switches happen (otherwise the test would not visit the friction branches)
    assert _agree(QUIET, [*PRESS_AND_RELEASE, (1.0, 0.05)]) >= 4


def test_no_contact_runs_into_the_finger_stroke_and_the_rack_end():
    params = QUIET.replace(contact_position_m=None)
    _agree(params, [(0.8, 0.05), (0.3, 0.0), (1.0, -0.05), (0.2, 0.05)])


def test_effects_air_presliding_leak_and_warming():
    params = QUIET.replace(air_fraction=0.02, presliding_stiffness_n_per_m=5e4,
                           leak_m3_per_s_per_bar=2e-10, temperature_drift_c_per_s=0.5)
    assert _agree(params, PRESS_AND_RELEASE) >= 2


def test_world_load_hook_with_stiffness_and_external_force():
    def setup(plant: DrivePlant) -> None:
        plant.external_force_n = 1.5

        def load(x: float, v: float) -> tuple[float, float]:
            over = x - 0.003
            if over <= 0:
                return 0.0, 0.0
            return 3e4 * over + 2e6 * over * over, 3e4 + 4e6 * over

        plant.external_load = load
    _agree(QUIET.replace(contact_position_m=None), PRESS_AND_RELEASE, setup)


def test_world_load_hook_force_only():
    def setup(plant: DrivePlant) -> None:
        plant.external_load = lambda x, v: 2.0 + 500.0 * math.sin(200.0 * x)
    _agree(QUIET.replace(contact_position_m=None), PRESS_AND_RELEASE, setup)


def test_other_substeps_and_cavitation():
    # a fast pull on a soft column cavitates; 0.4 ms and 2.5 ms steps (several substeps
    # per step, and one longer than the 1 ms default's substep)
    params = QUIET.replace(contact_position_m=None, max_substep_s=4e-4)
    _agree(params, [(0.1, 0.05), (0.2, -0.05)], dt_s=2.5e-3)
    _agree(QUIET, PRESS_AND_RELEASE, dt_s=0.4e-3)
