"""The raw-traffic tap on a real pseudo-terminal: writes and reads are recorded with
their port when a sink is attached, and nothing when none is."""

from __future__ import annotations

import os
import time
import tty

import pytest

from handctl.transports import tap
from handctl.transports.serial_port import SerialPort


@pytest.fixture
def pty_port():
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    port = SerialPort(path, 115200)
    yield master, port, path
    port.close()
    os.close(master)
    os.close(slave)


def test_records_tx_and_rx_with_the_port(pty_port) -> None:
    master, port, path = pty_port
    ring = tap.RingTap()
    tap.attach(ring)
    try:
        port.write(b"\xff\xff\xfd\x00")
        assert os.read(master, 16) == b"\xff\xff\xfd\x00"
        os.write(master, b"\x01\x02")
        assert port.read_exact(2, time.monotonic() + 1.0) == b"\x01\x02"
    finally:
        tap.detach(ring)
    recs = ring.drain()
    assert [(r.direction, r.data, r.port) for r in recs] == [
        ("tx", b"\xff\xff\xfd\x00", path), ("rx", b"\x01\x02", path)]
    assert recs[0].t_s <= recs[1].t_s and ring.dropped == 0


def test_nothing_recorded_without_a_sink(pty_port) -> None:
    master, port, _ = pty_port
    ring = tap.RingTap()
    tap.attach(ring)
    tap.detach(ring)
    port.write(b"abc")
    os.read(master, 16)
    assert ring.drain() == [] and tap.sink is None


def test_full_ring_drops_oldest_and_counts() -> None:
    ring = tap.RingTap(size=3)
    for i in range(5):
        ring.record("p", "tx", bytes([i]))
    assert [r.data for r in ring.drain()] == [b"\x02", b"\x03", b"\x04"]
    assert ring.dropped == 2


def test_can_frames_are_tapped_with_their_id() -> None:
    from handctl.transports.can_bus import CanBus

    ring = tap.RingTap()
    a = CanBus("virtual:tap-test")
    b = CanBus("virtual:tap-test")
    tap.attach(ring)
    try:
        a.send(0x123, b"\x01\x02")
        msg = b.recv(1.0)
        assert msg is not None
    finally:
        tap.detach(ring)
        a.close()
        b.close()
    recs = [(r.direction, r.data, r.frame_id, r.port) for r in ring.drain()]
    assert recs == [("tx", b"\x01\x02", 0x123, "virtual:tap-test"),
                    ("rx", b"\x01\x02", 0x123, "virtual:tap-test")]


def test_read_into_is_tapped_with_a_copy(pty_port) -> None:
    master, port, _ = pty_port
    ring = tap.RingTap()
    tap.attach(ring)
    try:
        os.write(master, b"\x05\x06\x07")
        n = port.read_into(port.rx_view, 3, time.monotonic() + 1.0)
        assert n == 3
        port.rx_buffer[:3] = b"xyz"  # the driver reuses its buffer: the record must not change
    finally:
        tap.detach(ring)
    assert [(r.direction, r.data) for r in ring.drain()] == [("rx", b"\x05\x06\x07")]
