"""The 3-RRS rotation cycle's finger tracking (handctl.supervisor.srrs_track)."""

from __future__ import annotations

import numpy as np

from handctl.supervisor.srrs_chart import SrrsParams
from handctl.supervisor.srrs_track import CycleTracker

AMPS_PER_RAD = 11.0


def test_the_start_is_bumpless_and_the_integral_closes_a_lag_within_the_current():
    p = SrrsParams()
    t = CycleTracker()
    theta = np.array([0.03, 0.02, -0.01])
    t.start(10.0, theta, np.full(3, 0.4), AMPS_PER_RAD)
    # no increment, fingers where they were: the goals ask for the present torque
    g0 = t.goals(10.005, np.zeros(3), theta, AMPS_PER_RAD, p)
    np.testing.assert_allclose(g0 - theta, 0.4 / AMPS_PER_RAD)
    # a finger that lags its planned angle gets an ever larger goal, never more than
    # rotate_current_a can use
    lagging = theta.copy()
    inc = np.array([0.02, 0.0, 0.0])
    previous = g0
    for k in range(2, 400):
        g = t.goals(10.0 + 0.005 * k, inc, lagging, AMPS_PER_RAD, p)
        assert g[0] >= previous[0] - 1e-12
        previous = g
    assert abs(t.bias[0]) <= p.rotate_current_a / AMPS_PER_RAD + 1e-12
    assert t.bias[0] > 0.0 and np.all(t.bias[1:] == 0.0)
    np.testing.assert_allclose(t.error, [0.02, 0.0, 0.0])


def test_a_late_cycle_does_not_wind_the_integral_up_and_a_missed_finger_is_not_tracked():
    p = SrrsParams()
    t = CycleTracker()
    t.start(0.0, np.zeros(3), np.zeros(3), AMPS_PER_RAD)
    t.goals(5.0, np.array([0.01, 0.01, 0.01]), np.array([0.0, np.nan, 0.0]), AMPS_PER_RAD, p)
    # 5 s late counts as at most 50 ms; the finger without a reading adds nothing
    np.testing.assert_allclose(t.bias, [p.rotate_track_gain_per_s * 0.01 * 0.05, 0.0,
                                        p.rotate_track_gain_per_s * 0.01 * 0.05])
