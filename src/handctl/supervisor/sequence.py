"""The common machinery of every hand's supervisor: one cycle of a sequence chart.

:class:`SequenceSupervisor` implements :class:`~handctl.supervisor.api.Supervisor`
for a chart whose top level is the shared fault part (``docs/supervisor.md``):

``disabled`` → ``active`` (the hand's sequence, a compound state with a
history state ``paused``) → ``fault_hold`` (freeze: hold where the joints are;
resumes where it paused once the cause has cleared) → ``safe`` (the profile's
safe state; a recoverable hardware fault is rebooted from here) →
``recovering`` (``recover`` the unit, wait for healthy data, then resume or
abort as the sequence decides) and ``stopped`` (latched: only a new grasp or
release request re-arms).

One :meth:`step`: assess the observation (:class:`~handctl.supervisor.monitor.Monitor`)
and let its level drive the fault transitions; apply the requests accepted
since the last step; fire the present phase's timeout or the first event
whose guards pass (repeatedly, so one cycle can pass several instantaneous
states); ask the present phase for setpoints and check them with
``hand.check`` (a refusal freezes the hand instead of sending); report.
Subclasses provide the chart, the guards and, per phase, ``enter_<phase>``,
``act_<phase>`` (setpoints) and optionally ``resume_<phase>`` (re-anchoring
after a pause).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from concurrent.futures import Executor
from typing import Any, ClassVar, Generic, Literal, TypeVar

from statemachine import StateChart

from handctl.actuator import Setpoint
from handctl.errors import LimitError
from handctl.supervisor.api import (
    SEVERITY_ORDER,
    Action,
    Decision,
    Event,
    Observation,
    Severity,
    worst,
)
from handctl.supervisor.helpers import PhaseHelpers
from handctl.supervisor.monitor import Assessment, Monitor
from handctl.supervisor.params import FaultParams, describe, profile_overrides
from handctl.supervisor.phases import Edge, HandSpec, Phase, chart_edges
from handctl.supervisor.shared import SharedPart, _Cycle, _Pending

P = TypeVar("P")
#: priority of device actions when one cycle asks for several
_ACTION_RANK: dict[str, int] = {"none": 0, "enable": 1, "hold": 2, "recover": 3, "safe_stop": 4}
#: most transitions one cycle may take (a guard cycle in a chart is a bug, not a hang)
MAX_TRANSITIONS_PER_STEP = 8
#: events kept for ``status()``
HISTORY = 50


class SequenceSupervisor(SharedPart, PhaseHelpers, Generic[P]):
    """A hand's sequence chart driven one observation at a time (see the module docstring)."""

    hand_name: ClassVar[str]
    chart_class: ClassVar[type[StateChart]]
    required_joints: ClassVar[tuple[str, ...]]

    def __init__(self, hand: HandSpec, params: P, faults: FaultParams | None = None) -> None:
        missing = [j for j in self.required_joints if j not in hand.joint_names]
        if missing:
            raise ValueError(f"the {self.hand_name} supervisor needs joints "
                             f"{', '.join(self.required_joints)}; hand {hand.name!r} lacks "
                             f"{', '.join(missing)}")
        self.hand = hand
        # the profile's [supervisor] / [supervisor.faults] tables, over the defaults
        self.params, self.faults = profile_overrides(hand, params, faults or FaultParams())
        #: where the grasp checks' solver calls run (``use_worker``); None: in step()
        self.worker: Executor | None = None
        self.monitor = Monitor(hand.joints, self.faults)
        self.index = {name: i for i, name in enumerate(hand.joint_names)}
        self.joint = {j.name: j for j in hand.joints}
        self._guard_cache: dict[str, bool] = {}
        self._guard_values: dict[str, dict[str, Any]] = {}
        self.chart_state: Any = None  # written by python-statemachine (its state field)
        self.chart = self.chart_class(model=self, state_field="chart_state")
        self.phases: dict[str, Phase] = {k: v for k, v in self.chart.states_map.items()
                                         if isinstance(v, Phase)}
        self.parent = {k: (v.parent.id if v.parent is not None else None)
                       for k, v in self.chart.states_map.items()}
        self.edges: list[Edge] = chart_edges(self.chart.states_map)
        self._auto: dict[str, list[tuple[str, list[tuple[str, ...]]]]] = {}
        self._events_from: dict[str, set[str]] = {}
        for e in self.edges:
            self._events_from.setdefault(e.source, set()).add(e.event)
            if e.guards:
                groups = self._auto.setdefault(e.source, [])
                for event, guards in groups:
                    if event == e.event:
                        guards.append(e.guards)
                        break
                else:
                    groups.append((e.event, [e.guards]))
        hook, names = self._hook, list(self.chart.states_map)
        self._enter = {s: hook("enter_", s) for s in names}
        self._resume = {s: hook("resume_", s) for s in names}
        self._act = {s: hook("act_", s) for s in names}
        self._pending: deque[_Pending] = deque()
        #: requests that met a transient hold: tried again each step until it clears
        self._deferred: list[_Pending] = []
        self._applying: _Pending | None = None
        self._history: deque[Event] = deque(maxlen=HISTORY)
        self._cycle = _Cycle()
        self.obs: Observation | None = None
        self.assessment = Assessment("ok")
        self.t_s = 0.0
        self.dt_s = 0.0
        self.max_dt_s = 2.0 / hand.loop_rate_hz
        self.entered_s: dict[str, float] = {}
        self.setpoint: dict[str, float] = {}      # last commanded position per joint
        self.reason = ""                          # why the present fault state was entered
        self.hold_cause: Literal["monitor", "sequence"] = "monitor"
        self.recover_joints: tuple[str, ...] = ()
        self.recoveries = 0
        self.paused_phase = ""
        self._left_active_s = 0.0
        self.resumed_by = ""                      # the event of the last resume (thaw, recovered)
        self.paused_for_s = 0.0                   # how long that pause lasted, s
        self._clear_since: float | None = None
        self._leaf, self._top = self._where()
        self.outcome = ""                         # how the last sequence attempt ended
        self.sequence_warning = ""                # a sequence-level warning (severity warn)
        self._snapshot: dict[str, Any] = {}
        self._recent: tuple[Event, ...] = ()
        self._warned = False
        self._broken = ""
        self._described = {"params": describe(self.params), "faults": describe(self.faults)}

    # -- the daemon's view ------------------------------------------------------------------
    def use_worker(self, worker: Executor | None) -> None:
        """Run the grasp checks' solver calls on ``worker`` (the daemon's one-thread
        executor) instead of inside :meth:`step`: they cost milliseconds each, a
        200 Hz cycle has 5 (see :mod:`handctl.supervisor.checks`)."""
        self.worker = worker

    def step(self, obs: Observation) -> Decision:
        """One control cycle; a bug inside latches the safe state instead of raising."""
        if self._broken:
            return Decision(severity="stop", status=self._broken)
        try:
            return self._step(obs)
        except Exception as exc:  # a supervisor bug must not leave the hand moving
            self._broken = (f"{self.hand_name}: supervisor error {type(exc).__name__}: {exc}; "
                            "safe state latched, restart the daemon")
            event = Event(obs.t_s, "fault", self._broken)
            self._history.append(event)
            self._recent = tuple(self._history)[-20:]
            self._snapshot = {**self._snapshot, "severity": "stop", "status": self._broken}
            return Decision(action="safe_stop", events=(event,), severity="stop",
                            status=self._broken)

    def status(self) -> dict[str, Any]:
        """The state after the last step, as plain data (safe from any thread)."""
        snap = self._snapshot or self._make_snapshot("ok", "not started")
        return {**snap, "events": [_event_dict(e) for e in self._recent]}

    def graph(self, fmt: Literal["mermaid", "dot"] = "mermaid") -> str:
        """The chart as Mermaid ``stateDiagram-v2`` or Graphviz ``dot`` text."""
        from handctl.supervisor.graphs import render
        return render(self.chart, fmt, self.timeout_text)

    # -- one cycle ----------------------------------------------------------------------
    def _step(self, obs: Observation) -> Decision:
        if self.obs is not None:
            self.dt_s = min(max(obs.t_s - self.t_s, 0.0), self.max_dt_s)
        self.obs, self.t_s = obs, obs.t_s
        self._cycle = _Cycle()
        self._guard_cache.clear()
        a = self.assessment = self.monitor.assess(obs)
        if SEVERITY_ORDER[a.level] <= 1:
            if self._clear_since is None:
                self._clear_since = obs.t_s
        else:
            self._clear_since = None
        self._monitor_transitions(a)
        retry, self._deferred = self._deferred, []
        for pending in retry:
            self._apply(pending, retried=True)
        while self._pending:
            self._apply(self._pending.popleft())
        self._run_guards()
        setpoints: dict[str, Setpoint] = {}
        if self._top == "active":
            act = self._act.get(self._leaf)
            setpoints = act() if act is not None else {}
            if setpoints:
                setpoints = self._checked(setpoints)
        phase = self.phases.get(self._top)
        severity = worst(a.level, phase.severity if phase else "ok",
                         "warn" if self.sequence_warning and self._top == "active" else "ok")
        if severity == "warn" and a.reasons and not self._warned:
            self._cycle.events.append(Event(obs.t_s, "warning", "; ".join(a.reasons),
                                            values=a.values))
        self._warned = severity != "ok"
        status = self._status_line(severity)
        action: Action = "none"
        for candidate in self._cycle.actions:
            if _ACTION_RANK[candidate] > _ACTION_RANK[action]:
                action = candidate
        events = tuple(self._cycle.events)
        if events:
            self._history.extend(events)
            self._recent = tuple(self._history)[-20:]
        self._snapshot = self._make_snapshot(severity, status)
        return Decision(setpoints, action, self.recover_joints if action == "recover" else (),
                        events, severity, status)

    def _monitor_transitions(self, a: Assessment) -> None:
        top = self._top
        if a.level == "stop" and top != "stopped":
            self.reason = "; ".join(a.reasons)
            self.fire("latch", dict(a.values), f"stop: {self.reason}")
        elif a.level == "safe" and top in ("disabled", "active", "fault_hold"):
            self.reason = "; ".join(a.reasons)
            self.recover_joints = a.recoverable
            self.fire("trip", dict(a.values), f"safe state: {self.reason}")
        elif a.level == "hold" and top == "active":
            self.reason = "; ".join(a.reasons)
            self.hold_cause = "monitor"
            self.fire("freeze", dict(a.values), f"hold: {self.reason}")
        elif a.level == "safe" and top in ("safe", "recovering") and a.recoverable:
            self.recover_joints = tuple(dict.fromkeys(self.recover_joints + a.recoverable))

    def _run_guards(self) -> None:
        for _ in range(MAX_TRANSITIONS_PER_STEP):
            leaf = self._leaf
            phase = self.phases.get(leaf)
            if phase is not None and phase.timeout is not None and phase.on_timeout:
                limit = self.timeout_value(phase.timeout)
                lasted = self.t_s - self.entered_s.get(leaf, self.t_s)
                if lasted >= limit:
                    if leaf == "fault_hold":
                        self.reason = f"{self.reason} (not cleared after {limit:g} s)"
                    else:
                        self.reason = f"{phase.name}: timeout after {lasted:.2f} s " \
                                      f"({phase.timeout} = {limit:g} s)"
                        self.outcome = self.reason
                    self.fire(phase.on_timeout, {phase.timeout: limit, "in_state_s": lasted},
                              self.reason)
                    continue
            for event, guard_sets in self._auto.get(leaf, ()):
                passed = next((g for g in guard_sets
                               if all(getattr(self, name)() for name in g)), None)
                if passed is not None:
                    values = {name: self._guard_values.get(name, {}) for name in passed}
                    self.fire(event, values)
                    break
            else:
                return

    def fire(self, event: str, values: dict[str, Any] | None = None, message: str = "") -> None:
        """Send ``event`` to the chart, run the entry hooks, record the transition."""
        source, old_top = self._leaf, self._top
        before = {s.id for s in self.chart.configuration}
        if event in ("slip", "stuck"):
            self.hold_cause = "sequence"
        self.chart.send(event)
        self._guard_cache.clear()
        self._leaf, self._top = self._where()
        if old_top == "active" and self._top != "active":
            self.paused_phase = source
            self._left_active_s = self.t_s
        resumed = event in ("thaw", "recovered") and self._leaf == self.paused_phase
        if resumed:
            self.resumed_by, self.paused_for_s = event, self.t_s - self._left_active_s
        for state in self.chart.configuration:
            if state.id in before:
                continue
            self.entered_s[state.id] = self.t_s
            phase = self.phases.get(state.id)
            if phase is not None and phase.action != "none":
                self._cycle.actions.append(phase.action)
            if state.id == "active" and old_top != "fault_hold":
                self._cycle.actions.append("enable")
            hook = (self._resume.get(state.id) if resumed else None) or self._enter.get(state.id)
            if hook is not None:
                hook()
        if event in ("latch", "trip", "freeze", "slip", "stuck") and not message:
            message = f"{event}: {self.reason}"
        top_phase = self.phases.get(self._top)
        kind: Literal["transition", "fault"] = "transition" if top_phase is None or \
            SEVERITY_ORDER[top_phase.severity] < 2 else "fault"
        self._cycle.events.append(Event(self.t_s, kind, message or
                                        f"{source} -> {self._leaf}: {event}", source,
                                        self._leaf, values or {}))

    def enter_recovering(self) -> None:
        """Count the reboot (``max_recoveries`` per grasp sequence)."""
        self.recoveries += 1

    def enter_active(self) -> None:
        """Entering the sequence from a fault state: the reboot list is done with."""
        if self._top == "active":
            self.recover_joints = ()

    # -- for the sequences to provide ---------------------------------------------------------
    def plan_grasp(self, values: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        """Validate a grasp request's values; returns (plan, reply). Override."""
        return values, {}

    def accept_grasp(self, plan: Any) -> None:
        """Apply a validated grasp plan when the request takes effect. Override."""

    def can_resume(self, phase: str) -> tuple[bool, dict[str, Any]]:
        """Whether ``phase`` may resume after a reboot; (ok, values). Override."""
        return True, {"phase": phase}

    def describe_state(self) -> str:
        """A short description of what the present phase is doing. Override."""
        return ""

    def progress(self) -> dict[str, Any]:
        """Sequence progress as plain data (``status``). Override."""
        return {}

    # -- internals ---------------------------------------------------------------------------
    def _hook(self, prefix: str, state: str) -> Callable[[], Any] | None:
        fn = getattr(self, prefix + state, None)
        return fn if callable(fn) else None

    def _where(self) -> tuple[str, str]:
        leaf = top = ""
        for state in self.chart.configuration:
            if state.parent is None:
                top = state.id
            if not state.states:
                leaf = state.id
        return leaf, top

    def _checked(self, setpoints: dict[str, Setpoint]) -> dict[str, Setpoint]:
        obs = self.obs
        assert obs is not None
        for name in setpoints:
            if self.joint[name].feedback and not obs.fresh[self.index[name]]:
                return {}  # limits are judged on fresh feedback only: send nothing this cycle
        try:
            self.hand.check(setpoints)
        except LimitError as exc:
            self.reason = f"setpoint refused: {exc}"
            self.hold_cause = "sequence"
            self.fire("freeze", {"setpoints": {k: _sp_dict(v) for k, v in setpoints.items()}},
                      f"hold: {self.reason}")
            return {}
        return setpoints

    def _status_line(self, severity: Severity) -> str:
        phase = self.phases.get(self._leaf)
        name = phase.name if phase is not None else self._leaf
        text = f"{self.hand_name}: {name}"
        detail = self.describe_state() if self._top == "active" else self.reason
        if detail:
            text += f" - {detail}"
        if self._top == "active" and severity == "warn":
            warnings = [*self.assessment.reasons, self.sequence_warning]
            text += f" (warning: {'; '.join(w for w in warnings if w)})"
        return text

    def _make_snapshot(self, severity: Severity, status: str) -> dict[str, Any]:
        return {"hand": self.hand_name, "state": self._leaf, "top": self._top,
                "severity": severity, "status": status, "reason": self.reason,
                "reasons": list(self.assessment.reasons), "feedback": self.hand.feedback,
                "safe_state": self.hand.safe_state, "recoveries": self.recoveries,
                "outcome": self.outcome,
                "progress": self.progress() if self._top == "active" else {},
                **self._described}


def _sp_dict(sp: Setpoint) -> dict[str, float | None]:
    return {"position": sp.position, "velocity": sp.velocity, "effort": sp.effort}


def _event_dict(e: Event) -> dict[str, Any]:
    return {"t_s": e.t_s, "kind": e.kind, "message": e.message, "source": e.source,
            "target": e.target, "values": e.values}
