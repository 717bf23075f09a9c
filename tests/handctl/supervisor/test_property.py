"""Property: whatever the observations and requests, no setpoint ever leaves the joint limits.

Hypothesis draws streams of observations — positions inside and far outside
the limits or not measured, any efforts, stale and missing data, every fault
kind, a late or skipping loop — interleaved with random API requests, and
feeds them to each hand's supervisor from a fresh start and from a held
grasp. Every decision is checked with an independent limit check; a step
must never raise (a supervisor bug would latch the safe state: that fails
too), and a refused request must be a RequestError.
"""

from __future__ import annotations

import contextlib
import copy
import math
from typing import Any

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from handctl.actuator import Fault
from handctl.hands.heidari import DEFAULT_PROFILE, load_profile
from handctl.hands.ruth_model import RuthModel
from handctl.hands.srrs_model import SrrsModel
from handctl.hands.tum_model import TumModel
from handctl.supervisor import build
from handctl.supervisor.api import SEVERITY_ORDER
from handctl.supervisor.offline import offline_hand
from handctl.supervisor.requests import RequestError

MODELS = {"ruth": RuthModel(), "srrs": SrrsModel(), "tum": TumModel(),
          "heidari": load_profile(DEFAULT_PROFILE).model}
FAULTS = [None, Fault(None, "transport", "bus gone"), Fault(None, "timeout", "late"),
          ("hardware", True), ("hardware", False), ("corrupt", True), ("limit", True)]
number = st.floats(-1e3, 1e3, allow_nan=False)
REQUESTS = {
    "ruth": [("grasp", st.fixed_dictionaries({})),
             ("grasp", st.fixed_dictionaries({"palm_deg": st.lists(number, min_size=2,
                                                                   max_size=2)})),
             ("move_to", st.fixed_dictionaries({"pose": st.tuples(
                 st.floats(0, 70), st.floats(0, 90), st.floats(-90, 90))}))],
    "srrs": [("grasp", st.fixed_dictionaries({"object_mass_kg": st.floats(0, 5)})),
             ("rotate", st.fixed_dictionaries({"axis": st.lists(st.floats(-1, 1),
                                                                min_size=3, max_size=3),
                                               "angle_deg": st.floats(-90, 90)}))],
    "heidari": [("grasp", st.fixed_dictionaries({"excursion_mm": st.floats(0, 50),
                                                 "speed_mm_s": st.floats(0.01, 200)}))],
    "tum": [("grasp", st.fixed_dictionaries({"object_mass_kg": st.floats(0, 5)})),
            ("move_to", st.fixed_dictionaries({"offset_mm": st.lists(
                st.floats(-5, 5), min_size=3, max_size=3)}))],
}
COMMON = [("release", st.just({})), ("stop", st.just({})), ("emergency_stop", st.just({}))]


def step_strategy(n: int, hand: str) -> st.SearchStrategy:
    reqs = REQUESTS[hand] + COMMON
    request = st.one_of(st.none(), st.sampled_from(range(len(reqs))).flatmap(
        lambda i: st.tuples(st.just(reqs[i][0]), reqs[i][1])))
    return st.fixed_dictionaries({
        "pos": st.lists(st.floats(-1.5, 2.5), min_size=n, max_size=n),
        "nan": st.lists(st.booleans(), min_size=n, max_size=n),
        "eff": st.lists(st.floats(-3.0, 3.0), min_size=n, max_size=n),
        "lag": st.sampled_from([0.0, 0.0, 0.0, 0.03, 0.1, 0.5, 3.0]),
        "fault": st.sampled_from(range(len(FAULTS))),
        "joint": st.sampled_from(range(n)),
        "late": st.sampled_from([0.0, 0.0, 0.01, 0.1, 1.0]),
        "skipped": st.sampled_from([0, 0, 1, 20]),
        "request": request,
        "repeat": st.integers(1, 8),
    })


_WARM: dict[str, object] = {}


def supervisor(hand: str, warm: bool, feed_class, follow_fn):
    """A fresh supervisor, or a copy of one that holds an object (built once per hand)."""
    sup = build(offline_hand(hand, MODELS[hand]))
    if not warm or hand == "heidari":
        return sup
    if hand not in _WARM:
        feed = feed_class(sup.hand)
        blocked = {"ruth": {"tendon": 2.0}, "srrs": dict.fromkeys(sup.hand.joint_names, 0.0)}
        if hand == "tum":
            feed.position[:] = 0.003
        feed.step(sup)
        sup.request("grasp", {})
        for _ in range(3000):
            d = feed.step(sup)
            if hand == "tum":   # stop every finger where its force would rise
                follow_fn(feed, d)
                if sup.state == "vertical_closing" and feed.t_s > 10.45:
                    feed.effort[:] = 5.0
            else:
                follow_fn(feed, d, blocked=blocked[hand])
            if sup.state == "holding":
                break
        assert sup.state == "holding", (hand, sup.status())
        _WARM[hand] = (sup, feed.t_s)
    held, t0 = _WARM[hand]
    # share what is immutable or a cache (the hand, the model, TUM's compiled force programs)
    memo = {id(held.hand): held.hand, id(held.model): held.model}  # type: ignore[attr-defined]
    solver = getattr(held, "solver", None)
    if solver is not None:
        memo[id(solver)] = solver
    return copy.deepcopy(held, memo), t0


@pytest.mark.parametrize("hand", ["ruth", "srrs", "heidari", "tum"])
@settings(max_examples=20, deadline=None, phases=[Phase.explicit, Phase.reuse,
                                                  Phase.generate, Phase.shrink],
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=st.data(), warm=st.booleans())
def test_no_setpoint_ever_leaves_the_limits(hand, data, warm, feed_class, follow_fn,
                                            limits_fn):
    made = supervisor(hand, warm, feed_class, follow_fn)
    sup, t0 = made if isinstance(made, tuple) else (made, 10.0)
    n = len(sup.hand.joints)
    stream = data.draw(st.lists(step_strategy(n, hand), min_size=1, max_size=10))
    _run_stream(sup, t0, stream, feed_class, limits_fn)


def _step(lag: float = 0.0, fault: int = 0, repeat: int = 1) -> dict[str, Any]:
    return {"pos": [0.0, 0.0, 0.0], "nan": [False] * 3, "eff": [0.0] * 3, "lag": lag,
            "fault": fault, "joint": 0, "late": 0.0, "skipped": 0, "request": None,
            "repeat": repeat}


def test_a_recovery_is_not_done_in_the_step_that_began_it(feed_class, follow_fn,
                                                          limits_fn) -> None:
    """The example hypothesis found (CI, 2026-12-22): stale data -> the safe state, then
    a recoverable hardware fault that clears. The supervisor went safe -> recovering ->
    active in one step, judging the recovery on data from before the reboot: its
    ``recover`` action had lost its joints and the hand resumed without the reboot."""
    made = supervisor("srrs", False, feed_class, follow_fn)
    sup, t0 = made if isinstance(made, tuple) else (made, 10.0)
    stream = [_step(lag=0.5, repeat=6), _step(), _step(repeat=2), _step(repeat=2),
              _step(repeat=3), _step(repeat=5), _step(repeat=7), _step(fault=3, repeat=8),
              _step(repeat=7)]
    decisions = _run_stream(sup, t0, stream, feed_class, limits_fn)
    recovers = [d for d in decisions if d.action == "recover"]
    assert recovers and all(d.recover == ("finger1",) for d in recovers), recovers


def _run_stream(sup: Any, t0: float, stream: list[dict[str, Any]], feed_class: Any,
                limits_fn: Any) -> list[Any]:
    """Feed ``stream`` to ``sup`` and check every decision; returns them."""
    hand_obj = sup.hand
    feed = feed_class(hand_obj)
    feed.t_s = t0
    joints = hand_obj.joints
    out = []
    for s in stream:
        for _ in range(s["repeat"]):
            for k, j in enumerate(joints):
                span = j.upper - j.lower
                feed.position[k] = math.nan if s["nan"][k] else j.lower + s["pos"][k] * span
                feed.effort[k] = s["eff"][k] * (j.effort_limit or 1.0)
            feed.frozen = {joints[s["joint"]].name} if s["lag"] else set()
            feed.stamp[s["joint"]] = feed.t_s - s["lag"]
            f = FAULTS[s["fault"]]
            feed.faults = [] if f is None else [f] if isinstance(f, Fault) else [
                Fault(joints[s["joint"]].name, f[0], "injected", f[1])]
            feed.lateness_s, feed.skipped = s["late"], s["skipped"]
            d = feed.step(sup)
            out.append(d)
            assert not limits_fn(hand_obj, d), (d.setpoints, sup.state)
            assert not sup._broken, sup._broken
            assert d.severity in SEVERITY_ORDER and d.action in (
                "none", "enable", "hold", "safe_stop", "recover")
            if d.action == "recover":
                assert d.recover and all(r in hand_obj.joint_names for r in d.recover)
        if s["request"] is not None:
            method, params = s["request"]
            with contextlib.suppress(RequestError):   # a refusal is fine; anything else not
                sup.request(method, dict(params))
    return out
