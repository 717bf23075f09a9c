"""Fixtures of the supervisor tests: observation streams built from Sample/HandState.

The supervisor is pure: its input is an :class:`Observation`. :class:`Feed`
builds them from joint values the test sets (positions, efforts, stamps,
faults, freshness, loop lateness), one per step, on the hand's time axis.
The ``*_plant`` helpers are the smallest rule that turns a decision into the
next readings (an ideal servo that reaches its goal, stopped by a rigid
object where the test puts one), so a test can walk a whole sequence; they
are test fixtures of the supervisor's input, not device models.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from handctl.actuator import Fault, Sample
from handctl.hands.base import Hand, HandState
from handctl.supervisor.api import Decision, Observation


class Feed:
    """One hand's observation stream (see the module docstring)."""

    def __init__(self, hand: Hand, dt_s: float = 0.005) -> None:
        self.hand = hand
        self.names = hand.joint_names
        n = len(self.names)
        self.position = np.zeros(n)
        self.velocity = np.zeros(n)
        self.effort = np.zeros(n)
        self.dt_s = dt_s
        self.t_s = 10.0
        self.faults: list[Fault] = []
        self.frozen: set[str] = set()         # joints whose data stopped arriving
        self.stamp = np.full(n, self.t_s)
        self.not_fresh: set[str] = set()
        self.lateness_s = 0.0
        self.skipped = 0
        self.last: Decision | None = None
        self.decisions: list[Decision] = []

    def i(self, joint: str) -> int:
        return self.names.index(joint)

    def set(self, **values: float) -> None:
        """``tendon=1.0`` sets a position, ``tendon_effort=0.5`` an effort."""
        for key, v in values.items():
            if key.endswith("_effort"):
                self.effort[self.i(key[:-7])] = v
            else:
                self.position[self.i(key)] = v

    def observation(self) -> Observation:
        t = self.t_s
        fb = np.array([j.feedback for j in self.hand.joints])
        for k, name in enumerate(self.names):
            if name not in self.frozen:
                self.stamp[k] = t
        stamp = np.where(fb, self.stamp, np.nan)
        pos = np.where(fb, self.position, np.nan)
        s = Sample(t, self.names, pos, np.where(fb, self.velocity, np.nan),
                   np.where(fb, self.effort, np.nan), stamp, tuple(self.faults))
        fresh = np.array([fb[k] and name not in self.frozen and name not in self.not_fresh
                          for k, name in enumerate(self.names)])
        return Observation(t, HandState(t, s, bool(fb.any())), fresh, self.lateness_s,
                           self.skipped)

    def step(self, sup: Any, plant: Callable[[Decision], None] | None = None) -> Decision:
        d: Decision = sup.step(self.observation())
        self.last = d
        self.decisions.append(d)
        self.t_s += self.dt_s
        if plant is not None:
            plant(d)
        return d

    def late_step(self, sup: Any, plant: Callable[[Decision], None] | None = None,
                  lateness_s: float = 0.06) -> Decision:
        """One cycle that starts ``lateness_s`` late (past ``late_hold_s``: the monitor's
        transient hold), the next ones on time again."""
        self.lateness_s = lateness_s
        try:
            return self.step(sup, plant)
        finally:
            self.lateness_s = 0.0

    def run(self, sup: Any, steps: int, plant: Callable[[Decision], None] | None = None,
            until: Callable[[], bool] | None = None) -> Decision:
        """Step ``steps`` times (or until ``until()``); returns the last decision."""
        d = self.last
        for _ in range(steps):
            d = self.step(sup, plant)
            if until is not None and until():
                break
        assert d is not None
        return d

    def events(self, kind: str | None = None) -> list[Any]:
        """Every event of every decision so far (of one kind)."""
        return [e for d in self.decisions for e in d.events if kind is None or e.kind == kind]


def follow(feed: Feed, d: Decision, *, blocked: dict[str, float] | None = None,
           stall_effort: dict[str, float] | None = None, free_effort: float = 0.0,
           closing_sign: float = 1.0) -> None:
    """Ideal servos: each joint reaches its position goal, unless a rigid object blocks it.

    ``blocked[j]`` = the position where joint j meets the object (in the closing
    direction); there it stops and its effort becomes the goal's effort limit
    (current-based position mode stalls at the Goal Current). Effort-only
    setpoints are tracked exactly.
    """
    blocked = blocked or {}
    for name, sp in d.setpoints.items():
        k = feed.i(name)
        if sp.position is None:
            if sp.effort is not None:
                feed.effort[k] = sp.effort
            continue
        goal = sp.position
        stop = blocked.get(name)
        if stop is not None and (goal - stop) * closing_sign > 0:
            feed.position[k] = stop
            feed.effort[k] = sp.effort if sp.effort is not None else (
                stall_effort or {}).get(name, 1.0)
        else:
            feed.position[k] = goal
            feed.effort[k] = free_effort


def within_limits(hand: Hand, d: Decision) -> list[str]:
    """Independent limit check of a decision's setpoints (empty: all inside)."""
    bad = []
    for name, sp in d.setpoints.items():
        j = hand.joint(name)
        if sp.position is not None and not (math.isfinite(sp.position)
                                            and j.lower <= sp.position <= j.upper):
            bad.append(f"{name} position {sp.position}")
        if sp.effort is not None and not (j.effort_limit is not None
                                          and math.isfinite(sp.effort)
                                          and abs(sp.effort) <= j.effort_limit):
            bad.append(f"{name} effort {sp.effort}")
        if sp.velocity is not None and not (j.velocity_limit is not None
                                            and abs(sp.velocity) <= j.velocity_limit):
            bad.append(f"{name} velocity {sp.velocity}")
    return bad


@pytest.fixture(scope="session")
def feed_class() -> type[Feed]:
    return Feed


@pytest.fixture(scope="session")
def follow_fn() -> Callable[..., None]:
    return follow


@pytest.fixture(scope="session")
def limits_fn() -> Callable[[Hand, Decision], list[str]]:
    return within_limits
