"""Sleeping until a modelled instant, within microseconds, and pacing a transmission's
bytes onto the modelled wire that way (:func:`pace`, for
:mod:`firmware_sim.transports.pty_serial`)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence


def tighten_timer_slack() -> None:
    """Ask Linux for 1 µs timer slack on this thread (default 50 µs), so sleeps end
    within microseconds of their deadline. Best effort: elsewhere it does nothing."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_timerslack = 29
        libc.prctl(pr_set_timerslack, 1000, 0, 0, 0)
    except (OSError, AttributeError):
        pass


#: The end of a transmission is met by sleeping until this long before it, then
#: polling the clock: a thread woken from sleep on a virtual machine often runs
#: 50-100 µs late, which at 1 Mbps is five to ten characters. The spin costs CPU
#: only while bytes are on the modelled wire; an idle port still sleeps.
SPIN_S = 0.00012


def arrive_at(deadline: float) -> None:
    """Return at ``deadline`` (monotonic s), never before, within a few µs."""
    sleep_until(deadline - SPIN_S)
    while time.monotonic() < deadline:
        pass


def sleep_until(deadline: float) -> None:
    delay = deadline - time.monotonic()
    if delay > 0:
        time.sleep(delay)


#: Idle work handed to :func:`pace` (``PtySerialEndpoint.transmit_here``) runs while the
#: bytes wait for their wire time only if at least this much of the transmission is
#: ahead, s (the device's physics catch-up takes 50-200 µs in Python); otherwise after
#: the last byte.
IDLE_WORK_MIN_S = 0.0003

#: Shortest interval between two paced writes of one transmission, s: bytes come in
#: bursts (as a USB adapter's latency timer also makes them), never early, and one
#: wake-up per ms of reply keeps long reply chains cheap.
PACE_CHUNK_S = 0.001


def pace(parts: Sequence[tuple[float, bytes]], line_free: float, byte_time: float,
         write: Callable[[bytes], None], idle: Callable[[], None] | None = None
         ) -> tuple[float, Callable[[], None] | None]:
    """Write one transmission's ``parts`` (start instant, bytes) as they cross the
    modelled wire; returns (the instant its last byte crossed, ``idle`` if not run).

    Part *k* starts at ``max(its instant, end of part k-1)``, the first no earlier
    than ``line_free`` (monotonic s); ``write`` takes the bytes whose last bit has
    passed. ``idle`` runs once in the wait before the first byte, if at least
    :data:`IDLE_WORK_MIN_S` of the transmission is ahead.
    """
    # Half-duplex wire: a transmission waits for the line to be free. The whole
    # schedule is known up front: part k starts at max(its instant, end of k-1).
    schedule = []
    t = line_free
    for at, data in parts:
        t = max(at, t)
        schedule.append((t, data))
        t += len(data) * byte_time
    chain_end = t
    k = sent = 0  # part being sent, bytes of it already written
    started = False  # a byte of this transmission has been written
    while k < len(schedule):
        now = time.monotonic()
        due = bytearray()
        while k < len(schedule):  # everything whose last bit has passed, all parts
            start, data = schedule[k]
            size = len(data)
            if now <= start:
                upto = 0
            elif size * byte_time <= PACE_CHUNK_S:
                # A short part (a status packet) goes out whole once its last bit has
                # passed: a late wake-up of this thread then never splits a packet
                # (a host would take the pause for bytes lost on the line).
                upto = size if now >= start + size * byte_time else 0
            else:
                upto = min(size, int((now - start) / byte_time))
            if upto > sent:
                due += data[sent:upto]
                sent = upto
            if sent < size:
                break
            k, sent = k + 1, 0
        if due:
            write(bytes(due))
            started = True
        if k == len(schedule):
            break
        start, data = schedule[k]
        if idle is not None and not started \
                and chain_end - time.monotonic() >= IDLE_WORK_MIN_S:
            # In time that would be spent asleep, before the first byte (never inside
            # a packet); the schedule stays absolute.
            idle()
            idle = None
            continue
        # Wake at most every PACE_CHUNK_S (fewer, larger writes, as a USB adapter
        # delivers in bursts), and exactly at the end of the transmission, which
        # is what a reader waits for.
        size = len(data)
        step = size if size * byte_time <= PACE_CHUNK_S else sent + 1
        wake = min(chain_end, max(start + step * byte_time, now + PACE_CHUNK_S))
        if wake == chain_end:
            # Everything left goes out at the end: build it before the wait, so only
            # the write follows the instant (the host's wait ends on this write).
            rest = bytearray(schedule[k][1][sent:])
            for _, data in schedule[k + 1:]:
                rest += data
            arrive_at(chain_end)
            write(bytes(rest))
            break
        sleep_until(wake)
    return chain_end, idle
