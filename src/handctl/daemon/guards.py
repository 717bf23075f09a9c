"""The loop's judgements of itself: when a new supervisor may start, the stale-feedback
backstop, and the health that gates the systemd watchdog (:mod:`handctl.daemon.loop`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from handctl.daemon.lifecycle import State
from handctl.hands.base import HandState

if TYPE_CHECKING:
    from handctl.daemon.loop import ControlLoop


def stale_backstop(loop: ControlLoop, now_s: float, hs: HandState, fresh: np.ndarray,
                   since: np.ndarray | None) -> np.ndarray | None:
    """Fault when a feedback joint has been stale for ``stale_fault_s`` while active.

    ``since`` holds, per joint, when its present stale stretch began (NaN: fresh);
    returns the updated array (None after a fault: the count starts again). Joints on
    a bus being recovered are exempt: the supervisor asked for that silence.
    """
    plant = loop.plant
    assert plant is not None
    n = len(hs.joints)
    if since is None or len(since) != n:
        since = np.full(n, np.nan)
    recovering = loop.ops.recovering_buses()
    stale = plant.feedback & ~fresh
    if recovering:
        exempt = np.array([plant.hand.bus_of(j) in recovering for j in hs.joints], dtype=bool)
        stale &= ~exempt
    since[~stale] = np.nan
    since[stale & np.isnan(since)] = now_s
    too_long = stale & (now_s - since >= loop.settings.stale_fault_s)
    if too_long.any():
        names = [hs.joints[i] for i in np.flatnonzero(too_long)]
        loop.ops.fault(f"feedback stale for {loop.settings.stale_fault_s:.2f} s: "
                       + ", ".join(names))
        return None
    return since


def healthy(loop: ControlLoop, now_s: float, fresh: np.ndarray) -> tuple[bool, str]:
    """Whether the systemd watchdog may be fed, and why not.

    The loop keeps up (at least ``healthy_run_fraction`` of the recent slots ran: a
    loop that only overruns has stalled; one that misses some deadlines on a busy
    machine has not, and a restart would not make it faster); every bus thread
    answers (a bus that reports an error answers; a driver hung in a read does not);
    and when active, this cycle's feedback is fresh.
    """
    s = loop.settings
    ran = loop.stats.recent_run_fraction()
    if ran < s.healthy_run_fraction:
        return False, f"only {ran:.0%} of the recent cycles ran (the rest were skipped)"
    plant = loop.plant
    if plant is not None:
        recovering = loop.ops.recovering_buses()
        for bus, owner in plant.owners.items():
            stuck = owner.stuck_s(now_s)
            if bus not in recovering and stuck > s.stuck_fault_s:
                return False, f"bus {bus} stuck in {owner.current} for {stuck:.1f} s"
        if loop.lifecycle.state is State.ACTIVE and (plant.feedback & ~fresh).any():
            return False, "active with stale feedback"
    return True, "ok"


def ready_to_start(loop: ControlLoop, since_activation_s: float, hs: HandState,
                   fresh: np.ndarray) -> bool:
    """Bumpless start: a new supervisor's first observation is a fresh one. Until every
    joint with feedback has been read since activation it is not stepped (and nothing is
    written); no fresh feedback within ``settle_s`` is a fault."""
    plant = loop.plant
    assert plant is not None
    feedback = plant.feedback
    if not (feedback & ~fresh).any():
        return True
    if since_activation_s > loop.settings.settle_s:
        loop.ops.fault(f"no fresh feedback within {loop.settings.settle_s:.1f} s of "
                       "activation: " + ", ".join(
                           n for n, ok, fb in zip(hs.joints, fresh, feedback, strict=True)
                           if fb and not ok))
    return False
