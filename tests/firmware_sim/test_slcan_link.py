"""The slcan adapter's in-process device link (``SlcanPtyAdapter(None)``): same wire model.

Through the real pty (python-can's slcan interface and raw LAWICEL bytes), as
test_slcan_pty.py does for the virtual-channel form.
"""

import time

import can
import pytest
import serial

from firmware_sim.transports.slcan_codec import FLAG_BUS_ERROR, FLAG_OVERRUN
from firmware_sim.transports.slcan_link import SlcanDeviceBus
from firmware_sim.transports.slcan_pty import SlcanPtyAdapter
from protocols.hydraulic.can_timing import exact_frame_bits


@pytest.fixture
def link():
    ad = SlcanPtyAdapter(None)
    assert isinstance(ad.device_bus, SlcanDeviceBus)
    yield ad, ad.device_bus
    ad.close()


def _recv(bus: can.BusABC, timeout_s: float) -> can.Message | None:
    return bus.recv(timeout=timeout_s)


def test_frames_both_ways_through_python_can_slcan(link):
    ad, devices = link
    host = can.Bus(interface="slcan", channel=ad.path, bitrate=1_000_000, sleep_after_open=0)
    try:
        host.send(can.Message(arbitration_id=0x201, data=b"\x11\x22\x33\x44",
                              is_extended_id=False))
        got = _recv(devices, 1.0)
        assert got is not None and got.arbitration_id == 0x201
        assert bytes(got.data) == b"\x11\x22\x33\x44"
        devices.send(can.Message(arbitration_id=0x181, data=bytes(range(7)),
                                 is_extended_id=False))
        devices.send(can.Message(arbitration_id=0x1ABCDE, data=b"\xff", is_extended_id=True))
        assert host.recv(timeout=0.2) is None  # held until the tick hands them over
        assert devices.deliver_held() == 2
        first, second = host.recv(timeout=1.0), host.recv(timeout=1.0)
        assert first is not None and first.arbitration_id == 0x181
        assert bytes(first.data) == bytes(range(7))
        assert second is not None and second.is_extended_id and second.arbitration_id == 0x1ABCDE
        assert (ad.frames_to_host, ad.frames_from_host) == (2, 1)
    finally:
        host.shutdown()


def test_a_host_frame_reaches_the_devices_after_its_bit_time():
    ad = SlcanPtyAdapter(None, bitrate_bps=10_000)  # 10 kbit/s: a frame takes ~10 ms
    port = serial.Serial(ad.path, 115200, timeout=1.0)
    try:
        port.write(b"O\r")
        assert port.read_until(b"\r") == b"\r"
        data = bytes(8)
        t_write = time.monotonic()
        port.write(b"t2018" + data.hex().encode() + b"\r")
        assert port.read_until(b"\r") == b"z\r"
        got = ad.device_bus.recv(timeout=1.0)
        elapsed = time.monotonic() - t_write
        bits = exact_frame_bits(0x201, data)
        assert got is not None and got.arbitration_id == 0x201
        # the devices see it only once its last bit has passed: a lower bound (load adds)
        assert elapsed >= bits / 10_000
        assert ad.bits_on_bus == bits
    finally:
        port.close()
        ad.close()


def test_device_frames_leave_at_their_bit_time_and_the_fifo_counts_held_lines():
    ad = SlcanPtyAdapter(None, bitrate_bps=125_000, max_host_backlog_bytes=64)
    port = serial.Serial(ad.path, 115200, timeout=2.0)
    try:
        port.write(b"O\r")
        assert port.read_until(b"\r") == b"\r"
        data = bytes([0x55] * 8)
        t0 = time.monotonic()
        for _ in range(5):  # 22-byte lines: two fit the 64-byte FIFO, held or queued
            ad.device_bus.send(can.Message(arbitration_id=0x181, data=data,
                                           is_extended_id=False))
        assert ad.device_bus.deliver_held() == 2
        assert (ad.frames_lost, ad.frames_lost_host_backlog) == (3, 3)
        assert ad.flags & FLAG_OVERRUN
        lines = [port.read_until(b"\r") for _ in range(2)]
        assert all(line.startswith(b"t1818") for line in lines)
        # all five occupied the bus (the loss is at the FIFO towards the host), and the
        # second line reached the host no sooner than two frame times after the first send
        assert ad.frames_on_bus == 5
        assert time.monotonic() - t0 >= 2 * exact_frame_bits(0x181, data) / 125_000
    finally:
        port.close()
        ad.close()


def test_unplugged_or_wrong_bit_rate_nothing_passes(link):
    ad, devices = link
    port = serial.Serial(ad.path, 115200, timeout=0.3)
    try:
        port.write(b"O\r")
        assert port.read_until(b"\r") == b"\r"
        ad.bus_connected = False
        devices.send(can.Message(arbitration_id=0x181, data=b"\x01", is_extended_id=False))
        assert devices.deliver_held() == 0
        port.write(b"t2011AA\r")
        assert port.read_until(b"\r") == b"z\r"  # the adapter takes it; no node acks it
        assert devices.recv(timeout=0.1) is None
        assert ad.flags & FLAG_BUS_ERROR
    finally:
        port.close()


def test_recv_waits_and_shutdown_wakes_it(link):
    _, devices = link
    t0 = time.monotonic()
    assert devices.recv(timeout=0.05) is None
    assert time.monotonic() - t0 >= 0.05
    devices.deliver(can.Message(arbitration_id=0x201, data=b"\x01", is_extended_id=False))
    assert devices.recv(timeout=0.0) is not None
    devices.shutdown()
    assert devices.recv(timeout=None) is None  # a shut-down bus does not block
