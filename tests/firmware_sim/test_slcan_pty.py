"""The slcan (LAWICEL) adapter on a pty: python-can's slcan interface and raw bytes."""

import itertools
import socket
import time

import can
import pytest
import serial

from firmware_sim.transports.slcan_codec import (
    FLAG_BUS_ERROR,
    btr_bitrate,
    format_frame,
    parse_frame,
)
from firmware_sim.transports.slcan_pty import SlcanPtyAdapter
from protocols.hydraulic.can_timing import exact_frame_bits

_names = itertools.count()


@pytest.fixture
def adapter():
    ad = SlcanPtyAdapter(f"slcan-test-{next(_names)}")
    bus = can.Bus(interface="virtual", channel=ad.channel)  # the simulated devices' side
    yield ad, bus
    bus.shutdown()
    ad.close()


@pytest.fixture
def raw(adapter):
    ad, _ = adapter
    port = serial.Serial(ad.path, 115200, timeout=1.0)
    yield port
    port.close()


def ask(port, command: bytes) -> bytes:
    port.write(command + b"\r")
    out = b""
    while not out.endswith((b"\r", b"\a")):
        chunk = port.read(1)
        assert chunk, f"no reply to {command!r} (got {out!r})"
        out += chunk
    return out


def test_python_can_slcan_opens_the_pty_like_an_adapter(adapter):
    ad, devices = adapter
    host = can.Bus(interface="slcan", channel=ad.path, bitrate=1_000_000, sleep_after_open=0)
    try:
        assert host.get_version(1.0) == (10, 13)
        assert host.get_serial_number(1.0) == "HC01"
        assert ad.is_open and ad.host_bitrate_bps == 1_000_000
        host.send(can.Message(arbitration_id=0x201, data=b"\x11\x22\x33\x44",
                              is_extended_id=False))
        got = devices.recv(timeout=1.0)
        assert got is not None and got.arbitration_id == 0x201
        assert bytes(got.data) == b"\x11\x22\x33\x44"
        devices.send(can.Message(arbitration_id=0x181, data=bytes(range(7)), is_extended_id=False))
        devices.send(can.Message(arbitration_id=0x1ABCDE, data=b"\xff", is_extended_id=True))
        first = host.recv(timeout=1.0)
        second = host.recv(timeout=1.0)
        assert first is not None and first.arbitration_id == 0x181
        assert bytes(first.data) == bytes(range(7)) and not first.is_extended_id
        assert second is not None and second.is_extended_id and second.arbitration_id == 0x1ABCDE
    finally:
        host.shutdown()
    deadline = time.monotonic() + 2.0  # python-can sends C on shutdown; the adapter closes
    while ad.is_open and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not ad.is_open


def test_lawicel_command_replies(raw, adapter):
    ad, _ = adapter
    assert ask(raw, b"V") == b"V1013\r"
    assert ask(raw, b"N") == b"NHC01\r"
    assert ask(raw, b"C") == b"\a"  # not open
    assert ask(raw, b"t1234") == b"\a"  # transmit while closed
    assert ask(raw, b"S9") == b"\a"  # no such rate code
    assert ask(raw, b"S6") == b"\r"
    assert ad.host_bitrate_bps == 500_000
    assert ask(raw, b"s0014") == b"\r"  # BTR 00/14 at 8 MHz = 1 Mbit/s
    assert ad.host_bitrate_bps == 1_000_000
    assert ask(raw, b"Z1") == b"\r"
    assert ask(raw, b"") == b"\r"
    assert ask(raw, b"O") == b"\r"
    assert ask(raw, b"O") == b"\a"  # already open
    assert ask(raw, b"S8") == b"\a"  # bit rate only while closed
    assert ask(raw, b"t12321122") == b"z\r"
    assert ask(raw, b"T1234567811F") == b"Z\r"
    assert ask(raw, b"r1230") == b"z\r"
    assert ask(raw, b"t1232112") == b"\a"  # data shorter than DLC
    assert ask(raw, b"t12391122") == b"\a"  # DLC 9
    assert ask(raw, b"tXYZ0") == b"\a"
    assert ask(raw, b"Q") == b"\a"
    assert ask(raw, b"F") == b"F00\r"
    assert ask(raw, b"C") == b"\r"
    assert ask(raw, b"L") == b"\r"
    assert ask(raw, b"t1230") == b"\a"  # listen only: no transmit


def test_timestamps_are_appended_when_enabled(raw, adapter):
    _, devices = adapter
    assert ask(raw, b"Z1") == b"\r"
    assert ask(raw, b"O") == b"\r"
    devices.send(can.Message(arbitration_id=0x185, data=b"\x01\x02", is_extended_id=False))
    line = ask(raw, b"")  # the empty command's \r may come before or after the frame
    while not line.startswith(b"t"):
        line = raw.read_until(b"\r")
    assert line[:9] == b"t18520102" and len(line) == 9 + 4 + 1
    int(line[9:13], 16)


def test_wrong_bitrate_sees_only_bus_errors(raw, adapter):
    ad, devices = adapter
    assert ask(raw, b"S4") == b"\r"  # 125 k on a 1 M bus
    assert ask(raw, b"O") == b"\r"
    devices.send(can.Message(arbitration_id=0x181, data=b"\x01", is_extended_id=False))
    assert ask(raw, b"t2010") == b"z\r"  # accepted into the FIFO ...
    assert devices.recv(timeout=0.2) is None  # ... but never appears on the bus
    flags = ask(raw, b"F")
    assert int(flags[1:3], 16) & FLAG_BUS_ERROR
    assert ad.frames_to_host == 0


def test_frames_take_their_bit_time_on_the_bus():
    """Wire time accounting is exact; a burst reaches the host no sooner than its bit time."""
    elapsed = {}
    for rate in (125_000, 1_000_000):
        ad = SlcanPtyAdapter(f"slcan-timing-{next(_names)}", bitrate_bps=rate,
                             max_backlog_s=1.0)
        devices = can.Bus(interface="virtual", channel=ad.channel)
        port = serial.Serial(ad.path, 115200, timeout=2.0)
        try:
            assert ask(port, b"O") == b"\r"
            data = bytes([0x55] * 8)
            t0 = time.monotonic()
            for _ in range(100):
                devices.send(can.Message(arbitration_id=0x181, data=data, is_extended_id=False))
            lines = [port.read_until(b"\r") for _ in range(100)]
            elapsed[rate] = time.monotonic() - t0
            assert all(line.startswith(b"t1818") for line in lines)
            bits = exact_frame_bits(0x181, data)
            # The last frame cannot have left the bus before 100 frame times, nor reached
            # the host earlier (a lower bound: machine load can only add to it).
            assert ad._bus_free_at - t0 >= 100 * bits / rate - 1e-6
            assert (ad.frames_on_bus, ad.bits_on_bus) == (100, 100 * bits)
            assert elapsed[rate] >= 100 * bits / rate
        finally:
            port.close()
            devices.shutdown()
            ad.close()


def test_overload_loses_frames_and_flags_overrun():
    ad = SlcanPtyAdapter(f"slcan-over-{next(_names)}", bitrate_bps=10_000, max_backlog_s=0.02)
    devices = can.Bus(interface="virtual", channel=ad.channel)
    port = serial.Serial(ad.path, 115200, timeout=1.0)
    try:
        assert ask(port, b"O") == b"\r"
        for _ in range(20):  # 20 × ~13 ms at 10 kbit/s, backlog limit 20 ms
            devices.send(can.Message(arbitration_id=0x181, data=bytes(8), is_extended_id=False))
        deadline = time.monotonic() + 2.0
        while ad.frames_lost + ad.frames_to_host < 20 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert ad.frames_lost > 10
        port.reset_input_buffer()
        time.sleep(0.2)
        port.reset_input_buffer()
        flags = ask(port, b"F")
        assert int(flags[1:3], 16) & 0x08
        # Host frames beyond the backlog are refused: the transmit FIFO is full.
        replies = [ask(port, b"t2018" + b"00" * 8) for _ in range(6)]
        assert replies[0] == b"z\r" and b"\a" in replies
        assert int(ask(port, b"F")[1:3], 16) & 0x02
    finally:
        port.close()
        devices.shutdown()
        ad.close()


def test_codec_helpers():
    msg = can.Message(arbitration_id=0x7FF, data=b"\xde\xad", is_extended_id=False)
    assert format_frame(msg) == "t7FF2DEAD"
    back = parse_frame("t7FF2DEAD")
    assert back is not None and back.arbitration_id == 0x7FF and bytes(back.data) == b"\xde\xad"
    assert parse_frame("t8000") is None  # 11-bit id out of range
    assert parse_frame("T2000000000") is None  # 29-bit id out of range
    assert parse_frame("r1232") is not None and parse_frame("r12321122") is None
    assert btr_bitrate("031C") == 125_000
    assert btr_bitrate("zz") is None


def _socketcan_available() -> bool:
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
        s.bind(("vcan0",))
        s.close()
        return True
    except (OSError, AttributeError):
        return False


@pytest.mark.skipif(not _socketcan_available(), reason="no vcan0 SocketCAN device here")
def test_socketcan_when_a_vcan_device_exists():
    from firmware_sim.devices.hydraulic import DriveNodeGroup, DrivePlant, SimulatedDriveNode

    device = can.Bus(interface="socketcan", channel="vcan0")
    host = can.Bus(interface="socketcan", channel="vcan0")
    node = SimulatedDriveNode(device, 1, DrivePlant(), 100.0)
    group = DriveNodeGroup(device, [node])
    group.start()
    try:
        msg = host.recv(timeout=1.0)
        assert msg is not None and msg.arbitration_id == 0x181
    finally:
        group.close()
        host.shutdown()
        device.shutdown()


def test_slow_host_loses_whole_frames_with_the_overrun_flag_never_a_cut_line():
    ad = SlcanPtyAdapter(f"slcan-slow-{next(_names)}", wire_timing=False,
                         max_host_backlog_bytes=512)
    devices = can.Bus(interface="virtual", channel=ad.channel)
    port = serial.Serial(ad.path, 115200, timeout=1.0)
    try:
        assert ask(port, b"O") == b"\r"
        # The host does not read while the nodes send far more than the pty and the
        # FIFO hold (kept well below the pty endpoint's 1 s stall limit), then reads all.
        sent = 0
        t_end = time.monotonic() + 0.15
        while time.monotonic() < t_end:
            for _ in range(50):
                devices.send(can.Message(arbitration_id=0x181 + sent % 12,
                                         data=bytes([sent % 256] * 7), is_extended_id=False))
                sent += 1
        data = b""
        quiet_since = time.monotonic()
        deadline = quiet_since + 20.0
        while time.monotonic() < deadline:
            chunk = port.read(port.in_waiting or 1)
            if chunk:
                data += chunk
                quiet_since = time.monotonic()
            elif (ad.frames_lost + ad.frames_to_host == sent
                  and time.monotonic() - quiet_since > 0.3):
                break
        assert ad.frames_lost_host_backlog > 0 and ad.frames_lost == ad.frames_lost_host_backlog
        assert ad.frames_lost + ad.frames_to_host == sent
        lines = data.split(b"\r")
        assert lines[-1] == b""
        frames = [parse_frame(line.decode()) for line in lines[:-1]]
        assert all(f is not None for f in frames), "a frame reached the host cut"
        assert len(frames) == ad.frames_to_host
        assert ad.endpoint.bytes_lost == 0
        assert int(ask(port, b"F")[1:3], 16) & 0x08  # reported as a data overrun
    finally:
        port.close()
        devices.shutdown()
        ad.close()
