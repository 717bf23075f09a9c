"""ROBOTIS dynamixel-sdk 4.1.0, unmodified, against the simulated Dynamixel servos.

Every value the SDK reads is compared with the simulator's backdoor (its
ground truth, ``sim.servos[id].read_item``), not with constants; every value
it writes is checked on the servo side the same way. The clock is frozen
(``realtime=False``) so both sides see the same instant; ``sim.step`` moves
time on. Result codes and error bytes are the SDK's own (reference/dynamixel.md §3.1).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import pytest
from dynamixel_sdk import (
    GroupBulkRead,
    GroupBulkWrite,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
)
from dynamixel_sdk.protocol2_packet_handler import ERRBIT_ALERT, ERRNUM_ACCESS
from dynamixel_sdk.robotis_def import (
    BROADCAST_ID,
    COMM_NOT_AVAILABLE,
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
)

from protocols.dynamixel.stream import DiscardReason

from .conftest import SdkSession

# XM430-W350 / MX-64(2.0) control table addresses (reference/dynamixel.md §2.1-2.2).
RETURN_DELAY, OPERATING_MODE, TORQUE, LED = 9, 11, 64, 65
REGISTERED, HW_ERROR, P_GAIN = 69, 70, 84
PROFILE_VELOCITY, GOAL_POSITION, MOVING = 112, 116, 122
PRESENT_CURRENT, PRESENT_POSITION, PRESENT_VOLTAGE, PRESENT_TEMPERATURE = 126, 132, 144, 146

Make = Callable[..., SdkSession]
pytestmark = pytest.mark.backdoor("dynamixel")


def le(value: int, size: int) -> list[int]:
    """Little-endian bytes of ``value`` as the SDK's data lists (two's complement)."""
    return list((value % (1 << (8 * size))).to_bytes(size, "little"))


def signed32(value: int) -> int:
    return value - (1 << 32) if value >= 1 << 31 else value


def settle(s: SdkSession, sid: int = 1) -> None:
    """Round trip after a packet that gets no status (SYNC/BULK WRITE, broadcast).

    The SDK's ``txPacket`` returns once the bytes are written to the port; the
    servo applies them later. A PING answered means everything before it was
    processed (the servos handle packets in order), as it would on hardware.
    """
    assert s.ph.ping(s.port, sid)[1] == COMM_SUCCESS


def wait_for_bytes(s: SdkSession, n: int, timeout_s: float = 1.0) -> bytes:
    """Read ``n`` bytes that arrive outside an SDK transaction (the SDK's own readPort)."""
    deadline = time.monotonic() + timeout_s
    got = b""
    while len(got) < n and time.monotonic() < deadline:
        got += bytes(s.port.readPort(n - len(got)))
        time.sleep(0.0005)
    return got


def move_to(s: SdkSession, goals: dict[int, int], seconds: float = 2.0) -> None:
    """Backdoor: torque on, goal positions, then let simulated time pass."""
    for sid, goal in goals.items():
        s.sim.servos[sid].write_item("Torque Enable", 1)
        s.sim.servos[sid].write_item("Goal Position", goal)
    s.sim.step(seconds)


# ---------------------------------------------------------------- Protocol 2.0, XM430-W350
def test_ping_and_broadcast_ping_match_the_servos(sdk: Make) -> None:
    s = sdk()
    for sid, servo in s.sim.servos.items():
        model, result, error = s.ph.ping(s.port, sid)
        assert (result, error) == (COMM_SUCCESS, 0), s.ph.getTxRxResult(result)
        assert model == servo.model_number
    found, result = s.ph.broadcastPing(s.port)  # the SDK waits ~0.8 s at 1 Mbps by design
    assert result == COMM_SUCCESS
    assert found == {sid: [servo.model_number, servo.firmware_version]
                     for sid, servo in s.sim.servos.items()}
    # An ID nobody has: the SDK's 34 ms timeout, then "There is no status packet!".
    assert s.ph.ping(s.port, 9)[1] == COMM_RX_TIMEOUT


@pytest.mark.parametrize("baud", [57_600, 4_000_000])
def test_baud_rates_with_wire_timing(sdk: Make, baud: int) -> None:
    """reference §0.3: setBaudRate works on a pty from 57600 to 4M; 4.5M is refused."""
    s = sdk(baud=baud, wire_timing=True, realtime=True)
    for sid, servo in s.sim.servos.items():
        assert s.ph.ping(s.port, sid) == (servo.model_number, COMM_SUCCESS, 0)
    group = GroupSyncRead(s.port, s.ph, 0, 2)  # Model Number
    for sid in s.sim.servos:
        group.addParam(sid)
    for run in (group.txRxPacket, group.fastSyncRead):
        assert run() == COMM_SUCCESS, run.__name__
        assert all(group.getData(sid, 0, 2) == servo.model_number
                   for sid, servo in s.sim.servos.items())
    assert not s.port.setBaudRate(4_500_000)  # the SDK's getCFlagBaud stops at 4M


def test_read_and_write_1_2_4_bytes(sdk: Make) -> None:
    s = sdk()
    move_to(s, {1: 1234})
    servo = s.sim.servos[1]
    reads = [(s.ph.read1ByteTxRx, RETURN_DELAY, "Return Delay Time"),
             (s.ph.read1ByteTxRx, PRESENT_TEMPERATURE, "Present Temperature"),
             (s.ph.read2ByteTxRx, 0, "Model Number"),
             (s.ph.read2ByteTxRx, PRESENT_VOLTAGE, "Present Input Voltage"),
             (s.ph.read4ByteTxRx, PRESENT_POSITION, "Present Position"),
             (s.ph.read4ByteTxRx, GOAL_POSITION, "Goal Position")]
    for read, address, name in reads:
        value, result, error = read(s.port, 1, address)
        assert (result, error) == (COMM_SUCCESS, 0), name
        assert value == servo.read_item(name), name

    assert s.ph.write1ByteTxRx(s.port, 1, LED, 1) == (COMM_SUCCESS, 0)
    assert s.ph.write2ByteTxRx(s.port, 1, P_GAIN, 900) == (COMM_SUCCESS, 0)
    assert s.ph.write4ByteTxRx(s.port, 1, PROFILE_VELOCITY, 123) == (COMM_SUCCESS, 0)
    assert (servo.read_item("LED"), servo.read_item("Position P Gain"),
            servo.read_item("Profile Velocity")) == (1, 900, 123)
    # Items of the other servos are untouched.
    assert s.sim.servos[2].read_item("Position P Gain") != 900


def test_torque_on_goal_position_then_present_position_converges(sdk: Make) -> None:
    s = sdk()
    servo = s.sim.servos[2]
    start = s.ph.read4ByteTxRx(s.port, 2, PRESENT_POSITION)[0]
    goal = 3000 if abs(start - 3000) > 500 else 1000
    assert s.ph.write1ByteTxRx(s.port, 2, TORQUE, 1) == (COMM_SUCCESS, 0)
    assert s.ph.write4ByteTxRx(s.port, 2, GOAL_POSITION, goal) == (COMM_SUCCESS, 0)
    assert servo.torque_on and servo.read_item("Goal Position") == goal
    s.sim.step(0.05)
    moving, result, _ = s.ph.read1ByteTxRx(s.port, 2, MOVING)
    assert result == COMM_SUCCESS and moving == servo.read_item("Moving") == 1
    s.sim.step(2.5)
    present, result, error = s.ph.read4ByteTxRx(s.port, 2, PRESENT_POSITION)
    assert (result, error) == (COMM_SUCCESS, 0)
    assert present == servo.read_item("Present Position")
    assert abs(present - goal) <= 5
    assert s.ph.read1ByteTxRx(s.port, 2, MOVING)[0] == servo.read_item("Moving") == 0


def test_eeprom_write_with_torque_on_returns_access_error(sdk: Make) -> None:
    s = sdk()
    servo = s.sim.servos[1]
    assert s.ph.write1ByteTxRx(s.port, 1, TORQUE, 1) == (COMM_SUCCESS, 0)
    before = servo.read_item("Operating Mode")
    result, error = s.ph.write1ByteTxRx(s.port, 1, OPERATING_MODE, 1)
    assert result == COMM_SUCCESS  # the status packet arrived ...
    assert error == ERRNUM_ACCESS  # ... carrying error number 7
    assert servo.read_item("Operating Mode") == before
    assert s.ph.write1ByteTxRx(s.port, 1, TORQUE, 0) == (COMM_SUCCESS, 0)
    assert s.ph.write1ByteTxRx(s.port, 1, OPERATING_MODE, 1) == (COMM_SUCCESS, 0)
    assert servo.read_item("Operating Mode") == 1


def test_hardware_error_shows_the_alert_bit_until_reboot(sdk: Make) -> None:
    s = sdk()
    move_to(s, {2: 2500}, seconds=0.5)
    servo = s.sim.servos[2]
    servo.inject_hardware_error(0x20)  # overload, through the backdoor
    value, result, error = s.ph.read1ByteTxRx(s.port, 2, HW_ERROR)
    assert result == COMM_SUCCESS
    assert error & ERRBIT_ALERT
    assert value == servo.hardware_error == 0x20
    assert "Hardware error" in s.ph.getRxPacketError(error)
    # Reads keep returning data with the Alert bit; torque was shut off.
    torque, result, error = s.ph.read1ByteTxRx(s.port, 2, TORQUE)
    assert (result, torque, bool(error & ERRBIT_ALERT)) == (COMM_SUCCESS, 0, True)
    assert not servo.torque_on
    assert s.ph.ping(s.port, 1) == (s.sim.servos[1].model_number, COMM_SUCCESS, 0)

    result, _ = s.ph.reboot(s.port, 2)
    assert result == COMM_SUCCESS
    s.sim.step(0.2)  # boot time
    assert s.ph.read1ByteTxRx(s.port, 2, HW_ERROR) == (servo.hardware_error, COMM_SUCCESS, 0)
    assert servo.hardware_error == 0
    assert s.ph.write1ByteTxRx(s.port, 2, TORQUE, 1) == (COMM_SUCCESS, 0)
    assert servo.torque_on


def test_reg_write_then_action_unicast_and_broadcast(sdk: Make) -> None:
    s = sdk()
    old = s.sim.servos[1].read_item("Goal Position")
    assert s.ph.regWriteTxRx(s.port, 1, GOAL_POSITION, 4, le(1500, 4)) == (COMM_SUCCESS, 0)
    assert s.ph.read1ByteTxRx(s.port, 1, REGISTERED) == (1, COMM_SUCCESS, 0)
    assert s.sim.servos[1].read_item("Registered Instruction") == 1
    assert s.ph.read4ByteTxRx(s.port, 1, GOAL_POSITION)[0] == old  # held, not applied
    assert s.sim.servos[1].read_item("Goal Position") == old
    assert s.ph.action(s.port, 1) == COMM_SUCCESS
    # The SDK sends ACTION without reading a reply, but a servo at Status Return Level 2
    # answers a unicast ACTION [P2]; its status waits in the input buffer.
    status = wait_for_bytes(s, 11)
    assert status[:9] == bytes([0xFF, 0xFF, 0xFD, 0x00, 1, 4, 0, 0x55, 0]), status.hex(" ")
    assert s.sim.servos[1].read_item("Goal Position") == 1500
    assert s.ph.read1ByteTxRx(s.port, 1, REGISTERED)[0] == 0
    assert s.sim.servos[1].read_item("Registered Instruction") == 0

    for sid, goal in ((2, 1111), (3, 2222)):
        assert s.ph.regWriteTxRx(s.port, sid, GOAL_POSITION, 4, le(goal, 4)) == (COMM_SUCCESS, 0)
    assert s.ph.action(s.port, BROADCAST_ID) == COMM_SUCCESS  # no status to broadcast
    settle(s, 3)
    assert [s.sim.servos[i].read_item("Goal Position") for i in (2, 3)] == [1111, 2222]


def test_reboot_and_factory_reset(sdk: Make) -> None:
    s = sdk()
    one, two = s.sim.servos[1], s.sim.servos[2]
    assert s.ph.write1ByteTxRx(s.port, 1, LED, 1) == (COMM_SUCCESS, 0)
    assert s.ph.write1ByteTxRx(s.port, 1, RETURN_DELAY, 0) == (COMM_SUCCESS, 0)
    assert s.ph.reboot(s.port, 1) == (COMM_SUCCESS, 0)
    s.sim.step(0.2)
    # RAM back to defaults, EEPROM kept.
    assert s.ph.read1ByteTxRx(s.port, 1, LED) == (one.read_item("LED"), COMM_SUCCESS, 0)
    assert one.read_item("LED") == 0
    assert s.ph.read1ByteTxRx(s.port, 1, RETURN_DELAY)[0] == one.read_item("Return Delay Time")
    assert one.read_item("Return Delay Time") == 0

    # 0x02: everything but ID and baud back to the factory values.
    assert s.ph.factoryReset(s.port, 1, 0x02) == (COMM_SUCCESS, 0)
    s.sim.step(0.2)
    delay, result, _ = s.ph.read1ByteTxRx(s.port, 1, RETURN_DELAY)
    assert result == COMM_SUCCESS and delay == one.read_item("Return Delay Time") == 250

    # 0x01: keeps the ID but resets the baud rate to 57600 (Baud Rate 1): the host must follow.
    assert s.ph.factoryReset(s.port, 2, 0x01) == (COMM_SUCCESS, 0)
    s.sim.step(0.2)
    assert two.read_item("Baud Rate") == 1 and two.id == 2
    assert s.ph.ping(s.port, 2)[1] == COMM_RX_TIMEOUT  # deaf at 1 Mbps now
    assert s.port.setBaudRate(57600)
    assert s.ph.ping(s.port, 2) == (two.model_number, COMM_SUCCESS, 0)


def test_group_sync_read_and_fast_sync_read(sdk: Make) -> None:
    s = sdk()
    move_to(s, {1: 1000, 2: 2000, 3: 3000})
    ids = (1, 2, 3)
    group = GroupSyncRead(s.port, s.ph, PRESENT_POSITION, 4)
    for sid in ids:
        assert group.addParam(sid)
    for run in (group.txRxPacket, group.fastSyncRead):
        assert run() == COMM_SUCCESS, run.__name__
        for sid in ids:
            assert group.isAvailable(sid, PRESENT_POSITION, 4)
            truth = s.sim.servos[sid].read_item("Present Position")
            assert group.getData(sid, PRESENT_POSITION, 4) == truth, (run.__name__, sid)

    # A block of several items (Present Current .. Present Position), read at sub-addresses.
    block = GroupSyncRead(s.port, s.ph, PRESENT_CURRENT, 10)
    for sid in ids:
        block.addParam(sid)
    for run in (block.txRxPacket, block.fastSyncRead):
        assert run() == COMM_SUCCESS
        for sid in ids:
            servo = s.sim.servos[sid]
            current = block.getData(sid, PRESENT_CURRENT, 2)
            assert current - (1 << 16 if current >= 1 << 15 else 0) == \
                servo.read_item("Present Current")
            assert signed32(block.getData(sid, 128, 4)) == servo.read_item("Present Velocity")
            assert block.getData(sid, PRESENT_POSITION, 4) == servo.read_item("Present Position")


def test_sync_read_chain_stops_at_a_silent_servo(sdk: Make) -> None:
    """reference §0.5: replies come in request order and stop at the first silent servo."""
    s = sdk(faults="mute=2")
    group = GroupSyncRead(s.port, s.ph, PRESENT_POSITION, 4)
    for sid in (1, 2, 3):
        group.addParam(sid)
    assert group.txRxPacket() == COMM_RX_TIMEOUT  # servo 1 answered, 2 did not
    assert s.port.getBytesAvailable() == 0  # ... and 3, after 2, stayed silent too
    assert not group.isAvailable(3, PRESENT_POSITION, 4)
    # The fast reply is truncated after servo 1's block: a short packet.
    assert group.fastSyncRead() == COMM_RX_CORRUPT
    s.sim.servos[2].muted = False
    assert group.txRxPacket() == COMM_SUCCESS
    assert [group.getData(i, PRESENT_POSITION, 4) for i in (1, 2, 3)] == \
        [s.sim.servos[i].read_item("Present Position") for i in (1, 2, 3)]


def test_byte_stuffing_replies_and_the_sdks_unstuffed_instructions(sdk: Make) -> None:
    """A value whose bytes contain FF FF FD (Homing Offset -131073 = FF FF FD FF, LE)."""
    s = sdk()
    value = -131073
    raw = value & 0xFFFFFFFF
    assert le(value, 4) == [0xFF, 0xFF, 0xFD, 0xFF]
    s.sim.servos[1].write_item("Homing Offset", value)
    # Status packets are stuffed by the servo and unstuffed by the SDK ...
    assert s.ph.read4ByteTxRx(s.port, 1, 20) == (raw, COMM_SUCCESS, 0)
    group = GroupSyncRead(s.port, s.ph, 20, 4)
    group.addParam(1)
    group.addParam(2)
    for run in (group.txRxPacket, group.fastSyncRead):  # fast replies are never stuffed
        assert run() == COMM_SUCCESS, run.__name__
        assert signed32(group.getData(1, 20, 4)) == s.sim.servos[1].read_item("Homing Offset")
        assert group.getData(2, 20, 4) == s.sim.servos[2].read_item("Homing Offset") == 0
    # ... but dynamixel-sdk 4.1.0's Protocol2PacketHandler.txPacket drops addStuffing()'s
    # result, so an instruction that needs stuffing goes out unstuffed. The simulator
    # discards it as invalid stuffing and stays silent.
    assert s.ph.write4ByteTxRx(s.port, 2, 20, raw) == (COMM_RX_TIMEOUT, 0)
    dropped = s.sim.discarded[-1]
    assert dropped.reason is DiscardReason.STUFFING and dropped.id == 2
    assert bytes([0xFF, 0xFF, 0xFD, 0xFF]) in dropped.data  # no FD inserted by the SDK
    assert s.sim.servos[2].read_item("Homing Offset") == 0


def test_id_change_takes_effect_after_the_reply(sdk: Make) -> None:
    s = sdk()
    assert s.ph.write1ByteTxRx(s.port, 3, 7, 10) == (COMM_SUCCESS, 0)  # ID(7), EEPROM
    assert sorted(s.sim.servos) == [1, 2, 10]
    assert s.ph.ping(s.port, 10) == (s.sim.servos[10].model_number, COMM_SUCCESS, 0)


def test_sync_read_through_indirect_addresses(sdk: Make) -> None:
    """ROBOTIS's advice for multi-item reads (DynamixelSDK#174): Indirect Address + sync read."""
    s = sdk(ids=(1, 2))
    indirect_address, indirect_data = 168, 224
    # Indirect Data 1..4 <- Present Position bytes, 5 <- Present Temperature, 6 <- LED.
    for sid in (1, 2):
        for k, target in enumerate([*range(PRESENT_POSITION, PRESENT_POSITION + 4),
                                    PRESENT_TEMPERATURE, LED]):
            assert s.ph.write2ByteTxRx(s.port, sid, indirect_address + 2 * k, target) == \
                (COMM_SUCCESS, 0)
    move_to(s, {1: 800, 2: 3100})
    group = GroupSyncRead(s.port, s.ph, indirect_data, 5)
    group.addParam(1)
    group.addParam(2)
    for run in (group.txRxPacket, group.fastSyncRead):
        assert run() == COMM_SUCCESS, run.__name__
        for sid in (1, 2):
            servo = s.sim.servos[sid]
            assert group.getData(sid, indirect_data, 4) == servo.read_item("Present Position")
            assert group.getData(sid, indirect_data + 4, 1) == \
                servo.read_item("Present Temperature")
    # Writing through an Indirect Data item writes the mapped item (e-manual include
    # control_table_indirect_data, Example 1: LED).
    assert s.ph.write1ByteTxRx(s.port, 2, indirect_data + 5, 1) == (COMM_SUCCESS, 0)
    assert s.sim.servos[2].read_item("LED") == 1 and s.sim.servos[1].read_item("LED") == 0


def test_xm430_switched_to_protocol1_answers_packet_handler_1(sdk: Make) -> None:
    """reference §2.1: Protocol Type(13) can switch an XM430 to Protocol 1.0."""
    s = sdk(ids=(1,))
    servo = s.sim.servos[1]
    assert s.ph.write1ByteTxRx(s.port, 1, 13, 1) == (COMM_SUCCESS, 0)  # reply still in 2.0
    assert s.ph.ping(s.port, 1)[1] == COMM_RX_TIMEOUT  # no longer speaks 2.0
    ph1 = PacketHandler(1.0)
    assert ph1.ping(s.port, 1) == (servo.model_number, COMM_SUCCESS, 0)
    assert ph1.read1ByteTxRx(s.port, 1, 13) == (servo.read_item("Protocol Type"), COMM_SUCCESS, 0)
    assert ph1.write1ByteTxRx(s.port, 1, LED, 1) == (COMM_SUCCESS, 0)
    assert servo.read_item("LED") == 1


def test_mx64_protocol2_does_not_answer_fast_sync_read(sdk: Make) -> None:
    s = sdk(model="MX-64", ids=(1, 2))
    move_to(s, {1: 1500, 2: 2500})
    group = GroupSyncRead(s.port, s.ph, PRESENT_POSITION, 4)
    group.addParam(1)
    group.addParam(2)
    assert group.txRxPacket() == COMM_SUCCESS  # plain SYNC_READ works on MX-64(2.0)
    assert [group.getData(i, PRESENT_POSITION, 4) for i in (1, 2)] == \
        [s.sim.servos[i].read_item("Present Position") for i in (1, 2)]
    # reference/dynamixel.md §0.2: MX-64(2.0) supports no Fast Sync Read: no reply at all.
    assert group.fastSyncRead() == COMM_RX_TIMEOUT
    assert s.ph.ping(s.port, 1) == (s.sim.servos[1].model_number, COMM_SUCCESS, 0)
    assert s.sim.servos[1].model_number == 311


def test_group_sync_write(sdk: Make) -> None:
    s = sdk()
    group = GroupSyncWrite(s.port, s.ph, GOAL_POSITION, 4)
    goals = {1: 512, 2: 1536, 3: 3584}
    for sid, goal in goals.items():
        assert group.addParam(sid, le(goal, 4))
    assert group.txPacket() == COMM_SUCCESS
    settle(s)
    assert {i: s.sim.servos[i].read_item("Goal Position") for i in goals} == goals
    assert group.changeParam(2, le(2048, 4))
    assert group.txPacket() == COMM_SUCCESS
    settle(s, 2)
    assert s.sim.servos[2].read_item("Goal Position") == 2048
    assert s.port.getBytesAvailable() == 0  # SYNC_WRITE got no status packets


def test_group_bulk_write_and_bulk_read(sdk: Make) -> None:
    s = sdk()
    write = GroupBulkWrite(s.port, s.ph)
    assert write.addParam(1, GOAL_POSITION, 4, le(3210, 4))
    assert write.addParam(2, LED, 1, [1])
    assert write.addParam(3, PROFILE_VELOCITY, 4, le(77, 4))
    assert write.txPacket() == COMM_SUCCESS
    settle(s)
    one, two, three = (s.sim.servos[i] for i in (1, 2, 3))
    assert (one.read_item("Goal Position"), two.read_item("LED"),
            three.read_item("Profile Velocity")) == (3210, 1, 77)

    move_to(s, {1: 3210, 3: 900})
    read = GroupBulkRead(s.port, s.ph)
    assert read.addParam(1, PRESENT_POSITION, 4)
    assert read.addParam(2, PRESENT_TEMPERATURE, 1)
    assert read.addParam(3, 0, 2)
    expected = {1: (PRESENT_POSITION, 4, one.read_item("Present Position")),
                2: (PRESENT_TEMPERATURE, 1, two.read_item("Present Temperature")),
                3: (0, 2, three.read_item("Model Number"))}
    for run in (read.txRxPacket, read.fastBulkRead):
        assert run() == COMM_SUCCESS, run.__name__
        for sid, (address, size, truth) in expected.items():
            assert read.getData(sid, address, size) == truth, (run.__name__, sid)


# ---------------------------------------------------------------- Protocol 2.0 with echo
def test_protocol2_with_echo_still_works_with_the_sdk(sdk: Make) -> None:
    """reference §0.4: the SDK discards the echoed instruction (INST != 0x55) by accident."""
    s = sdk(ids=(1, 2), echo=True, wire_timing=True, realtime=True)
    for sid, servo in s.sim.servos.items():
        assert s.ph.ping(s.port, sid) == (servo.model_number, COMM_SUCCESS, 0)
        value, result, error = s.ph.read1ByteTxRx(s.port, sid, RETURN_DELAY)
        assert (value, result, error) == (servo.read_item("Return Delay Time"), COMM_SUCCESS, 0)
    assert s.ph.write4ByteTxRx(s.port, 2, PROFILE_VELOCITY, 55) == (COMM_SUCCESS, 0)
    assert s.sim.servos[2].read_item("Profile Velocity") == 55
    group = GroupSyncRead(s.port, s.ph, PROFILE_VELOCITY, 4)
    group.addParam(1)
    group.addParam(2)
    assert group.txRxPacket() == COMM_SUCCESS
    assert [group.getData(i, PROFILE_VELOCITY, 4) for i in (1, 2)] == \
        [s.sim.servos[i].read_item("Profile Velocity") for i in (1, 2)]
    # With echo, an absent servo reads as "Incorrect status packet!", not "no status packet".
    assert s.ph.ping(s.port, 7)[1] == COMM_RX_CORRUPT


# ---------------------------------------------------------------- Protocol 1.0, MX-64
def _held_within(servo: Any) -> float:
    """Ticks from the goal within which the MX-64 1.0 P loop (KP = P/8 of 1023) comes to rest.

    The gear train's static friction (motors.toml, Rhoban/bam) holds the shaft once
    the P output's motor torque, less its breakaway loss k_l + k_ls, no longer
    exceeds the constant breakaway friction: a P-only servo rests within this dead
    band of its goal (+1: Present Position rounds to a tick).
    """
    k = servo.model.motor
    per_tick_nm = (servo.read_item("P Gain") / 8 / 1023 * k.nominal_voltage_v
                   / k.resistance_ohm * k.torque_constant_nm_per_a)
    hold = per_tick_nm * (1 - k.load_friction - k.load_friction_stribeck)
    return (k.friction_torque_nm + k.static_excess_nm) / hold + 1


def test_protocol1_mx64_ping_read_write_sync_write(sdk: Make) -> None:
    s = sdk(model="MX-64", ids=(1, 2), protocol=1)
    one, two = s.sim.servos[1], s.sim.servos[2]
    assert s.ph.ping(s.port, 1) == (one.model_number, COMM_SUCCESS, 0)
    assert one.model_number == 310
    assert s.ph.write1ByteTxRx(s.port, 1, 24, 1) == (COMM_SUCCESS, 0)  # Torque Enable
    assert s.ph.write2ByteTxRx(s.port, 1, 30, 1000) == (COMM_SUCCESS, 0)  # Goal Position
    assert one.torque_on and one.read_item("Goal Position") == 1000
    s.sim.step(2.0)
    for read, address, name in ((s.ph.read2ByteTxRx, 36, "Present Position"),
                                (s.ph.read2ByteTxRx, 30, "Goal Position"),
                                (s.ph.read1ByteTxRx, 43, "Present Temperature"),
                                (s.ph.read1ByteTxRx, 3, "ID")):
        value, result, error = read(s.port, 1, address)
        assert (result, error) == (COMM_SUCCESS, 0), name
        assert value == one.read_item(name), name
    assert abs(one.read_item("Present Position") - 1000) <= _held_within(one)

    group = GroupSyncWrite(s.port, s.ph, 30, 2)
    group.addParam(1, le(2000, 2))
    group.addParam(2, le(3000, 2))
    assert group.txPacket() == COMM_SUCCESS
    settle(s)
    assert (one.read_item("Goal Position"), two.read_item("Goal Position")) == (2000, 3000)
    # What Protocol 1.0 does not have, the SDK refuses without touching the bus.
    assert s.ph.reboot(s.port, 1) == (COMM_NOT_AVAILABLE, 0)
    sync = GroupSyncRead(s.port, s.ph, 36, 2)
    sync.addParam(1)
    assert sync.txRxPacket() == COMM_NOT_AVAILABLE


def test_protocol1_mx64_group_bulk_read(sdk: Make) -> None:
    s = sdk(model="MX-64", ids=(1, 2), protocol=1)
    for sid, goal in ((1, 700), (2, 3300)):
        s.sim.servos[sid].write_item("Torque Enable", 1)
        s.sim.servos[sid].write_item("Goal Position", goal)
    s.sim.step(2.0)
    group = GroupBulkRead(s.port, s.ph)
    assert group.addParam(1, 36, 2)  # Present Position
    assert group.addParam(2, 30, 4)  # Goal Position + Moving Speed
    # dynamixel-sdk 4.1.0 bug: GroupBulkRead.txPacket passes a fast_option argument that
    # Protocol1PacketHandler.bulkReadTx does not take, so txRxPacket() cannot run on 1.0.
    with pytest.raises(TypeError, match="bulkReadTx"):
        group.txRxPacket()
    # The SDK's own 1.0 BULK_READ transmit, then the group's receive (unmodified SDK code).
    group.makeParam()
    assert s.ph.bulkReadTx(s.port, group.param, len(group.param)) == COMM_SUCCESS
    assert group.rxPacket() == COMM_SUCCESS
    one, two = s.sim.servos[1], s.sim.servos[2]
    assert group.getData(1, 36, 2) == one.read_item("Present Position")
    assert abs(one.read_item("Present Position") - 700) <= _held_within(one)
    assert group.getData(2, 30, 2) == two.read_item("Goal Position") == 3300
    assert group.getData(2, 32, 2) == two.read_item("Moving Speed")
    assert group.getData(2, 30, 4) == \
        two.read_item("Goal Position") | two.read_item("Moving Speed") << 16


def test_protocol1_echo_is_taken_for_a_status_packet(sdk: Make) -> None:
    """reference §0.4 [EXP]: on an echo-only bus the SDK accepts its own echo.

    ``FF FF 01 04 02 00 02 F6`` (READ model number) comes back with INST 0x02 where
    ERR should be, a valid checksum and the address/length bytes as "data".
    """
    s = sdk(model="MX-64", ids=(1,), protocol=1, echo=True, faults="mute=1")
    truth = s.sim.servos[1]
    model, result, error = s.ph.ping(s.port, 1)
    assert (model, result, error) == (512, COMM_SUCCESS, 2)  # exactly as documented
    assert model != truth.model_number
    value, result, error = s.ph.read2ByteTxRx(s.port, 1, 36)
    assert (value, result, error) == (548, COMM_SUCCESS, 2)  # 0x0224 = address 36, length 2


def test_protocol1_echo_precedes_a_live_servos_reply(sdk: Make) -> None:
    """With a servo answering, its status comes after the echo (Return Delay Time)."""
    s = sdk(model="MX-64", ids=(1,), protocol=1, echo=True, wire_timing=True, realtime=True)
    truth = s.sim.servos[1]
    truth.write_item("Torque Enable", 1)
    truth.write_item("Goal Position", 3000)
    value, result, error = s.ph.read2ByteTxRx(s.port, 1, 36)
    assert (value, result, error) == (548, COMM_SUCCESS, 2)  # the echo, not the reply
    assert truth.read_item("Present Position") != 548
