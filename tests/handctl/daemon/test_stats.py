"""Loop statistics: Welford against numpy, histogram quantiles, cycle bookkeeping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from handctl.daemon.stats import Histogram, LoopStats, RunningStats


def test_running_stats_match_numpy() -> None:
    rng = np.random.default_rng(3)
    xs = rng.lognormal(-7.0, 0.8, size=5000)  # execution times of a few hundred µs
    rs = RunningStats()
    for x in xs:
        rs.add(float(x))
    assert rs.count == len(xs)
    assert rs.mean == pytest.approx(xs.mean(), rel=1e-12)
    assert rs.stdev == pytest.approx(xs.std(ddof=1), rel=1e-9)
    assert rs.min == xs.min() and rs.max == xs.max()


def test_running_stats_stable_for_large_offsets() -> None:
    # periods around 5 ms measured for a day: a naive sum of squares loses all digits
    rs = RunningStats()
    base = 1e6
    for i in range(10000):
        rs.add(base + (0.001 if i % 2 else -0.001))
    assert rs.stdev == pytest.approx(0.001, rel=1e-3)


def test_empty_stats_are_none() -> None:
    assert RunningStats().as_dict() == {"n": 0, "mean": None, "min": None, "max": None,
                                        "stdev": None}
    assert Histogram().quantile(0.99) is None


def test_histogram_quantile_never_understates_and_is_within_a_bin() -> None:
    rng = np.random.default_rng(7)
    xs = rng.exponential(2e-4, size=20000)
    h = Histogram(bins_per_decade=20)
    for x in xs:
        h.add(float(x))
    width = 10 ** (1 / 20)
    for q in (0.5, 0.9, 0.99, 0.999):
        exact = float(np.quantile(xs, q))
        got = h.quantile(q)
        assert got is not None
        assert exact <= got <= exact * width * 1.0001, q


def test_histogram_overflow_and_underflow() -> None:
    h = Histogram(low=1e-5, high=1.0)
    h.add(0.0)
    h.add(5.0)
    assert h.quantile(0.25) == pytest.approx(1e-5)
    assert h.quantile(1.0) == math.inf


def test_loop_stats_count_misses_skips_and_periods() -> None:
    st = LoopStats(period_s=0.005)
    t = 100.0
    # three cycles on time, one that overran and skipped two slots
    for k, (late, work, missed, skipped) in enumerate(
            [(0.0001, 0.001, False, 0), (0.0002, 0.001, False, 0),
             (0.0001, 0.012, True, 2), (0.0003, 0.001, False, 0)]):
        due = t + k * 0.005
        start = due + late
        st.record_cycle(due, start, start + work, {"read": (start, start + work / 2)},
                        missed, skipped)
    d = st.as_dict()
    assert d["cycles"] == 4 and d["misses"] == 1 and d["skipped"] == 2
    assert d["miss_fraction"] == 0.25
    assert d["lateness_s"]["worst"] == pytest.approx(0.0003)
    assert d["cycle"]["execution_s"]["max"] == pytest.approx(0.012)
    assert d["cycle"]["period_s"]["n"] == 3
    assert d["stages"]["read"]["execution_s"]["n"] == 4
    assert d["stages"]["write"]["execution_s"]["n"] == 0
    assert st.recent_miss_fraction() == 0.25
    assert st.recent_run_fraction() == 4 / 6  # 4 cycles ran over 6 slots


def test_pause_is_not_a_period() -> None:
    st = LoopStats(period_s=0.01)
    st.record_cycle(0.0, 0.0, 0.001, {}, False, 0)
    st.pause()
    st.record_cycle(5.0, 5.0, 5.001, {}, False, 0)  # 5 s later, after a lifecycle operation
    assert st.as_dict()["cycle"]["period_s"]["n"] == 0
    assert st.as_dict()["pauses"] == 1
