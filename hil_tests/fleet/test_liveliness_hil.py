"""A hand's liveliness token on zenoh: gone when its daemon is killed (TCP closed by the
kernel: seen at once) or frozen (the peer stops answering: the lease, 3 s in every
shipped config), back when a frozen one thaws, and the other hands carry on.

Stated bounds (generous for a shared, loaded machine; the measured times are in
docs/fleet.md): killed -> token gone within 2 s; frozen -> within lease + 3 s = 6 s.
"""

from __future__ import annotations

import signal
import threading
import time
from typing import Any

import pytest

from handctl.daemon.client import ConnectionFailed
from handctl.fleet.launch import LEASE_MS

pytestmark = pytest.mark.backdoor("dynamixel")

KILLED_WITHIN_S = 2.0
FROZEN_WITHIN_S = LEASE_MS / 1e3 + 3.0


class Watch:
    """Liveliness changes and state arrivals, per hand, with their times."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.changes: list[tuple[str, bool, float]] = []
        self.states: dict[str, list[float]] = {}

    def alive(self, hand: str, up: bool) -> None:
        with self.lock:
            self.changes.append((hand, up, time.monotonic()))

    def state(self, hand: str, msg: dict[str, Any]) -> None:
        with self.lock:
            self.states.setdefault(hand, []).append(time.monotonic())

    def wait(self, hand: str, up: bool, since: float, within_s: float) -> float:
        """Seconds from ``since`` to the change, or fail after ``within_s``."""
        deadline = since + within_s
        while time.monotonic() < deadline + 0.5:
            with self.lock:
                for h, u, t in self.changes:
                    if h == hand and u == up and t >= since:
                        return t - since
            time.sleep(0.02)
        pytest.fail(f"{hand}: liveliness {'up' if up else 'gone'} not seen within "
                    f"{within_s:g} s")

    def rate(self, hand: str, t0: float, t1: float) -> float:
        with self.lock:
            return sum(t0 <= t < t1 for t in self.states.get(hand, [])) / (t1 - t0)


def test_a_frozen_then_killed_daemon_loses_its_token_and_the_other_hand_carries_on(
        ruth: Any, planner: Any, make_hand: Any) -> None:
    heidari = make_hand("heidari", "heidari1", state_hz=20.0)
    fleet = planner(ruth, heidari)
    watch = Watch()
    fleet.on_alive(watch.alive)
    fleet.on_state(watch.state)
    time.sleep(0.5)

    t_stop = time.monotonic()
    heidari.daemon.send_signal(signal.SIGSTOP)
    frozen_s = watch.wait("heidari1", False, t_stop, FROZEN_WITHIN_S)
    assert frozen_s >= 0.5 * LEASE_MS / 1e3  # it is the lease, not something else
    # the other hand carried on: its state kept coming while this one was frozen
    assert watch.rate("ruth1", t_stop, t_stop + frozen_s) > 0.5 * 50
    assert fleet.alive() == {"ruth1"}

    t_cont = time.monotonic()
    heidari.daemon.send_signal(signal.SIGCONT)  # the planner's connect retries find it
    back_s = watch.wait("heidari1", True, t_cont, 10.0)
    assert fleet.call("heidari1", "status", {"sections": ["lifecycle"]})

    t_kill = time.monotonic()
    heidari.daemon.send_signal(signal.SIGKILL)
    killed_s = watch.wait("heidari1", False, t_kill, KILLED_WITHIN_S)
    t_call = time.monotonic()
    with pytest.raises(ConnectionFailed, match="nothing on the network serves it"):
        fleet.call("heidari1", "status")  # a planner calling it is told at once
    assert time.monotonic() - t_call < 2.0
    time.sleep(0.5)
    assert "ruth1" in fleet.alive()
    assert watch.rate("ruth1", t_kill, t_kill + killed_s + 0.5) > 0.5 * 50
    assert fleet.call("ruth1", "status", {"sections": ["lifecycle"]})
    print(f"frozen -> gone {frozen_s:.2f} s; thawed -> back {back_s:.2f} s; "
          f"killed -> gone {killed_s:.3f} s")
