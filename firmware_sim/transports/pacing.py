"""Sleeping until a modelled instant, within microseconds: how the serial endpoint
paces bytes onto its modelled wire (:mod:`firmware_sim.transports.pty_serial`)."""

from __future__ import annotations

import time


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
