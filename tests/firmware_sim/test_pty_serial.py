"""The shared pty endpoint: raw bytes, honest pacing, echo, baud mismatch."""

from __future__ import annotations

import threading
import time

import serial

from firmware_sim.faults import ByteFaults
from firmware_sim.transports.pty_serial import PtySerialEndpoint


def _echo_device(ep: PtySerialEndpoint, delay_s: float = 0.0) -> None:
    def on_receive(chunk: bytes, t_done: float) -> None:
        ep.send(chunk, at=ep.reply_start(t_done, delay_s))

    ep.start(on_receive)


def test_raw_bytes_pass_unchanged() -> None:
    every_byte = bytes(range(256))
    with PtySerialEndpoint(baud=1_000_000, wire_timing=False) as ep:
        _echo_device(ep)
        with serial.Serial(ep.path, 1_000_000, timeout=2) as port:
            port.write(every_byte)
            assert port.read(256) == every_byte


def test_reply_never_arrives_before_its_wire_time() -> None:
    baud = 19200
    n = 96
    with PtySerialEndpoint(baud=baud) as ep:
        _echo_device(ep, delay_s=0.002)
        with serial.Serial(ep.path, baud, timeout=3) as port:
            start = time.monotonic()
            port.write(b"\x55" * n)
            got = port.read(n)
            elapsed = time.monotonic() - start
    assert got == b"\x55" * n
    # request on the wire + delay + reply on the wire: a lower bound, never early
    assert elapsed >= 2 * n * 10 / baud + 0.002


def test_half_duplex_echo_precedes_reply() -> None:
    with PtySerialEndpoint(baud=1_000_000, echo=True) as ep:
        ep.start(lambda chunk, t: ep.send(b"R" + chunk, at=ep.reply_start(t, 0.0005)))
        with serial.Serial(ep.path, 1_000_000, timeout=2) as port:
            port.write(b"abc")
            assert port.read(7) == b"abcRabc"


def test_wrong_client_baud_garbles_traffic() -> None:
    received: list[bytes] = []
    done = threading.Event()

    def on_receive(chunk: bytes, t: float) -> None:
        received.append(chunk)
        done.set()

    with PtySerialEndpoint(baud=57600, wire_timing=False) as ep:
        ep.start(on_receive)
        with serial.Serial(ep.path, 115200, timeout=1) as port:
            port.write(b"hello")
            assert done.wait(2)
    assert received and received[0] != b"hello" and len(received[0]) == 5


def test_byte_faults_drop_everything_at_rate_one() -> None:
    with PtySerialEndpoint(baud=1_000_000, wire_timing=False,
                           faults=ByteFaults(drop=1.0, seed=1)) as ep:
        _echo_device(ep)
        with serial.Serial(ep.path, 1_000_000, timeout=0.3) as port:
            port.write(b"12345")
            assert port.read(5) == b""


def test_a_slow_reader_loses_nothing() -> None:
    # The pty buffer holds a few KB; a client that pauses must still get every
    # byte of every message once it reads again (no message is ever cut).
    messages = [bytes([i % 251]) * 97 for i in range(600)]  # ~58 KB
    with PtySerialEndpoint(baud=1_000_000, wire_timing=False) as ep:
        ep.start(lambda chunk, t: None)
        with serial.Serial(ep.path, 1_000_000, timeout=2) as port:
            for m in messages:
                ep.send(m)
            time.sleep(0.3)  # not reading: the pty fills, the writer waits
            assert ep.queued_bytes > 0
            got = port.read(sum(map(len, messages)))
    assert got == b"".join(messages)
    assert ep.bytes_lost == 0


def _arrivals(port: serial.Serial, n: int, timeout_s: float) -> list[tuple[float, bytes]]:
    """(instant, bytes) of every read until ``n`` bytes have arrived."""
    got: list[tuple[float, bytes]] = []
    total = 0
    deadline = time.monotonic() + timeout_s
    while total < n and time.monotonic() < deadline:
        chunk = port.read(max(1, port.in_waiting))
        if chunk:
            got.append((time.monotonic(), chunk))
            total += len(chunk)
    return got


def test_a_chain_is_one_transmission_with_each_part_at_its_instant() -> None:
    """Three status packets with return delays in between (a SYNC_READ chain)."""
    baud = 115200
    byte_s = 10 / baud
    parts = [b"A" * 12, b"B" * 12, b"C" * 12]
    gap_s = 0.004
    with PtySerialEndpoint(baud=baud) as ep:
        ep.start(lambda chunk, t: None)
        with serial.Serial(ep.path, baud, timeout=0.01) as port:
            t0 = time.monotonic() + 0.005
            starts = [t0, t0 + 12 * byte_s + gap_s, t0 + 2 * (12 * byte_s + gap_s)]
            ep.send_chain(list(zip(starts, parts, strict=True)))
            got = _arrivals(port, 36, timeout_s=2.0)
    data = b"".join(chunk for _, chunk in got)
    assert data == b"".join(parts)
    # No byte is early: the k-th byte of part p has crossed the wire by then.
    seen = 0
    for instant, chunk in got:
        seen += len(chunk)
        part, index = divmod(seen - 1, 12)
        assert instant >= starts[part] + (index + 1) * byte_s
    end = starts[2] + 12 * byte_s
    assert got[-1][0] - end < 0.05  # generous: a loaded machine wakes threads late


def test_a_late_part_does_not_push_back_the_following_parts() -> None:
    """Lateness never adds up: part k starts at max(its instant, the modelled end of
    part k-1), so a chain handed over late is written out at once, in order."""
    baud = 9600  # 150 bytes = 156 ms on the wire
    with PtySerialEndpoint(baud=baud) as ep:
        ep.start(lambda chunk, t: None)
        with serial.Serial(ep.path, baud, timeout=0.01) as port:
            past = time.monotonic() - 1.0  # the whole chain was due long ago
            ep.send_chain([(past, b"x" * 50), (past + 0.06, b"y" * 50),
                           (past + 0.12, b"z" * 50)])
            t_sent = time.monotonic()
            got = _arrivals(port, 150, timeout_s=2.0)
    assert b"".join(c for _, c in got) == b"x" * 50 + b"y" * 50 + b"z" * 50
    # Written at once -- pacing from "now" part by part would take >= 156 ms.
    assert got[-1][0] - t_sent < 0.1


def test_a_reply_paced_in_the_reader_thread_keeps_its_wire_time() -> None:
    # transmit_here: the device answers from its reader thread (no writer hand-over);
    # the reply is still never early, and the call reports that it sent it.
    baud = 19200
    n = 96
    sent: list[bool] = []

    with PtySerialEndpoint(baud=baud) as ep:
        def on_receive(chunk: bytes, t_done: float) -> None:
            sent.append(ep.transmit_here([(ep.reply_start(t_done, 0.002), chunk)]))

        ep.start(on_receive)
        with serial.Serial(ep.path, baud, timeout=3) as port:
            start = time.monotonic()
            port.write(b"\x55" * n)
            got = port.read(n)
            elapsed = time.monotonic() - start
    assert got == b"\x55" * n
    assert sent and all(sent)
    assert elapsed >= 2 * n * 10 / baud + 0.002


def test_transmit_here_declines_with_echo_so_the_echo_comes_first() -> None:
    declined: list[bool] = []
    with PtySerialEndpoint(baud=1_000_000, echo=True) as ep:
        def on_receive(chunk: bytes, t: float) -> None:
            parts = [(ep.reply_start(t, 0.0005), b"R" + chunk)]
            if not ep.transmit_here(parts):
                declined.append(True)
                ep.send_chain(parts)

        ep.start(on_receive)
        with serial.Serial(ep.path, 1_000_000, timeout=2) as port:
            port.write(b"abc")
            assert port.read(7) == b"abcRabc"
    assert declined


def test_a_short_part_is_released_whole_and_never_before_its_last_byte() -> None:
    """A part of at most PACE_CHUNK_S of wire time (a status packet) is written in one
    piece once its last byte has crossed: a late pacing wake-up never splits a packet
    (a host bounding the gap between bytes would take the pause for a lost byte)."""
    baud = 57600  # 5 bytes = 0.87 ms on the wire, under PACE_CHUNK_S
    byte_s = 10 / baud
    with PtySerialEndpoint(baud=baud) as ep:
        ep.start(lambda chunk, t: None)
        with serial.Serial(ep.path, baud, timeout=0.01) as port:
            for _ in range(5):
                # handed over late, in the middle of the first packet's wire time (as
                # a loaded simulator does): its first bytes are due already
                t0 = time.monotonic() - 2.5 * byte_s
                ep.send_chain([(t0, b"abcde"), (t0, b"fghij")])
                got = _arrivals(port, 10, timeout_s=2.0)
                assert b"".join(c for _, c in got) == b"abcdefghij"
                # every byte of a packet comes no earlier than the packet's last byte
                # crossed the wire (byte-wise pacing would release "a" after 1 byte time)
                seen = 0
                for instant, chunk in got:
                    first_part = seen // 5
                    seen += len(chunk)
                    assert instant >= t0 + 5 * (first_part + 1) * byte_s


def test_idle_work_runs_in_the_wait_before_the_first_byte() -> None:
    """transmit_here's idle work runs while the reply waits for its wire time (before
    any byte of it is written), and the reply still keeps its wire time."""
    baud = 19200
    order: list[str] = []
    with PtySerialEndpoint(baud=baud) as ep:
        def on_receive(chunk: bytes, t_done: float) -> None:
            def idle() -> None:
                order.append(f"idle after {ep.bytes_out} bytes out")

            ep.transmit_here([(ep.reply_start(t_done, 0.005), b"\x55" * 20)], idle)
            order.append("sent")

        ep.start(on_receive)
        with serial.Serial(ep.path, baud, timeout=3) as port:
            start = time.monotonic()
            port.write(b"?")
            got = port.read(20)
            elapsed = time.monotonic() - start
    assert got == b"\x55" * 20
    assert order == ["idle after 0 bytes out", "sent"]
    assert elapsed >= 21 * 10 / baud + 0.005
