"""The shared transaction loop: write, wait for what is expected, feed, until done or deadline."""

from __future__ import annotations

import time

import pytest

from firmware_sim.transports.pty_serial import PtySerialEndpoint
from handctl.transports.serial_port import SerialPort
from handctl.transports.transaction import Ended, FixedReply, transact


class CountingReply(FixedReply):
    """A FixedReply that counts how many reads fed it (wake-ups of the host)."""

    def __init__(self, length: int) -> None:
        super().__init__(length)
        self.feeds = 0

    def receive_data(self, data: memoryview) -> None:
        self.feeds += 1
        super().receive_data(data)


def _answering(ep: PtySerialEndpoint, reply: bytes, delay_s: float = 0.0) -> None:
    ep.start(lambda chunk, t: ep.send(reply, at=ep.reply_start(t, delay_s)))


@pytest.mark.parametrize(("length", "baud"), [(120, 115_200), (180, 1_000_000)])
def test_a_fixed_length_reply_arrives_whole_after_one_wake_up(length: int, baud: int) -> None:
    """The kernel holds the thread until the whole reply is there (VMIN), not one wake-up
    per paced chunk (the endpoint writes every 0.2 ms; 120 bytes at 115200 take ~10 ms).
    Above 64 bytes Linux returns a tty's input 64 bytes per read(2) while VMIN is larger;
    the port reads on without sleeping again."""
    reply = bytes(i % 256 for i in range(length))
    with PtySerialEndpoint(baud=baud) as ep:
        _answering(ep, reply)
        with SerialPort(ep.path, baud) as port:
            exchange = CountingReply(len(reply))
            assert transact(port, b"?", exchange, deadline=time.monotonic() + 1.0)
            assert exchange.data == reply
            assert exchange.feeds <= 2


def test_waking_per_chunk_is_what_kernel_waiting_avoids() -> None:
    reply = bytes(range(120))
    with PtySerialEndpoint(baud=115_200) as ep:
        _answering(ep, reply)
        with SerialPort(ep.path, 115_200) as port:
            port.wait = "chunks"
            exchange = CountingReply(len(reply))
            assert transact(port, b"?", exchange, deadline=time.monotonic() + 1.0)
            assert exchange.data == reply and exchange.feeds > 2


def test_the_deadline_ends_it_with_what_arrived() -> None:
    with PtySerialEndpoint(baud=1_000_000, wire_timing=False) as ep:
        _answering(ep, b"abc")
        with SerialPort(ep.path, 1_000_000) as port:
            exchange = FixedReply(5)
            t0 = time.monotonic()
            assert not transact(port, b"?", exchange, deadline=t0 + 0.1)
            assert time.monotonic() - t0 >= 0.1
            assert exchange.data == b"abc"


def test_a_reply_that_stops_mid_packet_ends_on_the_gap_bound_not_the_deadline() -> None:
    """After ``due``, a packet under way that brings no byte for ``gap_s`` is cut: the wait
    ends then (STALLED), long before the deadline, with what arrived handed over."""
    with PtySerialEndpoint(baud=1_000_000, wire_timing=False) as ep:
        _answering(ep, b"abc")
        with SerialPort(ep.path, 1_000_000) as port:
            t0 = time.monotonic()
            exchange = FixedReply(5)
            ended = transact(port, b"?", exchange, deadline=t0 + 2.0, due=t0 + 0.02,
                             gap_s=0.01)
            elapsed = time.monotonic() - t0
            assert ended is Ended.STALLED and not ended
            assert exchange.data == b"abc"
            # due 20 ms + gap 10 ms, with a generous allowance for a loaded machine
            assert 0.03 <= elapsed < 1.0


def test_silence_is_not_a_cut_reply_it_waits_to_the_deadline() -> None:
    """The gap bound only applies to a packet under way: no byte at all is the deadline's."""
    with PtySerialEndpoint(baud=1_000_000, wire_timing=False) as ep:
        ep.start(lambda chunk, t: None)
        with SerialPort(ep.path, 1_000_000) as port:
            t0 = time.monotonic()
            ended = transact(port, b"?", FixedReply(5), deadline=t0 + 0.1, due=t0 + 0.01,
                             gap_s=0.005)
            assert ended is Ended.DEADLINE
            assert time.monotonic() - t0 >= 0.1


def test_a_late_reply_that_comes_whole_completes_despite_the_gap_bound() -> None:
    """A reply that begins after ``due`` (a slow servo, a loaded host) still completes: the
    bound is between bytes of a packet, not from ``due``."""
    with PtySerialEndpoint(baud=1_000_000) as ep:
        _answering(ep, b"0123456789", delay_s=0.03)
        with SerialPort(ep.path, 1_000_000) as port:
            t0 = time.monotonic()
            exchange = FixedReply(10)
            ended = transact(port, b"?", exchange, deadline=t0 + 2.0, due=t0 + 0.001,
                             gap_s=0.005)
            assert ended is Ended.COMPLETE and exchange.data == b"0123456789"


def test_after_due_the_least_that_could_complete_is_awaited() -> None:
    """A reply shorter than hoped (an error status) is not waited for to the deadline."""

    class Hopeful(FixedReply):
        def bytes_expected(self) -> int:  # hopes for 10 bytes, 3 complete it
            return 10 - len(self._data) if not self.complete else 0

    with PtySerialEndpoint(baud=1_000_000, wire_timing=False) as ep:
        _answering(ep, b"abc")
        with SerialPort(ep.path, 1_000_000) as port:
            t0 = time.monotonic()
            exchange = Hopeful(3)
            assert transact(port, b"?", exchange, deadline=t0 + 2.0, due=t0 + 0.05)
            assert time.monotonic() - t0 < 1.0


def test_line_reads_still_return_single_bytes_after_a_sized_wait() -> None:
    with PtySerialEndpoint(baud=1_000_000, wire_timing=False) as ep:
        _answering(ep, b"0123456789")
        with SerialPort(ep.path, 1_000_000) as port:
            assert transact(port, b"?", FixedReply(10), deadline=time.monotonic() + 1.0)
            port.write(b"?")
            assert port.read_exact(10, time.monotonic() + 1.0) == b"0123456789"
            port.write(b"!")
            ep_reply = port.read_some(time.monotonic() + 1.0)
            assert ep_reply  # VMIN back at 1: a short read is not held for 255 bytes


def test_a_pyserial_url_port_works_the_same_way() -> None:
    """Ports without a descriptor (pyserial URL handlers) read what is expected too."""
    with SerialPort("loop://", 115_200) as port:  # the loopback hears what it is sent
        exchange = FixedReply(3)
        assert transact(port, b"abc", exchange, deadline=time.monotonic() + 0.5)
        assert exchange.data == b"abc"
        short = FixedReply(5)
        assert not transact(port, b"xyz", short, deadline=time.monotonic() + 0.1)
        assert short.data == b"xyz"

