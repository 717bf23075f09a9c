"""The one device shape: clock, fault specs, pure firmware, backdoor operations."""

from __future__ import annotations

import math

import pytest

from firmware_sim.backdoor import BackdoorError
from firmware_sim.clock import REAL_TIME, SteppedClock
from firmware_sim.devices.dynamixel import (
    DynamixelFirmware,
    SimulatedDynamixelBus,
    dynamixel_backdoor,
    parse_faults,
)
from firmware_sim.devices.dynamixel.factory import make_servo
from firmware_sim.devices.dynamixel.models import servo_model
from firmware_sim.faults import FaultSpecError
from protocols.dynamixel import (
    Protocol2Parser,
    StatusPacket,
    fast_sync_read,
    ping,
    read,
    sync_read,
    write,
)


def u32(value: int) -> bytes:
    return value.to_bytes(4, "little", signed=True)


def _moving(bus: SimulatedDynamixelBus, sid: int = 1, goal: int = 3000) -> None:
    servo = bus.servos[sid]
    servo.write_item("Torque Enable", 1)
    servo.write_item("Goal Position", goal)


def test_stepped_clock_moves_servos_only_when_it_advances(make_bus):
    clock = SteppedClock()
    bus, c = make_bus(ids=[1], clock=clock)
    _moving(bus)
    before = bus.servos[1].position_rad
    for _ in range(20):  # requests and backdoor reads do not move time
        c.one(read(1, 132, 4))
    assert bus.servos[1].position_rad == before
    clock.advance(0.05)
    assert bus.servos[1].position_rad > before
    assert bus.sim_time_s == pytest.approx(clock.now())


def test_step_is_clock_advance_for_a_stepped_clock_and_moves_every_device_on_it(make_bus):
    clock = SteppedClock()
    one, _ = make_bus(ids=[1], clock=clock)
    two, _ = make_bus(ids=[2], clock=clock)
    _moving(one, 1)
    _moving(two, 2)
    one.step(0.2)
    assert clock.now() == pytest.approx(0.2)
    assert one.sim_time_s == pytest.approx(two.sim_time_s) == pytest.approx(0.2)
    # Both buses saw the same 200 ticks: the servos are in the same state.
    assert one.servos[1].position_rad == pytest.approx(two.servos[2].position_rad, abs=1e-12)


def test_real_time_clock_follows_the_wall_and_step_adds_on_top(make_bus):
    bus, _ = make_bus(ids=[1], clock=REAL_TIME)
    t0 = bus.sim_time_s
    bus.step(5.0)
    assert bus.sim_time_s - t0 >= 5.0
    assert bus.sim_time_s - REAL_TIME.now() == pytest.approx(5.0, abs=0.5)


def test_fault_spec_is_parsed_by_the_bus_string_or_mapping(make_bus):
    assert parse_faults("mute=2+3,corrupt=0.5") == {"mute": [2, 3], "corrupt": 0.5}
    assert parse_faults({"mute": [1]}) == {"mute": [1]}
    with pytest.raises(FaultSpecError, match="unknown fault 'mutt'"):
        parse_faults("mutt=2")
    with pytest.raises(FaultSpecError, match="'bogus'"):
        parse_faults({"bogus": 1})
    bus, _c = make_bus(ids=[1, 2], faults={"mute": [2], "overload": [1]})
    assert bus.servos[2].muted and bus.servos[1].hardware_error == 0x20
    with pytest.raises(FaultSpecError, match="no servo with ID 9"):
        make_bus(ids=[1], faults="overheat=9")


def test_firmware_is_pure_bytes_in_replies_out():
    """No pty, no clock: the firmware alone answers a sync read in request order."""
    spec = servo_model(1020)
    servos = [make_servo(spec, sid) for sid in (3, 1, 2)]
    fw = DynamixelFirmware(servos, fast_read=True)
    request = sync_read(132, 4, [2, 3, 1]).encode()
    replies = fw.receive(request[:7], host_baud=None)  # a partial packet: nothing yet
    assert replies == [] and fw.partial
    replies = fw.receive(request[7:], host_baud=None)
    parsed = [e for r in replies for e in Protocol2Parser().feed(r.data)]
    assert [p.id for p in parsed if isinstance(p, StatusPacket)] == [2, 3, 1]
    fw.receive(request[:5], host_baud=None)
    fw.drop_partial()  # the bus decides an inter-byte timeout expired
    assert not fw.partial
    # A servo at another baud rate does not hear the host.
    assert fw.receive(ping(1).encode(), host_baud=9600) == []


def test_backdoor_servos_inject_set_load_supply_step(make_bus):
    bus, c = make_bus(ids=[1, 2])
    door = dynamixel_backdoor(bus)
    assert set(door.names) == {"servos", "inject", "set_load", "supply", "step"}
    state = door.call("servos")["servos"]
    assert [s["id"] for s in state] == [1, 2]
    assert state[0]["model"] == "XM430-W350" and state[0]["mode"] == 3
    assert state[0]["position"] == bus.servos[1].read_item("Present Position")
    # Hardware error: seen on the wire as the Alert bit and in Hardware Error Status.
    door.call("inject", fault="overheat", id=2)
    reply = c.one(read(2, 70, 1))
    assert reply.error & 0x80 and reply.params == b"\x04"
    # Mute / unmute.
    door.call("inject", fault="mute", id=1)
    assert c.silent(ping(1))
    door.call("inject", fault="unmute", id=1)
    assert c.one(ping(1)).id == 1
    # Truncate / untruncate: the status stops mid-packet.
    door.call("inject", fault="truncate", id=1)
    assert door.call("servos")["servos"][0]["truncates"] is True
    assert c.transact(ping(1)) == [] and 0 < len(c.raw) < 14
    door.call("inject", fault="untruncate", id=1)
    c.parser.reset()
    assert c.one(ping(1)).id == 1
    # A constant external torque drives a torque-off servo in +Present Position.
    start = bus.servos[1].read_item("Present Position")
    door.call("set_load", id=1, torque_nm=0.5)
    door.call("step", dt_s=0.2)
    assert door.call("servos")["servos"][0]["position"] > start + 10
    assert door.call("servos")["servos"][0]["load_nm"] == pytest.approx(0.5)
    door.call("set_load", id=1, torque_nm=0.0)
    assert bus.servos[1].load_torque_fn is None
    # Supply below Min Voltage Limit: Input Voltage error at the next tick.
    door.call("supply", id=1, volts=8.0)
    door.call("step", dt_s=0.01)
    assert c.one(read(1, 70, 1)).params == b"\x01"
    # Byte faults on the whole bus.
    door.call("inject", fault="drop", rate=1.0)
    assert c.silent(ping(2))
    door.call("inject", fault="drop", rate=0.0)
    assert c.one(ping(2)).id == 2
    for bad in ({"fault": "melt", "id": 1}, {"fault": "overload", "id": 7},
                {"fault": "corrupt", "rate": 2.0}, {"fault": "overload"}):
        with pytest.raises(BackdoorError):
            door.call("inject", **bad)


def test_bus_watchdog_is_fed_by_packets_for_other_servos(make_bus):
    """[inc:buswatchdog] "the communication is defined as all the Instruction Packet"."""
    bus, c = make_bus(ids=[1, 2])
    servo = bus.servos[1]
    c.one(write(1, 11, b"\x01"))  # velocity mode
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 104, u32(50)))
    c.one(write(1, 98, b"\x05"))  # 100 ms
    for _ in range(10):  # 0.5 s of traffic addressed to servo 2 only
        bus.step(0.05)
        c.one(read(2, 132, 4))
    assert servo.read_item("Bus Watchdog") == 5
    bus.step(0.15)  # the host goes quiet
    assert servo.read_item("Bus Watchdog") == -1
    assert c.one(write(1, 104, u32(60))).error == 4  # goal read-only: Data Range Error


def test_id_zero_and_all_253_ids(make_bus):
    bus, c = make_bus(ids="0-252")
    assert sorted(bus.servos) == list(range(253))
    replies = c.transact(ping(0xFE), count=253, timeout_s=5.0)
    assert [r.id for r in replies] == list(range(253))
    assert c.one(read(0, 7, 1)).params == b"\x00"
    assert c.one(read(252, 7, 1)).params == bytes([252])
    c.parser.expect_fast([4, 4])
    fast = c.transact(fast_sync_read(132, 4, [252, 0]))
    assert [e.id for e in fast[0].entries] == [252, 0]
    with pytest.raises(ValueError):
        make_bus(ids=[253])


@pytest.mark.parametrize(("model", "number", "current_unit"), [
    ("XM430-W210", 1030, 2.69e-3), ("XL330-M288-T", 1200, 1e-3), ("XC330-M288", 1240, 1e-3)])
def test_todays_hand_servos(make_bus, model, number, current_unit):
    bus, c = make_bus(model=model, ids=[1])
    reply = c.one(ping(1))
    assert reply.params[0] | reply.params[1] << 8 == number
    assert bus.servos[1].current_unit_a == current_unit
    # Current-based position mode honours Goal Current against an obstacle.
    servo = bus.servos[1]
    servo.load_torque_fn = lambda angle, v: -50.0 * max(0.0, angle - 0.3) - 0.5 * v
    c.one(write(1, 11, b"\x05"))
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 102, (200).to_bytes(2, "little")))
    c.one(write(1, 116, u32(2048)))
    bus.step(0.8)
    current = int.from_bytes(c.one(read(1, 126, 2)).params, "little", signed=True)
    assert current == pytest.approx(200, abs=3)
    goal_a = 200 * current_unit
    k = servo.motor.k
    if servo.model.info.current_measured_at == "input":
        # XC330: the loop holds the *supply* current; at a stall |duty|·i = I_in with
        # duty = R·i / V, so the motor carries i = sqrt(I_in·V/R) (e-manual note).
        assert servo.current_a == pytest.approx(
            math.sqrt(goal_a * k.nominal_voltage_v / k.resistance_ohm), rel=0.02)
    else:
        assert servo.current_a == pytest.approx(goal_a, rel=0.02)


def test_x330_protocol_type_rc_values_fall_back_to_protocol_2(make_bus):
    _bus, c = make_bus(model="XC330-M288-T", ids=[1])
    assert c.one(write(1, 13, bytes([22]))).error == 0  # RC-PWM
    assert c.one(write(1, 13, bytes([1]))).error == 4  # no Protocol 1.0 on the 330 series
    assert c.one(write(1, 13, bytes([5]))).error == 4  # not an allowed value
    assert c.one(write(1, 11, bytes([2]))).error == 4  # Operating Mode 2 does not exist
    assert c.one(ping(1)).id == 1  # still Protocol 2.0 (no RC signal on a serial bus)
    with pytest.raises(ValueError, match="4000000"):
        make_bus(model="XC330-M288-T", ids=[1], baud=4_500_000)
