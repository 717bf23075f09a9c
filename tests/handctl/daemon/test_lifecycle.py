"""Lifecycle table: allowed transitions, refusals naming what is allowed, history."""

from __future__ import annotations

import pytest

from handctl.daemon.lifecycle import TRANSITIONS, Lifecycle, LifecycleError, State


def test_the_normal_path_and_recovery_without_restart() -> None:
    lc = Lifecycle()
    assert lc.state is State.UNCONFIGURED
    path = [("configure", State.INACTIVE), ("activate", State.ACTIVE),
            ("fault", State.FAULT), ("recover", State.INACTIVE), ("activate", State.ACTIVE),
            ("deactivate", State.INACTIVE), ("shutdown", State.FINALIZED)]
    for event, target in path:
        tr = lc.fire(event, f"because {event}")
        assert tr.target is target and lc.state is target
        assert lc.reason == f"because {event}"
    assert [t.event for t in lc.history] == [e for e, _ in path]


def test_motion_states_cannot_be_skipped() -> None:
    lc = Lifecycle()
    with pytest.raises(LifecycleError, match="cannot activate while unconfigured; allowed: "
                                             "configure, fault, shutdown"):
        lc.fire("activate", "too early")
    assert lc.state is State.UNCONFIGURED
    lc.fire("configure", "ok")
    with pytest.raises(LifecycleError, match="cannot recover while inactive"):
        lc.fire("recover", "nothing to recover")


def test_fault_reachable_from_every_live_state_and_finalized_is_final() -> None:
    for state in (State.UNCONFIGURED, State.INACTIVE, State.ACTIVE, State.FAULT):
        assert TRANSITIONS[(state, "fault")] is State.FAULT
        assert TRANSITIONS[(state, "shutdown")] is State.FINALIZED
    assert not [e for (s, e) in TRANSITIONS if s is State.FINALIZED]
    # active cannot go straight back to inactive through recover, nor fault to active
    assert (State.FAULT, "activate") not in TRANSITIONS


def test_history_is_bounded() -> None:
    lc = Lifecycle(history=4)
    lc.fire("configure", "c")
    for _ in range(10):
        lc.fire("activate", "a")
        lc.fire("deactivate", "d")
    assert len(lc.history) == 4
    assert lc.as_dict()["state"] == "inactive"
