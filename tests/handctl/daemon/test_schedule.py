"""Absolute-deadline schedule: on-time cycles keep phase, an overrun skips, never bursts."""

from __future__ import annotations

import itertools
import threading
import time

import pytest

from handctl.daemon.schedule import Schedule, sleep_until


def test_on_time_cycles_keep_their_phase() -> None:
    s = Schedule(0.005, t0_s=10.0)
    for k in range(1000):
        assert s.due_s == pytest.approx(10.0 + k * 0.005)
        # work of 1 ms, finishing within the slot
        assert s.advance(s.due_s + 0.001) == (False, 0)
    # no drift after 1000 cycles: the slots are absolute
    assert s.due_s == pytest.approx(10.0 + 1000 * 0.005, abs=1e-9)


def test_overrun_skips_to_the_next_future_slot() -> None:
    s = Schedule(0.005, t0_s=0.0)
    # cycle 0 runs 12.3 ms: slots 1 and 2 have begun; the next cycle is slot 3
    missed, skipped = s.advance(0.0123)
    assert (missed, skipped) == (True, 2)
    assert s.k == 3 and s.due_s == pytest.approx(0.015)
    assert s.due_s > 0.0123  # never a cycle for a slot already begun: no burst


def test_overrun_by_less_than_a_slot_skips_that_slot() -> None:
    s = Schedule(0.005, t0_s=0.0)
    missed, skipped = s.advance(0.0051)
    assert (missed, skipped) == (True, 1)
    assert s.due_s == pytest.approx(0.010)  # slot 1 began at 5 ms, already past


def test_a_long_stall_costs_one_late_cycle_not_a_burst() -> None:
    s = Schedule(0.005, t0_s=0.0)
    s.advance(0.001)
    # a 184 ms scheduler stall (seen on the shared VM): one cycle resumes after it
    missed, skipped = s.advance(0.005 + 0.184)
    assert missed and skipped == 36
    starts = [s.due_s]
    for _ in range(5):
        s.advance(s.due_s + 0.001)
        starts.append(s.due_s)
    gaps = [b - a for a, b in itertools.pairwise(starts)]
    assert all(g == pytest.approx(0.005) for g in gaps)


def test_restart_rephases() -> None:
    s = Schedule(0.01, t0_s=0.0)
    s.advance(0.001)
    s.restart(42.0)
    assert s.k == 0 and s.due_s == 42.0


def test_bad_period_refused() -> None:
    with pytest.raises(ValueError, match="period"):
        Schedule(0.0, t0_s=0.0)


def test_sleep_until_is_cut_short_by_wake() -> None:
    wake = threading.Event()
    threading.Timer(0.05, wake.set).start()
    t0 = time.monotonic()
    assert sleep_until(t0 + 10.0, wake) is True
    assert time.monotonic() - t0 < 5.0


def test_sleep_until_past_deadline_returns_at_once() -> None:
    assert sleep_until(time.monotonic() - 1.0, threading.Event()) is False
