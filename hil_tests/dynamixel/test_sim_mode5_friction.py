"""MX-64 in current-based position mode (5), P-only as shipped: gear friction stops the ring.

Setting of the RUTH tendon servo: MX-64(2.0), Operating Mode 5, Position P Gain 850
(the factory default), I = D = 0, Goal Current 0.6 A (179 units of 3.36 mA),
Profile Velocity 0, a move of 1024 ticks (90°) from rest: the shaft runs into the
goal near its voltage-limited speed, as the tendon does on a release.

Bound, derived from the motor model (motor.py, README "Motor model"): past the
goal the position loop's demand reverses and clips at the Goal Current I beyond
the band b = I / KPP ticks (KPP = P / 128 Goal Current units per tick). Inside
the band motor torque and friction both oppose the motion (decelerating the
shaft, never reversing it); beyond it the motor brakes with k_t·I and the
load-dependent friction adds k_l·k_t·I, so the shaft stops within

    overshoot <= b + J·w_a² / (2·(1 + k_l)·k_t·I)

ticks (converted with q rad per tick), w_a the largest speed of the approach
(measured: the simulator's shaft truth), viscous and Stribeck friction ignored
(they only shorten it). Once stopped inside the band, static friction holds the
shaft where |K·e|·(1 - k_l - k_ls) <= tau_c + tau_s (K = KPP·c·k_t N·m per tick).
The same servo with the friction the simulator had before (Coulomb 1 % of stall
torque only) overshoots that bound (taken at its own approach speed) and still
rings half a second later; it is run here too so that the bound is seen to
discriminate.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from firmware_sim.clock import SteppedClock
from firmware_sim.devices.dynamixel import SimulatedDynamixelBus
from firmware_sim.devices.dynamixel.motor import GearMotor, MotorConstants
from handctl.drivers.dynamixel import DynamixelBus

GOAL_CURRENT = 179  # x 3.36 mA = 0.60 A, the demo's tendon effort
STEP = 1024  # ticks: 90°
SAMPLE_S = 0.002
DURATION_S = 1.5


def _run(today_friction: bool) -> tuple[list[tuple[float, int]], float, MotorConstants, int]:
    """Trace (t, ticks from the goal) read over the pty, approach speed, constants, P gain."""
    clock = SteppedClock()
    with SimulatedDynamixelBus(model="MX-64", ids=[1], baud=1_000_000, wire_timing=False,
                               clock=clock) as sim, \
            DynamixelBus(sim.endpoint.path, 1_000_000, host_latency_s=0.05) as bus:
        servo = sim.servos[1]
        k = servo.model.motor
        if today_friction:  # the simulator's friction before Rhoban/bam's was used
            k = replace(k, coulomb_friction_fraction=0.01, static_friction_ratio=1.2,
                        stribeck_friction_nm=0.0, stribeck_speed_rad_s=0.0,
                        load_friction=0.0, load_friction_stribeck=0.0,
                        viscous_friction_nm_s_per_rad=0.0)
            servo.motor = GearMotor(k)
        bus.write(1, "Operating Mode", 5)
        p_gain = bus.read(1, "Position P Gain")  # as shipped: not written
        assert bus.read(1, "Position D Gain") == 0 and bus.read(1, "Position I Gain") == 0
        bus.write(1, "Goal Current", GOAL_CURRENT)
        bus.write(1, "Torque Enable", 1)
        goal = bus.read(1, "Present Position") + STEP
        bus.write(1, "Goal Position", goal)
        trace, approach = [], 0.0
        t = 0.0
        while t < DURATION_S:
            clock.advance(SAMPLE_S)
            t += SAMPLE_S
            error = bus.read(1, "Present Position") - goal
            if error < 0:
                approach = max(approach, abs(servo.velocity_rad_s))
            trace.append((t, error))
    return trace, approach, k, p_gain


def _bounds(k: MotorConstants, p_gain: int, approach_rad_s: float) -> tuple[float, float]:
    """(overshoot bound, static dead band), ticks."""
    q = 2 * math.pi / 4096
    c = 0.00336  # A per Goal Current unit (MX-64)
    kpp = p_gain / 128
    current = GOAL_CURRENT * c
    band = GOAL_CURRENT / kpp
    brake = (1 + k.load_friction) * k.torque_constant_nm_per_a * current
    stop = k.inertia_kg_m2 * approach_rad_s ** 2 / (2 * brake) / q
    per_tick = kpp * c * k.torque_constant_nm_per_a
    dead = (k.friction_torque_nm + k.static_excess_nm) / (
        per_tick * (1 - k.load_friction - k.load_friction_stribeck))
    return band + stop, dead


@pytest.mark.backdoor("dynamixel")
def test_mx64_mode5_p_only_stops_within_the_friction_bound() -> None:
    trace, approach, k, p_gain = _run(today_friction=False)
    bound, dead = _bounds(k, p_gain, approach)
    peak_t, peak = max(trace, key=lambda s: s[1])
    late = [e for t, e in trace if t >= peak_t + 0.5]
    print(f"bam friction: P {p_gain}, approach {approach:.2f} rad/s, overshoot {peak} ticks "
          f"({peak * 360 / 4096:.1f}°) at {peak_t:.3f} s, bound {bound:.1f} ticks, static "
          f"dead band {dead:.1f} ticks, final error {trace[-1][1]} ticks, "
          f"0.5 s after the peak {min(late)}..{max(late)} ticks")
    assert approach > 0.5 * k.no_load_speed_rad_s  # it did run into the goal at speed
    assert 0 < peak < bound
    # at rest half a second after the peak, held by static friction within its dead band
    assert max(late) == min(late)
    assert abs(late[-1]) <= dead + 1  # +1: Present Position rounds to a tick

    before, approach0, _, _ = _run(today_friction=True)
    bound0, _ = _bounds(k, p_gain, approach0)  # the friction model's bound at its speed
    peak0_t, peak0 = max(before, key=lambda s: s[1])
    late0 = [e for t, e in before if t >= peak0_t + 0.5]
    print(f"Coulomb-only friction: approach {approach0:.2f} rad/s, overshoot {peak0} ticks "
          f"({peak0 * 360 / 4096:.1f}°) at {peak0_t:.3f} s, bound {bound0:.1f} ticks, "
          f"0.5 s after the peak {min(late0)}..{max(late0)} ticks")
    assert peak0 > bound0  # without the load-dependent friction it overshoots the bound
    assert max(late0) - min(late0) > 2 * dead  # and that servo still rings
