"""Bus behaviour through the pty: group reads, reboot, factory reset, watchdog, baud, protocol."""

from __future__ import annotations

import time

from firmware_sim.clock import REAL_TIME
from protocols.dynamixel import (
    ALERT_BIT,
    ErrorNumber,
    FastStatusPacket,
    StatusPacket,
    bulk_read,
    factory_reset,
    fast_bulk_read,
    fast_sync_read,
    ping,
    read,
    reboot,
    sync_read,
    sync_write,
    write,
)
from protocols.dynamixel import protocol1 as p1
from protocols.dynamixel.protocol2 import (
    BROADCAST_ID,
    FactoryResetMode,
    clear_multi_turn,
    control_table_backup,
)

OVERLOAD = 0x20


def u32(value: int) -> bytes:
    return value.to_bytes(4, "little", signed=True)


def _place(bus, positions):
    for sid, goal in positions.items():
        servo = bus.servos[sid]
        servo.write_item("Torque Enable", 1)
        servo.write_item("Goal Position", goal)
    bus.step(1.5)


def test_sync_read_replies_in_request_order(make_bus):
    bus, c = make_bus(ids=[1, 2, 3])
    _place(bus, {1: 1000, 2: 2000, 3: 3000})
    replies = c.transact(sync_read(132, 4, [3, 1, 2]), count=3)
    assert [r.id for r in replies] == [3, 1, 2]
    for r in replies:
        assert int.from_bytes(r.params, "little") == bus.servos[r.id].read_item("Present Position")


def test_sync_read_chain_stops_at_silent_servo(make_bus):
    bus, c = make_bus(ids=[1, 2, 3], faults="mute=2")
    replies = c.transact(sync_read(132, 4, [1, 2, 3]), count=3, timeout_s=0.2)
    assert [r.id for r in replies] == [1]  # 3 waits for 2's status forever
    replies = c.transact(sync_read(132, 4, [3, 1, 2]), count=3, timeout_s=0.2)
    assert [r.id for r in replies] == [3, 1]
    replies = c.transact(sync_read(132, 4, [1, 7, 3]), count=3, timeout_s=0.2)  # 7 absent
    assert [r.id for r in replies] == [1]
    bus.servos[2].muted = False
    assert len(c.transact(sync_read(132, 4, [1, 2, 3]), count=3)) == 3


def test_truncate_fault_cuts_a_reply_mid_packet_and_nothing_follows(make_bus):
    bus, c = make_bus(ids=[1, 2, 3], faults="truncate=2")
    whole = len(c.one(sync_read(132, 4, [1])).encode())  # servo 1 answers whole
    replies = c.transact(sync_read(132, 4, [1, 2, 3]), count=3, timeout_s=0.2)
    assert [r.id for r in replies] == [1]
    assert len(c.raw) == whole + whole // 2  # half of servo 2's status, then nothing
    assert c.parser.pending == whole // 2  # a packet under way that never ends
    c.set_protocol(2)
    assert c.transact(fast_sync_read(132, 4, [1, 2, 3]), count=1, timeout_s=0.2) == []
    # header + servo 1's block (ERR ID data CRC) + servo 2's ERR ID and half its data
    assert len(c.raw) == 8 + (4 + 4) + 2 + 2
    bus.servos[2].truncates = False
    c.set_protocol(2)
    assert len(c.transact(sync_read(132, 4, [1, 2, 3]), count=3)) == 3


def test_bulk_read_mixed_items(make_bus):
    _bus, c = make_bus(ids=[1, 2])
    replies = c.transact(bulk_read([(2, 0, 2), (1, 65, 1)]), count=2)
    assert [(r.id, r.params) for r in replies] == [(2, b"\xfc\x03"), (1, b"\x00")]


def test_fast_sync_read_layout(make_bus):
    bus, c = make_bus(ids=[1, 2, 3])
    _place(bus, {1: 500, 2: 1500, 3: 2500})
    c.port.reset_input_buffer()
    c.parser.expect_fast([4, 4, 4])
    replies = c.transact(fast_sync_read(132, 4, [1, 2, 3]))
    assert len(replies) == 1 and isinstance(replies[0], FastStatusPacket)
    raw = bytes(c.raw)
    assert len(raw) == 8 + 3 * (4 + 4)  # one packet: 8 + N(L+4) bytes
    assert raw[4] == 0xFE and raw[5] | raw[6] << 8 == 1 + 3 * 8 and raw[7] == 0x55
    entries = replies[0].entries
    assert [e.id for e in entries] == [1, 2, 3]
    for e in entries:
        assert e.error == 0
        assert int.from_bytes(e.data, "little") == bus.servos[e.id].read_item("Present Position")


def test_fast_bulk_read(make_bus):
    _bus, c = make_bus(ids=[1, 2])
    c.parser.expect_fast([2, 1])
    replies = c.transact(fast_bulk_read([(1, 0, 2), (2, 65, 1)]))
    assert [(e.id, e.data) for e in replies[0].entries] == [(1, b"\xfc\x03"), (2, b"\x00")]


def test_mx64_ignores_fast_sync_read(make_bus):
    _, c = make_bus(model="MX-64", ids=[1, 2])
    assert c.silent(fast_sync_read(132, 4, [1, 2]))
    assert len(c.transact(sync_read(132, 4, [1, 2]), count=2)) == 2


def test_hardware_error_shutdown_until_reboot(make_bus):
    bus, c = make_bus(ids=[1])
    servo = bus.servos[1]
    c.one(write(1, 64, b"\x01"))
    servo.inject_hardware_error(OVERLOAD)
    reply = c.one(read(1, 70, 1))
    assert reply.error & ALERT_BIT and reply.params == bytes([OVERLOAD])  # data still readable
    assert servo.read_item("Torque Enable") == 0
    assert c.one(write(1, 64, b"\x01")).error & 0x7F == ErrorNumber.RESULT_FAIL
    assert servo.read_item("Torque Enable") == 0
    assert c.one(reboot(1)).error & ALERT_BIT  # the reply still carries the alert
    assert c.silent(ping(1), timeout_s=0.05)  # booting
    bus.step(0.2)
    reply = c.one(read(1, 70, 1))
    assert reply.error == 0 and reply.params == b"\x00"
    assert c.one(write(1, 64, b"\x01")).error == 0


def test_factory_reset_variants(make_bus):
    bus, c = make_bus(ids=[1], baud=1_000_000)
    servo = bus.servos[1]

    def prepare():
        c.set_baud(1_000_000)
        servo.write_item("ID", 5)
        servo.write_item("Baud Rate", 3)
        servo.write_item("Return Delay Time", 0)

    prepare()
    assert c.one(factory_reset(5, FactoryResetMode.EXCEPT_ID_AND_BAUD)).error == 0
    bus.step(0.2)
    assert c.one(read(5, 9, 1)).params == bytes([250])  # RDT back to default, ID/baud kept
    prepare()
    c.one(factory_reset(5, FactoryResetMode.EXCEPT_ID))
    bus.step(0.2)
    assert c.silent(ping(5))  # now at the default 57600
    c.set_baud(57_600)
    assert c.one(ping(5)).id == 5
    prepare()
    c.one(factory_reset(5, FactoryResetMode.ALL))
    bus.step(0.2)
    c.set_baud(57_600)
    assert c.one(ping(1)).id == 1
    # Broadcast reset-all is ignored by the firmware.
    c.set_baud(1_000_000)
    servo.write_item("ID", 5)
    servo.write_item("Baud Rate", 3)
    assert c.silent(factory_reset(BROADCAST_ID, FactoryResetMode.ALL))
    bus.step(0.2)
    assert c.one(ping(5)).id == 5


def test_id_change_takes_effect(make_bus):
    bus, c = make_bus(ids=[1, 2])
    assert c.one(write(1, 7, b"\x02")).error == ErrorNumber.NONE
    # Two servos now share ID 2; renumber the second by its backdoor and check both answer.
    bus.servos[2].write_item("ID", 9)
    assert c.one(ping(9)).id == 9 and c.one(ping(2)).id == 2


def test_baud_change_after_reply(make_bus):
    _bus, c = make_bus(ids=[1], baud=1_000_000)
    assert c.one(write(1, 8, b"\x04")).error == 0  # 2 Mbps; the reply still at 1 Mbps
    assert c.silent(ping(1))
    c.set_baud(2_000_000)
    assert c.one(ping(1)).id == 1


def test_protocol_type_switch(make_bus):
    _bus, c = make_bus(ids=[1])
    assert c.one(write(1, 13, b"\x01")).error == 0
    assert c.silent(ping(1))
    c.set_protocol(1)
    replies = c.transact(p1.read(1, 0, 2))
    assert replies and replies[0].params == b"\xfc\x03"
    assert c.transact(p1.write(1, 13, b"\x02"))[0].error == 0
    c.set_protocol(2)
    assert c.one(ping(1)).id == 1


def test_bus_watchdog(make_bus):
    bus, c = make_bus(ids=[1])
    servo = bus.servos[1]
    c.one(write(1, 11, b"\x01"))  # velocity mode
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 104, u32(50)))
    c.one(write(1, 98, b"\x05"))  # 100 ms
    bus.step(0.08)
    c.one(read(1, 128, 4))  # traffic feeds the watchdog
    bus.step(0.08)
    assert servo.read_item("Bus Watchdog") == 5
    bus.step(0.15)
    assert servo.read_item("Bus Watchdog") == -1
    bus.step(0.5)
    assert abs(servo.read_item("Present Velocity")) <= 1  # stopped
    assert c.one(write(1, 104, u32(100))).error == ErrorNumber.DATA_RANGE
    assert c.one(write(1, 98, b"\x00")).error == 0
    assert c.one(write(1, 104, u32(100))).error == 0
    bus.step(1.5)
    assert abs(servo.read_item("Present Velocity") - 100) <= 2


def test_clear_multi_turn(make_bus):
    bus, c = make_bus(ids=[1])
    servo = bus.servos[1]
    c.one(write(1, 11, b"\x04"))  # extended position
    c.one(write(1, 64, b"\x01"))
    c.one(write(1, 116, u32(4096 * 2 + 100)))
    bus.step(0.05)
    assert c.one(clear_multi_turn(1)).error == ErrorNumber.RESULT_FAIL  # still moving
    bus.step(3.0)
    assert c.one(clear_multi_turn(1)).error == 0
    assert 0 <= servo.read_item("Present Position") < 4096


def test_control_table_backup(make_bus):
    bus, c = make_bus(ids=[1])
    c.one(write(1, 9, b"\x00"))
    assert c.one(control_table_backup(1)).error == 0
    c.one(write(1, 9, b"\x10"))
    assert c.one(control_table_backup(1, restore=True)).error == 0
    bus.step(0.2)
    assert c.one(read(1, 9, 1)).params == b"\x00"


def test_inter_byte_timeout_drops_partial_packet(make_bus):
    _, c = make_bus(ids=[1])
    packet = ping(1).encode()
    c.port.reset_input_buffer()
    c.send(packet[:5])
    c.wait_processed()  # the first part has arrived on its own
    time.sleep(0.01)  # > 1.5 ms gap
    c.send(packet[5:])
    assert not c.receive(1, 0.1)
    assert c.one(ping(1)).id == 1


def test_crc_error_reply(make_bus):
    _, c = make_bus(ids=[1])
    bad = bytearray(ping(1).encode())
    bad[-1] ^= 0xFF
    replies = c.transact(bytes(bad))
    assert isinstance(replies[0], StatusPacket) and replies[0].error == ErrorNumber.CRC


def test_echo_comes_back_first(make_bus):
    _, c = make_bus(ids=[1], echo=True)
    packet = ping(1).encode()
    events = c.transact(packet, count=2)
    assert bytes(c.raw).startswith(packet)  # the host's own bytes first
    assert [type(e).__name__ for e in events] == ["InstructionPacket", "StatusPacket"]


def test_byte_faults_corrupt_replies(make_bus):
    _, c = make_bus(ids=[1], faults="corrupt=1.0,seed=3")
    c.port.reset_input_buffer()
    c.send(ping(1))
    assert not c.receive(1, 0.1)  # every reply byte has a flipped bit: no valid packet
    assert c.raw  # but bytes did arrive


def test_wire_timing_scales_with_baud(make_bus):
    """A 200-byte read at 57600 takes far longer than at 1 Mbps (ratio, not absolute).

    The fastest of a few repetitions is compared, so a scheduling hiccup of the
    shared machine does not decide the result.
    """
    durations = {}
    for baud in (57_600, 1_000_000):
        bus, c = make_bus(ids=[1], baud=baud, wire_timing=True, clock=REAL_TIME)
        bus.servos[1].write_item("Return Delay Time", 0)
        best = float("inf")
        for _ in range(4):
            start = time.monotonic()
            replies = c.transact(read(1, 0, 200), timeout_s=1.0)
            best = min(best, time.monotonic() - start)
            assert replies and len(replies[0].params) == 200
        durations[baud] = best
    # Wire time alone: 224 bytes -> 38.9 ms vs 2.2 ms.
    assert durations[57_600] > 5 * durations[1_000_000]


def test_sync_write_moves_all(make_bus):
    bus, c = make_bus(ids=[1, 2])
    for sid in (1, 2):
        bus.servos[sid].write_item("Torque Enable", 1)
    assert c.silent(sync_write(116, 4, {1: u32(800), 2: u32(1600)}))
    bus.step(1.5)
    assert abs(bus.servos[1].read_item("Present Position") - 800) <= 4
    assert abs(bus.servos[2].read_item("Present Position") - 1600) <= 4


def test_bulk_write_different_items(make_bus):
    from protocols.dynamixel import bulk_write

    bus, c = make_bus(ids=[1, 2])
    assert c.silent(bulk_write([(1, 65, b"\x01"), (2, 84, (640).to_bytes(2, "little"))]))
    assert bus.servos[1].read_item("LED") == 1
    assert bus.servos[2].read_item("Position P Gain") == 640


def test_low_supply_voltage_sets_input_voltage_error(make_bus):
    bus, c = make_bus(ids=[1])
    servo = bus.servos[1]
    c.one(write(1, 64, b"\x01"))
    servo.supply_voltage_v = 9.0  # below Min Voltage Limit 9.5 V
    bus.step(0.01)
    reply = c.one(read(1, 144, 2))
    assert int.from_bytes(reply.params, "little") == 90
    assert reply.error & ALERT_BIT
    assert c.one(read(1, 70, 1)).params == b"\x01"
    assert c.one(read(1, 64, 1)).params == b"\x01"  # not in the default Shutdown mask
    c.one(reboot(1))
    bus.step(0.2)
    assert c.one(read(1, 70, 1)).params == b"\x01"  # the cause persists: detected again
    servo.supply_voltage_v = 12.0
    c.one(reboot(1))
    bus.step(0.2)
    assert c.one(read(1, 70, 1)).params == b"\x00"


def test_status_return_level_zero_stops_sync_read_chain(make_bus):
    bus, c = make_bus(ids=[1, 2, 3])
    bus.servos[2].write_item("Status Return Level", 0)
    replies = c.transact(sync_read(132, 4, [1, 2, 3]), count=3, timeout_s=0.2)
    assert [r.id for r in replies] == [1]


def test_two_requests_in_one_write_both_answered_in_order(make_bus):
    _, c = make_bus(ids=[1, 2], wire_timing=True, clock=REAL_TIME)
    c.port.reset_input_buffer()
    c.send(read(1, 0, 2).encode() + read(2, 0, 2).encode())
    replies = c.receive(2, timeout_s=0.5)
    assert [r.id for r in replies] == [1, 2]


def test_collision_fault_drops_host_bytes_sent_during_a_reply(make_bus):
    """At 9600 baud a 200-byte read status occupies the wire from ~15 to ~235 ms."""
    bus, c = make_bus(ids=[1], baud=9600, wire_timing=True, clock=REAL_TIME, faults="collisions")
    c.port.reset_input_buffer()
    c.send(read(1, 0, 200))
    time.sleep(0.05)  # request (14.6 ms) done, the reply is on the wire until ~235 ms
    c.send(ping(1))
    replies = c.receive(2, timeout_s=0.6)
    assert [len(r.params) for r in replies] == [200]  # the read status only: ping lost
    assert bus.collisions == 1
    assert c.one(ping(1)).id == 1  # after the reply the line is free again


def test_while_a_host_talks_the_physics_ticks_in_idle_time_and_stops_when_it_is_quiet(
        make_bus):
    """Real time, wire timing: after a request the reader runs the 1 ms ticks as their
    boundaries pass (not when the next request arrives), for as long as the host has
    been talking recently; a quiet bus costs no wake-ups."""
    from firmware_sim.devices.dynamixel.bus import IDLE_TICKS_WHILE_ACTIVE_S

    bus, c = make_bus(ids=[1], wire_timing=True, clock=REAL_TIME)
    assert c.one(ping(1)).id == 1
    t0 = bus.sim_time_s
    time.sleep(IDLE_TICKS_WHILE_ACTIVE_S + 0.05)  # no request in between
    quiet = bus.sim_time_s
    assert quiet - t0 >= 0.001  # at least the first tick ran in idle time
    time.sleep(0.03)
    assert bus.sim_time_s == quiet  # the host is quiet: no more idle ticks
