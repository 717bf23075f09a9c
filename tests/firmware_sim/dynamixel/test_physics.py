"""Motor model and firmware controllers, driven through the pty on a fake clock (bus.step)."""

from __future__ import annotations

import itertools
import math

from firmware_sim.devices.dynamixel.models import servo_model
from firmware_sim.devices.dynamixel.motor import REST_SPEED_RAD_S, GearMotor
from protocols.dynamixel import ALERT_BIT, read, write

OVERLOAD = 0x20
OVERHEATING = 0x04


def u32(value: int) -> bytes:
    return value.to_bytes(4, "little", signed=True)


def s32(data: bytes) -> int:
    return int.from_bytes(data, "little", signed=True)


def test_motor_constants_reproduce_datasheet():
    """Free-running at 12 V reaches the no-load speed; blocked, it draws the stall current."""
    for number in (1020, 311):
        model = servo_model(number)
        k = model.motor
        motor = GearMotor(k)
        for _ in range(2000):
            motor.step(1e-3, k.nominal_voltage_v, 0.0)
        assert math.isclose(motor.velocity_rad_s, k.no_load_speed_rad_s, rel_tol=1e-3)
        blocked = GearMotor(k)
        for _ in range(3000):  # a stiff, damped wall at angle 0
            angle, velocity = blocked.position_rad, blocked.velocity_rad_s
            blocked.step(1e-3, k.nominal_voltage_v, -2000.0 * max(0.0, angle) - 20.0 * velocity)
        assert blocked.velocity_rad_s == 0.0
        assert math.isclose(blocked.current_a, k.stall_current_a, rel_tol=1e-9)
        # The datasheet stall torque is the kinetic one: after the load-dependent loss k_l.
        assert math.isclose(blocked.current_a * k.torque_constant_nm_per_a
                            * (1 - k.load_friction), k.stall_torque_nm)
        # The wall takes the motor torque less a friction between the kinetic budget (no
        # Stribeck excess) and the breakaway one (MX-64: a shaft creeping into the wall
        # stops where s(w) -> 1, i.e. at the breakaway budget).
        tau_m = blocked.current_a * k.torque_constant_nm_per_a
        wall_nm = 2000.0 * blocked.position_rad
        kinetic = k.friction_torque_nm + k.load_friction * tau_m
        # (a breakaway slower than REST_SPEED_RAD_S in one tick counts as held)
        slack = 2 * REST_SPEED_RAD_S * k.inertia_kg_m2 / 1e-3
        breakaway = k.friction_budget_nm(0.0, tau_m)
        assert tau_m - breakaway - slack <= wall_nm <= tau_m - kinetic + slack


def test_position_step_converges_with_profile(make_bus):
    bus, c = make_bus(ids=[1])
    c.one(write(1, 112, u32(100)))  # Profile Velocity 100 x 0.229 rpm
    c.one(write(1, 108, u32(50)))  # Profile Acceleration
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 116, u32(3000)))
    bus.step(0.1)
    status = c.one(read(1, 123, 1)).params[0]
    assert status & 0x02 and status >> 4 == 3  # profile ongoing, trapezoidal
    assert c.one(read(1, 122, 1)).params == b"\x01"
    bus.step(0.6)
    # Cruise speed follows Profile Velocity.
    assert abs(s32(c.one(read(1, 128, 4)).params) - 100) <= 3
    bus.step(3.0)
    position = s32(c.one(read(1, 132, 4)).params)
    assert abs(position - 3000) <= 4
    assert c.one(read(1, 122, 1)).params == b"\x00"
    assert c.one(read(1, 123, 1)).params[0] & 0x01  # in position
    assert abs(s32(c.one(read(1, 140, 4)).params) - 3000) == 0  # Position Trajectory at goal
    truth = bus.servos[1].position_rad
    assert math.isclose(truth, position * 2 * math.pi / 4096, abs_tol=2 * math.pi / 4096)


def test_unprofiled_step_runs_at_no_load_speed(make_bus):
    bus, c = make_bus(ids=[1])
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 116, u32(4000)))
    bus.step(0.4)
    rpm = s32(c.one(read(1, 128, 4)).params) * 0.229
    assert math.isclose(rpm, 46.0, rel_tol=0.05)  # XM430-W350 at 12 V, full PWM
    assert s32(c.one(read(1, 124, 2)).params) == 885


def test_time_based_profile_duration(make_bus):
    bus, c = make_bus(ids=[1])
    c.one(write(1, 10, b"\x04"))  # Drive Mode bit 2: time-based profile
    c.one(write(1, 112, u32(1000)))  # whole move 1000 ms
    c.one(write(1, 108, u32(300)))  # acceleration time 300 ms
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 116, u32(1000)))
    bus.step(0.5)
    half = s32(c.one(read(1, 140, 4)).params)  # Position Trajectory at t = 0.5 s
    assert 400 <= half <= 600  # symmetric trapezoid: midway at half time
    bus.step(0.45)
    assert c.one(read(1, 123, 1)).params[0] & 0x02  # still ongoing at 0.95 s
    bus.step(0.1)
    assert not c.one(read(1, 123, 1)).params[0] & 0x02  # done after 1.0 s
    assert s32(c.one(read(1, 140, 4)).params) == 1000


def test_velocity_mode_and_reverse_drive_mode(make_bus):
    bus, c = make_bus(ids=[1])
    c.one(write(1, 11, b"\x01"))
    c.one(write(1, 10, b"\x01"))  # reverse direction
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 104, u32(80)))
    bus.step(2.0)
    assert abs(s32(c.one(read(1, 128, 4)).params) - 80) <= 2
    assert bus.servos[1].velocity_rad_s < 0  # the shaft turns the other way
    assert c.one(write(1, 104, u32(500))).error == 6  # above Velocity Limit 200: Data Limit


def test_current_mode_holds_current_against_wall(make_bus):
    bus, c = make_bus(ids=[1])
    servo = bus.servos[1]
    def wall(angle: float, velocity: float) -> float:  # spring-damper contact beyond 0.3 rad
        return -50.0 * (angle - 0.3) - 2.0 * velocity if angle > 0.3 else 0.0

    servo.load_torque_fn = wall
    c.one(write(1, 11, b"\x00"))
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 102, (300).to_bytes(2, "little")))
    bus.step(2.0)
    current = s32(c.one(read(1, 126, 2)).params + b"\x00\x00")
    assert abs(current - 300) <= 3
    # Static balance against the wall: k_t * i = spring torque (+ friction).
    k = servo.model.motor
    torque = 300 * 2.69e-3 * k.torque_constant_nm_per_a
    deflection = servo.position_rad - 0.3
    assert math.isclose(50.0 * deflection, torque, abs_tol=k.friction_torque_nm * 1.01)
    assert abs(servo.velocity_rad_s) < 1e-6


def test_pwm_mode(make_bus):
    bus, c = make_bus(ids=[1])
    c.one(write(1, 11, b"\x10"))
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 100, (442).to_bytes(2, "little")))  # ~50 %
    bus.step(1.0)
    rpm = s32(c.one(read(1, 128, 4)).params) * 0.229
    assert 20 < rpm < 24  # about half the no-load speed


def test_grasp_stalls_motor_and_overload_shuts_down(make_bus):
    """A rigid object in the way: motion stops, current climbs to the limit, then Overload."""
    bus, c = make_bus(ids=[1])
    servo = bus.servos[1]
    contact_rad = 1.0

    def obstacle(angle: float, velocity: float) -> float:  # very stiff object, some damping
        if angle <= contact_rad:
            return 0.0
        return -400.0 * (angle - contact_rad) - 5.0 * velocity

    servo.load_torque_fn = obstacle
    c.one(write(1, 11, b"\x05"))  # current-based position
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 102, (400).to_bytes(2, "little")))  # grasp current 1.08 A
    c.one(write(1, 116, u32(2048)))  # goal beyond the object (pi rad)
    bus.step(0.5)
    current = s32(c.one(read(1, 126, 2)).params + b"\x00\x00")
    assert abs(current - 400) <= 5  # held at the goal-current limit
    assert servo.position_rad < contact_rad + 0.02  # motion stopped at the object
    assert abs(servo.velocity_rad_s) < 1e-3
    assert c.one(read(1, 70, 1)).params == b"\x00"
    stalled_s = 0.5
    while not servo.hardware_error and stalled_s < 2.0:  # overload_time_s = 1 s at the limit
        bus.step(0.01)
        stalled_s += 0.01
    assert 1.0 < stalled_s < 1.5  # the stall began during the first 0.5 s
    reply = c.one(read(1, 70, 1))
    assert reply.params[0] & OVERLOAD and reply.error & ALERT_BIT
    assert c.one(read(1, 64, 1)).params == b"\x00"  # torque off (Shutdown mask)
    pressed = servo.position_rad
    bus.step(0.2)
    assert servo.current_a == 0.0
    assert servo.position_rad < pressed  # the object pushes the free shaft back


def test_overload_not_in_shutdown_mask_keeps_torque(make_bus):
    bus, c = make_bus(ids=[1])
    servo = bus.servos[1]
    servo.load_torque_fn = lambda a, v: -400.0 * (a - 0.5) - 5.0 * v if a > 0.5 else 0.0
    c.one(write(1, 63, b"\x14"))  # Shutdown without Overload (jsk_aerial_robot#281 style)
    c.one(write(1, 11, b"\x05"))
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 102, (400).to_bytes(2, "little")))
    c.one(write(1, 116, u32(2048)))
    bus.step(2.0)
    reply = c.one(read(1, 70, 1))
    assert reply.params[0] & OVERLOAD and reply.error & ALERT_BIT
    assert c.one(read(1, 64, 1)).params == b"\x01"  # still gripping


def test_temperature_rises_with_current_until_overheating(make_bus):
    bus, c = make_bus(ids=[1])
    servo = bus.servos[1]
    servo.load_torque_fn = lambda a, v: -400.0 * (a - 0.2) - 5.0 * v if a > 0.2 else 0.0
    c.one(write(1, 11, b"\x00"))
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 102, (800).to_bytes(2, "little")))  # 2.15 A, below the 1193 limit
    start_c = c.one(read(1, 146, 1)).params[0]
    bus.step(30.0)
    warmer_c = c.one(read(1, 146, 1)).params[0]
    assert warmer_c > start_c + 5
    bus.step(600.0)  # fast-forwarded while the stalled shaft is at rest
    reply = c.one(read(1, 70, 1))
    assert reply.params[0] & OVERHEATING
    assert c.one(read(1, 64, 1)).params == b"\x00"
    hot_c = servo.temperature_c
    bus.step(60.0)
    assert servo.temperature_c < hot_c  # cooling with torque off


def test_mx64_protocol1_joint_mode(make_bus):
    bus, c = make_bus(model="MX-64", ids=[1], protocol=1)
    from protocols.dynamixel import protocol1 as p1

    assert c.transact(p1.write(1, 24, b"\x01"))[0].error == 0
    assert c.transact(p1.write(1, 30, (3000).to_bytes(2, "little")))[0].error == 0
    bus.step(2.0)
    position = int.from_bytes(c.transact(p1.read(1, 36, 2))[0].params, "little")
    assert abs(position - 3000) <= 8
    # Goal outside the angle limits -> Angle Limit error bit.
    c.transact(p1.write(1, 24, b"\x00"))
    c.transact(p1.write(1, 8, (3500).to_bytes(2, "little")))  # CCW Angle Limit
    c.transact(p1.write(1, 24, b"\x01"))
    assert c.transact(p1.write(1, 30, (3800).to_bytes(2, "little")))[0].error == 0x02


def test_mx64_protocol1_wheel_mode_and_load(make_bus):
    bus, c = make_bus(model="MX-64", ids=[1], protocol=1)
    from protocols.dynamixel import protocol1 as p1

    c.transact(p1.write(1, 6, b"\x00\x00\x00\x00"))  # CW = CCW = 0: wheel mode
    c.transact(p1.write(1, 24, b"\x01"))
    c.transact(p1.write(1, 32, (1024 | 200).to_bytes(2, "little")))  # CW, 200 x 0.114 rpm
    bus.step(2.0)
    speed = int.from_bytes(c.transact(p1.read(1, 38, 2))[0].params, "little")
    assert speed & 0x400  # CW
    assert abs((speed & 0x3FF) * 0.11 - 200 * 0.114) < 1.0
    load = int.from_bytes(c.transact(p1.read(1, 40, 2))[0].params, "little")
    assert (load & 0x3FF) < 100  # free running: small load


def test_steady_spin_is_fast_forwarded_exactly(make_bus):
    """A free spin skipped in closed form lands where tick-by-tick integration does."""
    finals = []
    for chunk_s in (0.001, 5.0):  # many tiny steps vs one large step (skipped)
        bus, _ = make_bus(ids=[1])
        servo = bus.servos[1]
        servo.write_item("Operating Mode", 1)
        servo.write_item("Torque Enable", 1)
        servo.write_item("Goal Velocity", 100)
        bus.step(2.0)
        for _ in range(round(5.0 / chunk_s)):
            bus.step(chunk_s)
        finals.append((servo.position_rad, servo.sim_time_s, servo.velocity_rad_s))
    (p_ticks, t_ticks, v_ticks), (p_skip, t_skip, _) = finals
    # Float carry may leave the two runs one tick apart in time: compare at equal time.
    assert math.isclose(p_skip, p_ticks + v_ticks * (t_skip - t_ticks), rel_tol=1e-7)


def test_motor_model_against_datasheet_at_other_voltages():
    """The 12 V-fitted DC model predicts the 11.1 V and 14.8 V datasheet points.

    Independent data (reference/dynamixel.md §2.4, e-manual _data/dxl_x_info.yml);
    the linear model is within 6 % (XM430 stall torque at 14.8 V: 5.05 vs 4.8 N·m),
    except the XL330-M288's 3.7 V stall torque (0.385 vs 0.42 N·m, -8.4 %: its
    datasheet torque per ampere is not constant, 0.378 at 3.7 V vs 0.354 N·m/A at 5 V).
    """
    tolerance = {1200: 0.09}
    for number in (1020, 311, 1030, 1200, 1240):
        model = servo_model(number)
        k = model.motor
        for volts, stall_nm, _, no_load_rpm in model.info.curve:
            stall = volts / k.resistance_ohm * k.output_torque_per_a  # kinetic stall, after k_l
            free = GearMotor(k)
            for _ in range(2000):
                free.step(1e-3, volts, 0.0)
            rpm = free.velocity_rad_s * 60 / (2 * math.pi)
            assert math.isclose(stall, stall_nm, rel_tol=tolerance.get(number, 0.06)), \
                (number, volts, stall)
            assert math.isclose(rpm, no_load_rpm, rel_tol=0.06), (number, volts, rpm)


def test_torque_on_by_goal_update(make_bus):
    bus, c = make_bus(ids=[1])
    c.one(write(1, 10, b"\x08"))  # Drive Mode bit 3
    assert c.one(read(1, 64, 1)).params == b"\x00"
    c.one(write(1, 116, u32(1200)))
    assert c.one(read(1, 64, 1)).params == b"\x01"
    bus.step(1.5)
    assert abs(s32(c.one(read(1, 132, 4)).params) - 1200) <= 4


def test_homing_offset_shifts_present_position(make_bus):
    bus, c = make_bus(ids=[1])
    before = s32(c.one(read(1, 132, 4)).params)
    c.one(write(1, 20, u32(1000)))  # Homing Offset, pulses
    assert s32(c.one(read(1, 132, 4)).params) == before + 1000
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 116, u32(3000)))
    bus.step(2.0)
    assert abs(s32(c.one(read(1, 132, 4)).params) - 3000) <= 4
    # The shaft itself sits 1000 pulses lower (plus the fold into one turn at torque-on).
    shaft_pulses = bus.servos[1].position_rad / (2 * math.pi / 4096)
    assert abs(shaft_pulses - 2000) <= 4


def test_pwm_mode_stall_at_full_output_overloads(make_bus):
    bus, c = make_bus(ids=[1])
    servo = bus.servos[1]
    servo.load_torque_fn = lambda a, v: -400.0 * (a - 0.3) - 5.0 * v if a > 0.3 else 0.0
    c.one(write(1, 11, b"\x10"))
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 100, (885).to_bytes(2, "little")))
    bus.step(0.5)
    assert abs(servo.current_a - servo.model.motor.stall_current_a) < 0.01  # stalled
    bus.step(1.0)
    assert c.one(read(1, 70, 1)).params[0] & OVERLOAD


def test_gear_friction_is_dissipative_and_never_reverses_motion():
    """MX-64 friction (bam m6): static >= kinetic at every torque; a coasting shaft loses
    speed monotonically, never changes direction and comes to an exact rest, at the 1 ms
    tick and at ten times it (the step does not depend on the tick being small)."""
    k = servo_model(311).motor
    for tau_m in (0.0, 0.5, 2.0, 8.0):
        static = k.friction_budget_nm(0.0, tau_m)
        for omega in (1e-4, 0.1, 1.0, 2.575, 6.6, 20.0):
            assert k.friction_budget_nm(omega, tau_m) <= static
            assert k.friction_budget_nm(-omega, tau_m) == k.friction_budget_nm(omega, tau_m)
    for dt in (1e-3, 1e-2):
        for current in (0.0, 0.5, -0.5):  # torque off; a current loop braking / pushing
            motor = GearMotor(k)
            motor.velocity_rad_s = k.no_load_speed_rad_s
            load = -k.torque_constant_nm_per_a * current  # the load cancels the motor torque
            speeds = []
            for _ in range(int(2.0 / dt)):
                motor.step(dt, 0.0, load, free=current == 0.0,
                           current_a=None if current == 0.0 else current)
                speeds.append(motor.velocity_rad_s)
            assert all(0.0 <= b <= a for a, b in itertools.pairwise(speeds))
            assert speeds[-1] == 0.0, (dt, current)
