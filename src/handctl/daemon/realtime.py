"""Real-time scheduling for the threads whose lateness is the hand's lateness.

The control loop and the bus owner threads sleep most of each period and must
run the moment their deadline or their reply arrives. Under the default
scheduler (CFS) they share the cores with everything else on the machine: with
the simulator and a test run on a 2-core machine, a ruth loop at 200 Hz missed
7.5-25 % of its deadlines (load 1.9-3.5); with these two threads under
``SCHED_FIFO`` (and the simulator's threads under it too, standing in for the
devices' own microcontrollers) 0.3-2.5 % in the same runs (``tools/bench_hands.py
--rt-priority``, docs/daemon.md). Robot stacks do the same (ros2_control's
controller manager asks for ``SCHED_FIFO`` 50 and warns when it cannot).

Only the calling thread is changed (Linux schedules threads, and
``sched_setscheduler(0, ...)`` means "this thread"). The other threads (API,
telemetry, the slow-work worker) stay at normal priority: they must not
delay the loop. Without the privilege (``CAP_SYS_NICE`` or an ``RLIMIT_RTPRIO``
≥ the priority, e.g. systemd's ``LimitRTPRIO=``) the thread keeps the normal
policy and the reason is reported: the hand still works, only later.
"""

from __future__ import annotations

import os

#: the priority the daemon asks for unless told otherwise (ros2_control's default)
DEFAULT_PRIORITY = 50


def check_priority(priority: int) -> int:
    """``priority`` if it is a valid ``SCHED_FIFO`` priority or 0 (off); ValueError else."""
    if not 0 <= priority <= 99:
        raise ValueError(f"real-time priority {priority} must be 0 (off) or 1-99")
    return priority


def make_this_thread_realtime(priority: int) -> str:
    """Put the calling thread under ``SCHED_FIFO`` at ``priority`` (0: the normal
    scheduler — also for a thread that inherited SCHED_FIFO from the thread that
    started it, as the slow-work thread the loop starts does; lowering needs no
    privilege).

    Returns what the thread runs under, for status and logs: ``"fifo 50"``,
    ``"normal"`` (asked for 0) or ``"normal (why it could not)"``.
    """
    check_priority(priority)
    if not hasattr(os, "sched_setscheduler"):  # not Linux
        return "normal" if priority == 0 else "normal (no SCHED_FIFO on this platform)"
    if priority == 0:
        if os.sched_getscheduler(0) != os.SCHED_OTHER:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        return "normal"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return (f"normal (SCHED_FIFO {priority} refused: {exc.strerror}; give the process "
                "CAP_SYS_NICE or LimitRTPRIO, docs/daemon.md)")
    return f"fifo {priority}"
