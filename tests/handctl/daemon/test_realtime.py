"""Real-time scheduling of one thread: what is reported is what the thread runs under."""

from __future__ import annotations

import os
import threading

import pytest

from handctl.daemon.realtime import check_priority, make_this_thread_realtime
from handctl.daemon.settings import LoopSettings


def _in_a_thread(priority: int) -> tuple[str, int]:
    out: list[tuple[str, int]] = []

    def body() -> None:
        said = make_this_thread_realtime(priority)
        out.append((said, os.sched_getscheduler(0)))

    t = threading.Thread(target=body)
    t.start()
    t.join(5.0)
    return out[0]


def test_zero_leaves_the_normal_scheduler() -> None:
    said, policy = _in_a_thread(0)
    assert said == "normal" and policy == os.SCHED_OTHER


def test_a_priority_is_either_granted_or_refused_with_the_reason() -> None:
    said, policy = _in_a_thread(10)
    if said == "fifo 10":
        assert policy == os.SCHED_FIFO
    else:  # no CAP_SYS_NICE / RLIMIT_RTPRIO here: the thread runs on, normally
        assert said.startswith("normal (SCHED_FIFO 10 refused") and policy == os.SCHED_OTHER
    # only that thread changed, not the caller
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_zero_takes_an_inherited_fifo_policy_back_to_normal() -> None:
    # the slow-work thread is started by the (real-time) loop thread and inherits its
    # policy; its initializer asks for 0, which must mean the normal scheduler
    out: list[tuple[str, str, int]] = []

    def child() -> None:
        said = make_this_thread_realtime(0)
        out.append(("child", said, os.sched_getscheduler(0)))

    def parent() -> None:
        said = make_this_thread_realtime(10)
        t = threading.Thread(target=child)
        t.start()
        t.join(5.0)
        out.append(("parent", said, os.sched_getscheduler(0)))

    p = threading.Thread(target=parent)
    p.start()
    p.join(5.0)
    (_, child_said, child_policy), (_, parent_said, _) = out
    if parent_said != "fifo 10":
        pytest.skip(f"no SCHED_FIFO here to inherit: {parent_said}")
    assert child_said == "normal" and child_policy == os.SCHED_OTHER


@pytest.mark.parametrize("bad", [-1, 100])
def test_out_of_range_priorities_are_refused_by_name(bad: int) -> None:
    with pytest.raises(ValueError, match=f"real-time priority {bad} must be 0"):
        check_priority(bad)
    with pytest.raises(ValueError, match="real-time priority"):
        LoopSettings(rate_hz=100.0, rt_priority=bad)
