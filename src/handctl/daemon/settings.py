"""How the control loop runs (:class:`LoopSettings`) and the two sinks it reports to
(telemetry and the systemd watchdog), as protocols so the loop needs neither."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

from handctl.daemon.realtime import check_priority


@dataclass(frozen=True)
class LoopSettings:
    """How the loop runs. Times in seconds; ``rate_hz`` is the profile's loop rate."""

    rate_hz: float
    #: feedback older than this many periods is stale ...
    stale_cycles: float = 3.0
    #: ... unless the profile gives the age itself (``max_feedback_age_s``)
    max_feedback_age_s: float | None = None
    #: reads must be back this fraction of a period after the cycle starts
    read_budget: float = 0.6
    #: extra wait for a read past its deadline before calling the bus late
    read_grace_s: float = 0.0005
    #: active: feedback of a joint stale this long -> fault (the supervisor's own
    #: staged degradation acts first; this is the daemon's backstop)
    stale_fault_s: float = 0.5
    #: a bus job (other than a recovery) running this long -> fault
    stuck_fault_s: float = 1.0
    #: device-side deadman armed at activation (Dynamixel Bus Watchdog, ...)
    device_watchdog_s: float = 0.25
    #: a bus just opened has this long to pass ``verify`` (first status frames)
    settle_s: float = 1.0
    #: enable / hold / safe stop / verify must finish within this
    action_timeout_s: float = 3.0
    #: how often the supervisor's full status() is refreshed for ``status``
    status_every_s: float = 0.1
    #: the systemd watchdog is fed only while at least this fraction of the recent
    #: slots ran (0.5: a loop at less than half its rate counts as stalled)
    healthy_run_fraction: float = 0.5
    #: ``SCHED_FIFO`` priority of the loop and bus owner threads, 0: the normal
    #: scheduler (``handctl.daemon.realtime``; the daemon asks for 50 by default)
    rt_priority: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"loop rate {self.rate_hz!r} Hz must be finite and > 0")
        check_priority(self.rt_priority)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def max_age_s(self) -> float:
        """Feedback older than this is stale."""
        if self.max_feedback_age_s is not None:
            return self.max_feedback_age_s
        return self.stale_cycles * self.period_s


class Recorder(Protocol):
    """Where the loop sends telemetry; :class:`~handctl.daemon.telemetry.Telemetry`
    implements it. ``put`` must never block."""

    def put(self, topic: str, payload: Any, t_s: float) -> None: ...


class WatchdogGate(Protocol):
    """Where the loop reports its health; :class:`~handctl.daemon.sdnotify.Notifier`
    implements it (feeding systemd only while healthy)."""

    def loop_tick(self, now_s: float, healthy: bool, why: str) -> None: ...


class Nowhere:
    """No telemetry, no systemd."""

    def put(self, topic: str, payload: Any, t_s: float) -> None:
        pass

    def loop_tick(self, now_s: float, healthy: bool, why: str) -> None:
        pass
