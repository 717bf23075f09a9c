"""Fault assessment of one observation: the staged degradation level and why.

The monitor turns what the daemon observed into one level of
:data:`~handctl.supervisor.api.Severity` with the reasons and values that
caused it. Conditions and the level each reaches (thresholds in
:class:`~handctl.supervisor.params.FaultParams`):

=====================================  ============================================
condition                              level
=====================================  ============================================
a feedback joint not ``fresh``         warn
data age ≥ stale_warn/hold/safe/stop   warn / hold / safe / stop
fault ``timeout``/``stale``/``corrupt``/``status``   warn (a single bad read)
fault ``transport`` (a bus is gone)    hold at once; its joints' ages escalate it
fault ``limit``                        hold
fault ``hardware``, recoverable        safe (the joint is listed for recovery)
fault ``hardware``, not recoverable    stop
lateness ≥ late_warn/hold/safe         warn / hold / safe
skipped ≥ skipped_warn/hold            warn / hold
=====================================  ============================================

Ages: for a joint with feedback, ``obs.t_s − stamp_s`` of its newest
measurement: a read that failed (NaN stamp: a timeout, a corrupt reply) leaves
the joint's data as old as the last one that arrived, so one lost reply is a
warning and only a run of them escalates. A joint never measured counts from
the first observation (a hand that never answers reaches ``stale_stop_s``
like one that stopped answering). A joint without feedback (a hobby servo) has
no stamp of its own, so its age is the time since the last read that did not
report a transport or timeout fault for it. The only memory: the newest stamp
per joint and that last good read per joint without feedback.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from handctl.actuator import FloatArray, Joint
from handctl.supervisor.api import SEVERITY_ORDER, Observation, Severity
from handctl.supervisor.params import FaultParams

_FAULT_LEVEL: dict[str, Severity] = {"timeout": "warn", "stale": "warn", "corrupt": "warn",
                                     "status": "warn", "transport": "hold", "limit": "hold"}


@dataclass(frozen=True)
class Assessment:
    """The monitor's verdict on one observation."""

    level: Severity
    reasons: tuple[str, ...] = ()
    #: joints with a recoverable hardware fault (candidates for ``recover``)
    recoverable: tuple[str, ...] = ()
    #: the measured values behind the verdict (for events and telemetry)
    values: dict[str, Any] = field(default_factory=dict)


class Monitor:
    """Assesses observations of one hand (joint order of the hand)."""

    def __init__(self, joints: Sequence[Joint], params: FaultParams) -> None:
        self.params = params
        self.names = tuple(j.name for j in joints)
        self._index = {name: i for i, name in enumerate(self.names)}
        self.feedback = np.array([j.feedback for j in joints], dtype=bool)
        self._alive = np.full(len(self.names), np.nan)
        #: newest finite stamp per joint (NaN: never measured), s
        self._newest = np.full(len(self.names), np.nan)
        #: time of the first observation (ages of never-measured joints count from it), s
        self._first_t: float | None = None

    def ages_s(self, obs: Observation) -> FloatArray:
        """Age of each joint's data at ``obs.t_s`` (inf where never measured)."""
        t = obs.t_s
        if self._first_t is None:
            self._first_t = t
        stamp = np.asarray(obs.state.sample.stamp_s, dtype=float)
        self._newest = np.where(np.isnan(stamp), self._newest,
                                np.fmax(stamp, self._newest))
        age = np.where(np.isnan(self._newest), t - self._first_t, t - self._newest)
        if not self.feedback.all():
            reached = ~self.feedback
            for fault in obs.state.faults:
                if fault.kind in ("transport", "timeout"):
                    if fault.joint is None:
                        reached[:] = False
                    elif fault.joint in self._index:
                        reached[self._index[fault.joint]] = False
            self._alive = np.where(np.isnan(self._alive), t, self._alive)
            self._alive = np.where(reached, t, self._alive)
            age = np.where(self.feedback, age, t - self._alive)
        return np.asarray(age, dtype=float)

    def assess(self, obs: Observation) -> Assessment:
        """Level, reasons and values for one observation (see the module docstring)."""
        p = self.params
        age = self.ages_s(obs)
        worst_age = float(np.max(age)) if age.size else 0.0
        level_rank = 0
        stale = ~np.asarray(obs.fresh, dtype=bool) & self.feedback
        if stale.any() or worst_age >= p.stale_warn_s:
            level_rank = 1
        for limit, rank in ((p.stale_hold_s, 2), (p.stale_safe_s, 3), (p.stale_stop_s, 4)):
            if worst_age >= limit:
                level_rank = rank
        late = obs.lateness_s
        for limit, rank in ((p.late_warn_s, 1), (p.late_hold_s, 2), (p.late_safe_s, 3)):
            if late >= limit:
                level_rank = max(level_rank, rank)
        if obs.skipped >= p.skipped_hold:
            level_rank = max(level_rank, 2)
        elif obs.skipped >= p.skipped_warn:
            level_rank = max(level_rank, 1)
        recoverable: list[str] = []
        for fault in obs.state.faults:
            if fault.kind == "hardware":
                if fault.recoverable and fault.joint is not None:
                    rank = 3
                    if fault.joint not in recoverable:
                        recoverable.append(fault.joint)
                else:
                    rank = 4
            else:
                rank = SEVERITY_ORDER[_FAULT_LEVEL.get(fault.kind, "warn")]
            level_rank = max(level_rank, rank)
        if level_rank == 0:
            return _OK
        level: Severity = ("ok", "warn", "hold", "safe", "stop")[level_rank]
        return Assessment(level, self._reasons(obs, age, stale), tuple(recoverable),
                          {"level": level, "max_age_s": _finite(worst_age),
                           "lateness_s": late, "skipped": obs.skipped,
                           "faults": [f"{f.joint or '*'}: {f.kind}: {f.message}"
                                      for f in obs.state.faults]})

    def _reasons(self, obs: Observation, age: FloatArray, stale: np.ndarray) -> tuple[str, ...]:
        p = self.params
        out: list[str] = []
        for i, name in enumerate(self.names):
            a = float(age[i])
            if a >= p.stale_warn_s:
                when = (f"never read in {a:.3f} s" if np.isnan(self._newest[i])
                        else f"data {a:.3f} s old")
                out.append(f"{name}: {when}")
            elif stale[i]:
                out.append(f"{name}: not fresh")
        if obs.lateness_s >= p.late_warn_s:
            out.append(f"loop {obs.lateness_s * 1e3:.1f} ms late")
        if obs.skipped >= p.skipped_warn:
            out.append(f"loop skipped {obs.skipped} cycles")
        for f in obs.state.faults:
            extra = "" if f.kind != "hardware" else (
                " (recoverable)" if f.recoverable else " (not recoverable)")
            out.append(f"{f.joint or 'bus'}: {f.kind}: {f.message}{extra}")
        return tuple(out)


def _finite(value: float) -> float | None:
    return value if np.isfinite(value) else None


_OK = Assessment("ok")
