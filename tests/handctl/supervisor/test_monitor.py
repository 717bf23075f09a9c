"""Fault assessment: each condition and the level it reaches."""

from __future__ import annotations

import numpy as np
import pytest

from handctl.actuator import Fault
from handctl.supervisor.monitor import Monitor
from handctl.supervisor.offline import offline_hand
from handctl.supervisor.params import FaultParams


@pytest.fixture
def rig(feed_class):
    hand = offline_hand("ruth")
    return Monitor(hand.joints, FaultParams()), feed_class(hand)


@pytest.mark.parametrize(("fault", "level"), [
    (Fault("tendon", "timeout", "no answer"), "warn"),
    (Fault("tendon", "stale", "same data"), "warn"),
    (Fault("tendon", "corrupt", "CRC"), "warn"),
    (Fault("tendon", "status", "input voltage"), "warn"),
    (Fault(None, "transport", "port gone"), "hold"),
    (Fault("tendon", "limit", "refused"), "hold"),
    (Fault("tendon", "hardware", "overload", recoverable=True), "safe"),
    (Fault("tendon", "hardware", "electrical shock", recoverable=False), "stop"),
])
def test_fault_kinds(rig, fault, level):
    mon, feed = rig
    feed.faults = [fault]
    a = mon.assess(feed.observation())
    assert a.level == level and any(fault.message in r for r in a.reasons)
    assert a.recoverable == (("tendon",) if level == "safe" else ())


def test_clean_observation_is_ok_and_cheap(rig):
    mon, feed = rig
    a = mon.assess(feed.observation())
    assert a.level == "ok" and a.reasons == () and a.values == {}


@pytest.mark.parametrize(("age", "level"), [(0.019, "warn"), (0.021, "warn"), (0.05, "hold"),
                                            (0.25, "safe"), (2.0, "stop")])
def test_data_age_stages(rig, age, level):
    mon, feed = rig
    feed.frozen = {"palm_right"}
    feed.stamp[feed.i("palm_right")] = feed.t_s - age
    a = mon.assess(feed.observation())
    assert a.level == level
    assert a.values["max_age_s"] == pytest.approx(age)


def test_no_feedback_joint_ages_from_the_last_good_read(feed_class):
    hand = offline_hand("heidari", object())
    mon, feed = Monitor(hand.joints, FaultParams()), feed_class(hand)
    assert mon.assess(feed.observation()).level == "ok"     # NaN stamps are no fault here
    feed.faults = [Fault("thumb", "timeout", "no reply")]
    levels = []
    for _ in range(60):
        feed.t_s += 0.005
        levels.append(mon.assess(feed.observation()).level)
    assert levels[0] == "warn" and "hold" in levels and levels[-1] == "safe"
    feed.faults = []
    feed.t_s += 0.005
    assert mon.assess(feed.observation()).level == "ok"
    ages = mon.ages_s(feed.observation())
    assert np.all(ages == 0.0)


def test_a_failed_read_ages_from_the_last_measurement(rig):
    """A read that timed out carries NaN stamps; the data is then as old as the last
    measurement, so one lost reply is a warning (it once read as 'never read': stop)."""
    mon, feed = rig
    assert mon.assess(feed.observation()).level == "ok"
    feed.t_s += 0.005
    feed.stamp[:] = np.nan
    feed.frozen = set(feed.names)
    feed.faults = [Fault("tendon", "timeout", "no reply")]
    a = mon.assess(feed.observation())
    assert a.level == "warn"
    assert a.values["max_age_s"] == pytest.approx(0.005)
    levels = []
    for _ in range(450):     # the data keeps ageing while nothing answers
        feed.t_s += 0.005
        levels.append(mon.assess(feed.observation()).level)
    assert levels[-1] == "stop" and "hold" in levels and "safe" in levels


def test_never_measured_joints_age_from_the_first_observation(rig):
    mon, feed = rig
    feed.stamp[:] = np.nan
    feed.frozen = set(feed.names)
    first = mon.assess(feed.observation())
    assert first.level == "warn"     # not fresh, but not yet old
    feed.t_s += 3.0
    later = mon.assess(feed.observation())
    assert later.level == "stop" and any("never read in 3.000 s" in r for r in later.reasons)
