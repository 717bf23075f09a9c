"""The fixed-rate control loop: read -> estimate -> supervisor step -> write, on
absolute deadlines, in one thread that nothing else blocks.

Each cycle (:meth:`ControlLoop._cycle`):

1. **read** every live bus in parallel on its owner thread, each by the read
   deadline (a fraction of the period after the cycle's start); a bus that
   is late contributes NaN and a fault, it does not hold up the others;
2. **estimate**: merge the groups into one :class:`HandState` (the hand's own
   estimates included) and judge freshness per joint: a joint's feedback is
   fresh when younger than ``stale_cycles`` periods of the profile's rate;
3. **step** (``active`` only): hand the API requests that arrived since the
   last cycle to the slow-work thread, which validates and plans each through
   ``Supervisor.request`` in order (a later step applies it), and step the
   supervisor with an :class:`Observation` (state, freshness, lateness,
   skipped cycles);
4. **write** (``active`` only): the decision's action, then its setpoints:
   checked whole against the limits (``hand.check``), setpoints for a joint
   whose feedback is stale withheld (stale feedback means the safe command:
   nothing new is sent for it and the device's own watchdog covers a silent
   host), the rest sent per bus in parallel.

Then the snapshot is published, telemetry queued (never waited for), the
systemd watchdog fed if the loop is healthy, and the loop sleeps to the next
slot of its :class:`~handctl.daemon.schedule.Schedule` (skip, never burst).

Lifecycle operations (configure, activate, recover ...) and an emergency stop
run on this thread too, between cycles: they use the same owner threads, so
nothing ever touches a bus from a second thread. They take longer than a
period (enabling servos, rebooting one), so the schedule pauses for them and
re-phases after; the pause is counted (``pauses``), not reported as misses.
The operations themselves are in :mod:`handctl.daemon.operations`.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from handctl.actuator import Setpoint
from handctl.daemon import guards, stages
from handctl.daemon.board import Board, EventSink, Snapshot, event_dict
from handctl.daemon.lifecycle import Lifecycle, NotActiveError, State
from handctl.daemon.realtime import make_this_thread_realtime
from handctl.daemon.schedule import Schedule, sleep_until
from handctl.daemon.settings import LoopSettings, Nowhere, Recorder, WatchdogGate
from handctl.daemon.stats import LoopStats
from handctl.hands.base import Hand, HandState
from handctl.supervisor.api import Decision, Observation, Supervisor

if TYPE_CHECKING:
    from handctl.daemon.operations import Operations
    from handctl.daemon.plant import Plant

log = logging.getLogger(__name__)


@dataclass
class _Inbox:
    kind: str
    args: dict[str, Any]
    future: Future[Any]


class ControlLoop:
    """The loop thread and everything it owns (see the module docstring)."""

    def __init__(self, build_hand: Callable[[], Hand],
                 build_supervisor: Callable[[Hand], Supervisor], settings: LoopSettings, *,
                 board: Board | None = None, recorder: Recorder | None = None,
                 watchdog: WatchdogGate | None = None) -> None:
        from handctl.daemon.operations import Operations

        self.build_hand = build_hand
        self.build_supervisor = build_supervisor
        self.settings = settings
        self.board = board or Board()
        self.recorder: Recorder = recorder or Nowhere()
        self.watchdog: WatchdogGate = watchdog or Nowhere()
        self.lifecycle = Lifecycle()
        self.stats = LoopStats(settings.period_s)
        self.plant: Plant | None = None
        self.supervisor: Supervisor | None = None
        #: the supervisor's slow computations (grasp checks: solver calls of 1-14 ms;
        #: the requests' validation and planning) run here, off the loop thread, on the
        #: normal scheduler; one thread, so they run in order
        self.worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="slow-work",
                                         initializer=make_this_thread_realtime, initargs=(0,))
        self.device_watchdog: dict[str, float | None] = {}
        self.ops: Operations = Operations(self)
        self._inbox: queue.SimpleQueue[_Inbox] = queue.SimpleQueue()
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self._stale_since: np.ndarray | None = None
        self._last_decision = Decision()
        self._sup_status: dict[str, Any] = {}
        self._sup_status_t = -math.inf
        self._skipped_since_obs = 0
        self._first_after_pause = True
        #: the supervisor's ``enable`` ran in this cycle: re-phase after it (stages.write)
        self.rephase_after_cycle = False
        #: the supervisor has had its first (fresh) observation since activation
        self._started = False
        #: an ``activate`` waiting for the supervisor's first step: (future, result)
        self._activation: tuple[Future[Any], dict[str, Any]] | None = None
        self._activated_s = 0.0
        self.last_cycle_end_s: float | None = None
        self.health_why = "not started"
        #: what the loop thread runs under (``handctl.daemon.realtime``)
        self.scheduling = "not started"
        #: the last API requests (every transport appends), logged with a fault
        self.recent_requests: deque[dict[str, Any]] = deque(maxlen=16)
        #: record an event: ring, telemetry and log (see :class:`EventSink`)
        self.event = EventSink(self.board, self.recorder)
        #: cycles that raised (bugs); each put the hand in fault
        self.cycle_errors = 0
        #: cycles run since start (the schedule's slot numbers restart after a pause)
        self.cycles_run = 0

    # -- the outside world's handle ------------------------------------------------------
    def start(self) -> None:
        """Start the loop thread (it configures the hand first)."""
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()

    def submit(self, kind: str, **args: Any) -> Future[Any]:
        """Hand work to the loop thread: ``request`` (a supervisor method), a lifecycle
        event (``configure``, ``activate``, ``deactivate``, ``recover``, ``cleanup``),
        ``emergency_stop`` or ``shutdown``. The future gets the result or the error."""
        fut: Future[Any] = Future()
        self._inbox.put(_Inbox(kind, args, fut))
        if kind != "request":
            self._wake.set()  # do not wait for the next slot
        return fut

    def emergency_stop(self, reason: str) -> Future[Any]:
        """From any thread: every live bus's safe stop is queued *now* (behind only the
        transaction each bus is in, and no command can follow it), then the loop
        waits for them and takes the hand to ``fault``. The future gets the report."""
        t0 = time.monotonic()
        plant = self.plant
        jobs = plant.emergency_stop(reason) if plant is not None else None
        return self.submit("emergency_stop", reason=reason, jobs=jobs, t0=t0)

    def join(self, timeout_s: float | None = None) -> bool:
        """Wait for the loop thread to end (after ``shutdown``); True if it did."""
        if self._thread is None:
            return True
        self._thread.join(timeout_s)
        return not self._thread.is_alive()

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # -- the thread ----------------------------------------------------------------------
    def _run(self) -> None:
        self.scheduling = make_this_thread_realtime(self.settings.rt_priority)
        if self.scheduling.startswith("normal ("):
            log.warning("control loop: %s", self.scheduling)
        period = self.settings.period_s
        sched = Schedule(period, time.monotonic())
        requests: list[_Inbox] = []
        while True:
            self._wake.clear()
            paused = False
            while True:
                try:
                    item = self._inbox.get_nowait()
                except queue.Empty:
                    break
                if not item.future.set_running_or_notify_cancel():
                    continue  # the caller gave up waiting
                if item.kind == "request":
                    requests.append(item)
                else:
                    self.ops.run(item.kind, item.args, item.future)
                    paused = True
            state = self.lifecycle.state
            if state is State.FINALIZED:
                self.worker.shutdown(wait=False, cancel_futures=True)
                for r in requests:
                    r.future.set_exception(RuntimeError("daemon shut down"))
                if self._activation is not None:
                    self._settle_activation("the daemon shut down")
                return
            if paused:
                self._pause(sched, time.monotonic())
            if state is State.UNCONFIGURED or self.plant is None:
                # nothing to read: no hand (not configured, or a recover that could not
                # reopen it yet); requests and status are still answered
                self._refuse(requests, "no hand open" if self.plant is None
                             else "not configured")
                requests = []
                self._publish_idle()
                self._wake.wait(0.1)
                sched.restart(time.monotonic())
                continue
            try:
                requests = self._cycle(sched, requests)
            except Exception as exc:  # a bug: keep the hand safe and the daemon answering
                log.exception("control cycle raised")
                self.cycle_errors += 1
                self._refuse(requests, "the cycle failed")
                requests = []
                self.ops.fault(f"control cycle raised {type(exc).__name__}: {exc}")
                self.watchdog.loop_tick(time.monotonic(), False, "control cycle raised")
                sched.advance(time.monotonic())
            sleep_until(sched.due_s, self._wake)

    def _pause(self, sched: Schedule, now_s: float) -> None:
        """The schedule stops for device work longer than a period (a lifecycle operation,
        the supervisor's enable) and re-phases at ``now_s``: counted as a pause."""
        self.stats.pause()
        sched.restart(now_s)
        # the slots before the pause are no one's concern now, and the first read after
        # an operation (a mode change, a reboot) may take longer than usual
        self._skipped_since_obs = 0
        self._first_after_pause = True

    def _refuse(self, requests: list[_Inbox], why: str) -> None:
        for r in requests:
            r.future.set_exception(NotActiveError(self.lifecycle.state, why))

    # -- one cycle -------------------------------------------------------------------------
    def _cycle(self, sched: Schedule, requests: list[_Inbox]) -> list[_Inbox]:
        """One cycle; returns the requests it left for the next one."""
        s = self.settings
        plant = self.plant
        assert plant is not None
        due = sched.due_s
        t0 = time.monotonic()
        lateness = max(0.0, t0 - due)
        times: dict[str, tuple[float, float]] = {}

        budget = 1.0 if self._first_after_pause else s.read_budget
        self._first_after_pause = False
        samples, died = plant.read(t0 + budget * s.period_s, s.read_grace_s)
        t1 = time.monotonic()
        times["read"] = (t0, t1)
        hs = plant.hand.merge(samples)
        fresh = hs.sample.fresh(t1, s.max_age_s)
        age = hs.sample.age_s(t1)
        t2 = time.monotonic()
        times["estimate"] = (t1, t2)

        if died and self.lifecycle.state in (State.INACTIVE, State.ACTIVE):
            self.ops.fault("bus lost: " + "; ".join(died))
        elif died:
            for line in died:
                self.event("fault", f"bus lost: {line}")
        self.ops.poll_recoveries()
        if self.lifecycle.state is State.ACTIVE:
            self._stale_backstop(t1, hs, fresh)
        else:
            self._stale_since = None  # staleness counts only while active

        sent: dict[str, Setpoint] = {}
        leftover: list[_Inbox] = []
        decision = self._last_decision
        # An operation is waiting (an emergency stop, a shutdown): do not step or write
        # in this cycle, let it run as soon as the state is published.
        urgent = self._wake.is_set()
        if self.lifecycle.state is State.ACTIVE and not urgent and not self._started:
            self._started = guards.ready_to_start(self, t1 - self._activated_s, hs, fresh)
        if self.lifecycle.state is State.ACTIVE and not urgent and self._started:
            assert self.supervisor is not None
            first = self._activation is not None
            if first:
                leftover = requests  # after the supervisor's first step (it enables first)
            else:
                self._run_requests(requests)
            obs = Observation(t_s=t0, state=hs, fresh=fresh, lateness_s=lateness,
                              skipped=self._skipped_since_obs)
            self._skipped_since_obs = 0
            try:
                decision = self.supervisor.step(obs)
            except Exception as exc:
                log.exception("supervisor step raised")
                self.ops.fault(f"supervisor step raised {type(exc).__name__}: {exc}")
                decision = Decision(status="supervisor failed")
            t3 = time.monotonic()
            times["step"] = (t2, t3)
            for ev in decision.events:
                values = event_dict(ev)
                del values["kind"], values["message"], values["t_s"]
                self.event(ev.kind, ev.message, origin="supervisor", **values)
            if self.lifecycle.state is State.ACTIVE:
                sent = stages.write(self, decision, hs, fresh, due + s.period_s)
            times["write"] = (t3, time.monotonic())
            self._last_decision = decision
            if first and self.lifecycle.state is State.ACTIVE:
                self._settle_activation(None)
        elif urgent or self.lifecycle.state is State.ACTIVE:
            leftover = requests  # answered in a later cycle (after the operation, or once
            # the supervisor has started)
        else:
            self._refuse(requests, "requests move the hand only when active")

        if self._activation is not None and self.lifecycle.state is not State.ACTIVE:
            self._settle_activation(f"the hand went to {self.lifecycle.state.value} before "
                                    f"the supervisor's first step: {self.lifecycle.reason}")
        now = time.monotonic()
        if self.supervisor is not None and (decision.events or
                                            now - self._sup_status_t >= s.status_every_s):
            try:
                self._sup_status = self.supervisor.status()
            except Exception as exc:  # a status bug must not stop the loop
                self._sup_status = {"error": f"{type(exc).__name__}: {exc}"}
            self._sup_status_t = now
        self.cycles_run += 1
        snap = Snapshot(t_s=t1, cycle=self.cycles_run, slot=sched.k,
                        lifecycle=self.lifecycle.state.value,
                        state=hs, fresh=fresh, age_s=age, sent=sent, action=decision.action,
                        severity=decision.severity, status_line=decision.status,
                        supervisor=self._sup_status)
        self.board.publish(snap)
        end = time.monotonic()
        # after the supervisor's enable (stages.write) the schedule re-phases instead
        rephase, self.rephase_after_cycle = self.rephase_after_cycle, False
        missed, skipped = (False, 0) if rephase else sched.advance(end)
        self.stats.record_cycle(due, t0, end, times, missed, skipped)
        if rephase:
            self._pause(sched, end)
        if self.lifecycle.state is State.ACTIVE:  # what the supervisor is told it missed
            self._skipped_since_obs += skipped
        self.recorder.put("cycle", (snap, times, lateness, missed, skipped), t1)
        self.last_cycle_end_s = end
        healthy, why = self._healthy(end, hs, fresh)
        self.health_why = why
        self.watchdog.loop_tick(end, healthy, why)
        return leftover

    def supervisor_started(self, started: bool) -> None:
        """Activation resets this (the operations module calls it): the new supervisor
        waits for fresh feedback before its first step."""
        self._started = started
        self._activated_s = time.monotonic()

    def await_first_step(self, future: Future[Any], result: dict[str, Any]) -> None:
        """``activate`` answers once the new supervisor has taken its first step (a
        supervisor enables the hand there and refuses requests before it), or with the
        reason the hand stopped before that."""
        self._activation = (future, result)

    def _settle_activation(self, problem: str | None) -> None:
        assert self._activation is not None
        future, result = self._activation
        self._activation = None
        if problem is None:
            future.set_result(result)
        else:
            from handctl.daemon.operations import OperationError

            future.set_exception(OperationError("activate", [problem]))

    def _run_requests(self, requests: list[_Inbox]) -> None:
        """Validate the requests on the slow-work thread, in order.

        A request is validated against the profile and the present state and planned
        there (``Supervisor.request`` is safe to call from another thread: it queues
        an ``apply`` that the next ``step`` runs, and that ``apply`` checks the state
        again). Planning costs milliseconds (ruth's ``move_to`` checks the grasp along
        the path: two solver calls; srrs's ``rotate`` plans compliant goals: 3-5 ms,
        20 ms on a loaded machine): in the loop thread each request was a missed
        deadline. The one worker keeps the requests' order.
        """
        supervisor = self.supervisor
        assert supervisor is not None
        for r in requests:
            self.worker.submit(stages.validate, self, supervisor, r)

    def _stale_backstop(self, now_s: float, hs: HandState, fresh: np.ndarray) -> None:
        self._stale_since = guards.stale_backstop(self, now_s, hs, fresh, self._stale_since)

    def _healthy(self, now_s: float, hs: HandState, fresh: np.ndarray) -> tuple[bool, str]:
        return guards.healthy(self, now_s, fresh)

    def _publish_idle(self) -> None:
        old = self.board.snapshot
        self.board.publish(Snapshot(time.monotonic(), old.cycle, self.lifecycle.state.value,
                                    None, None, None, status_line=old.status_line))
        now = time.monotonic()
        self.last_cycle_end_s = now
        self.watchdog.loop_tick(now, True, "no hand open")
