"""Lifecycle operations, emergency stop and fault handling, run on the loop thread.

Each operation does its I/O through the bus owner threads, judges the outcome,
then takes the lifecycle transition (:mod:`handctl.daemon.lifecycle`):

* ``configure``: build the hand from the profile (opens every bus), check every
  device against the profile (``verify``), read the state once -> ``inactive``.
  Any problem closes what was opened and leaves the daemon ``unconfigured``,
  with the problems in the error.
* ``activate``: a fresh supervisor (its sequences start from their idle
  state), ``enable`` every group (torque on, holding where it is: a bumpless
  start), then arm every device-side deadman (``arm_watchdog``) so a dead
  host stops the hand -> ``active``. A group that fails to enable puts the
  others back in their safe state and the daemon stays ``inactive``.
* ``deactivate``: every group holds -> ``inactive``.
* ``recover`` (from ``fault``): reopen the hand if a bus died (a reconnected
  cable or a restarted simulator), else recover the units that reported a
  recoverable hardware fault; verify and read -> ``inactive``. No restart.
* ``emergency_stop``: every live group to its safe state *at once* (in
  parallel on the owner threads), then ``fault``; ``recover`` to go on.
* :meth:`Operations.fault` is what the cycle calls for a lost bus, stale
  feedback, a supervisor that failed or asked for ``stop``: safe state, then
  ``fault`` with the reason.
"""

from __future__ import annotations

import logging
import time
from concurrent.futures import Future
from typing import TYPE_CHECKING, Any

from handctl.daemon.lifecycle import State
from handctl.daemon.owners import Job
from handctl.daemon.plant import Plant
from handctl.errors import ConfigError, HandctlError
from handctl.supervisor.api import Decision

if TYPE_CHECKING:
    from handctl.daemon.loop import ControlLoop

log = logging.getLogger(__name__)


class OperationError(HandctlError):
    """A lifecycle operation that could not be completed; ``problems`` one line each."""

    def __init__(self, what: str, problems: list[str]) -> None:
        self.what = what
        self.problems = problems
        super().__init__(f"{what}: {'; '.join(problems)}")


class Operations:
    """The loop's lifecycle operations (see the module docstring)."""

    def __init__(self, loop: ControlLoop) -> None:
        self.loop = loop
        #: recoveries in flight: (joint, bus, job)
        self._recoveries: list[tuple[str, str, Job[str]]] = []

    # -- dispatch from the inbox -----------------------------------------------------------
    def run(self, kind: str, args: dict[str, Any], future: Future[Any]) -> None:
        """Run operation ``kind`` and settle ``future`` with its result or error."""
        fn = {"configure": self.configure, "activate": self.activate,
              "deactivate": self.deactivate, "recover": self.recover,
              "cleanup": self.cleanup, "emergency_stop": self.emergency_stop,
              "shutdown": self.shutdown}.get(kind)
        if fn is None:
            future.set_exception(ValueError(f"unknown operation {kind!r}"))
            return
        try:
            result = fn(**args)
            if kind == "activate":
                self.loop.await_first_step(future, result)
            else:
                future.set_result(result)
        except Exception as exc:
            if not isinstance(exc, HandctlError):
                log.exception("operation %s raised", kind)
            future.set_exception(exc)

    # -- lifecycle ---------------------------------------------------------------------------
    def configure(self) -> dict[str, Any]:
        loop = self.loop
        loop.lifecycle.check("configure")
        t0 = time.monotonic()
        hand = loop.build_hand()
        plant = Plant(hand, self.loop.settings.rt_priority)
        try:
            self._verify(plant, "configure")
            supervisor = self._supervisor(hand)
        except BaseException:
            plant.close()
            raise
        loop.plant, loop.supervisor = plant, supervisor
        joints = len(hand.joints)
        tr = loop.lifecycle.fire("configure", f"{len(plant.owners)} bus(es) open, {joints} "
                                 "joints verified against the profile; reading, nothing moves")
        self._record(tr.as_dict())
        return {"state": tr.target.value, "elapsed_s": time.monotonic() - t0}

    def _supervisor(self, hand: Any) -> Any:
        """A new supervisor for ``hand``; one that refuses the hand is a config error."""
        try:
            supervisor = self.loop.build_supervisor(hand)
        except HandctlError:
            raise
        except Exception as exc:
            raise ConfigError(f"supervisor of hand {getattr(hand, 'name', '?')}", "",
                              f"{type(exc).__name__}: {exc}") from exc
        # optional hook (a --supervisor MODULE:CALLABLE need not have it): the
        # supervisor's slow computations go to the loop's worker thread
        use_worker = getattr(supervisor, "use_worker", None)
        if callable(use_worker):
            use_worker(self.loop.worker)
        return supervisor

    def _verify(self, plant: Plant, what: str) -> None:
        """Every group's ``verify`` must come back clean within ``settle_s``: a bus just
        opened may not have delivered its first status frames yet (a CAN node's status
        arrives on its own schedule), so problems are re-checked every 0.1 s until then."""
        s = self.loop.settings
        deadline = time.monotonic() + s.settle_s
        while True:
            results, problems = plant.results(lambda g: g.verify(), "verifying",
                                              s.action_timeout_s)
            lines = [f"{bus}: {p}" for bus, found in results.items()
                     for p in (found if isinstance(found, list) else [])]
            lines += [f"{bus}: {p}" for bus, p in problems.items()]
            if not lines:
                break
            if problems or time.monotonic() >= deadline:
                raise OperationError(f"{what}: devices do not match the profile", lines)
            time.sleep(0.1)
        _samples, died = plant.read(time.monotonic() + s.action_timeout_s, 0.0)
        if died:
            raise OperationError(f"{what}: first read failed", died)

    def activate(self) -> dict[str, Any]:
        loop = self.loop
        loop.lifecycle.check("activate")
        plant = loop.plant
        assert plant is not None
        s = loop.settings
        loop.supervisor = self._supervisor(plant.hand)
        plant.clear_stop()  # an explicit activation ends an emergency stop
        problems = [f"{b}: {p}" for b, p in
                    plant.each(lambda g: g.enable(), "enabling", s.action_timeout_s).items() if p]
        accepted: dict[str, object] = {}
        if not problems:
            accepted, failed = plant.results(lambda g: g.arm_watchdog(s.device_watchdog_s),
                                             "arming the device watchdog", s.action_timeout_s)
            if failed and all("Timeout" in p for p in failed.values()):
                # a configuration write that was not acknowledged in time is repeated once
                # (it is idempotent); a refusal is not
                log.warning("activate: device watchdog not acknowledged (%s); once more",
                            "; ".join(f"{b}: {p}" for b, p in failed.items()))
                again, failed = plant.results(
                    lambda g: g.arm_watchdog(s.device_watchdog_s),
                    "arming the device watchdog", s.action_timeout_s)
                accepted.update(again)
            problems = [f"{b}: {p}" for b, p in failed.items()]
        if problems:
            plant.safe_stop(s.action_timeout_s)
            raise OperationError("activate failed (safe state restored)", problems)
        loop.device_watchdog = {b: v if isinstance(v, float) else None
                                for b, v in accepted.items()}
        armed = ", ".join(f"{b}: {'none' if v is None else f'{v:.3g} s'}"
                          for b, v in loop.device_watchdog.items())
        loop.supervisor_started(False)
        tr = loop.lifecycle.fire("activate", f"enabled; device watchdog {armed}")
        self._record(tr.as_dict())
        return {"state": tr.target.value, "device_watchdog_s": loop.device_watchdog}

    def deactivate(self) -> dict[str, Any]:
        loop = self.loop
        loop.lifecycle.check("deactivate")
        plant = loop.plant
        assert plant is not None
        problems = [f"{b}: {p}" for b, p in
                    plant.each(lambda g: g.hold(), "holding", loop.settings.action_timeout_s
                               ).items() if p]
        if problems:
            self.fault("deactivate: hold failed: " + "; ".join(problems))
            raise OperationError("deactivate failed (now in fault)", problems)
        tr = loop.lifecycle.fire("deactivate", "holding; nothing moves")
        self._record(tr.as_dict())
        return {"state": tr.target.value}

    def recover(self) -> dict[str, Any]:
        loop = self.loop
        loop.lifecycle.check("recover")
        plant = loop.plant
        done: list[str] = []
        s = loop.settings
        if plant is None or plant.any_dead() or any(
                o.stuck_s(time.monotonic()) > s.stuck_fault_s for o in plant.owners.values()):
            if plant is not None:
                # close first: a bus that still works would refuse a second opening (and
                # an owner thread still in a read of a dead bus needs its read timeout
                # first: on a loaded machine 1 s was not always enough, the port stayed
                # open and the reopening found it "in use by another program")
                plant.close(timeout_s=s.action_timeout_s)
                loop.plant = None
            try:
                hand = loop.build_hand()
            except Exception as exc:
                raise OperationError("recover", [f"cannot reopen the hand: {exc}"]) from exc
            plant = Plant(hand, self.loop.settings.rt_priority)
            try:
                self._verify(plant, "recover")
                loop.supervisor = self._supervisor(hand)
            except BaseException:
                plant.close()
                raise
            loop.plant = plant
            done.append("reopened every bus")
        else:
            snap = loop.board.snapshot
            faulted = sorted({f.joint for f in (snap.state.faults if snap.state else ())
                              if f.joint and f.recoverable and f.kind == "hardware"})
            for joint in faulted:
                job = plant.submit_recover(joint)
                if not job.wait(time.monotonic() + s.action_timeout_s):
                    raise OperationError("recover", [f"{joint}: recovery not done within "
                                                     f"{s.action_timeout_s:.1f} s"])
                try:
                    done.append(f"{joint}: {job.outcome()}")
                except HandctlError as exc:
                    raise OperationError("recover", [f"{joint}: {exc}"]) from exc
            self._verify(plant, "recover")
        tr = loop.lifecycle.fire("recover", "; ".join(done) or "devices verified")
        self._record(tr.as_dict())
        return {"state": tr.target.value, "done": done}

    def cleanup(self) -> dict[str, Any]:
        loop = self.loop
        loop.lifecycle.check("cleanup")
        if loop.plant is not None:
            loop.plant.close()
            loop.plant = None
        tr = loop.lifecycle.fire("cleanup", "buses closed")
        self._record(tr.as_dict())
        return {"state": tr.target.value}

    def emergency_stop(self, reason: str = "emergency stop",
                       jobs: dict[str, Job[None]] | None = None,
                       t0: float | None = None) -> dict[str, Any]:
        """Wait for the safe stops :meth:`ControlLoop.emergency_stop` queued (or queue
        them now), then ``fault``."""
        loop = self.loop
        t0 = time.monotonic() if t0 is None else t0
        results: dict[str, str | None] = {}
        plant = loop.plant
        if plant is not None:
            if jobs is None:
                jobs = plant.emergency_stop(reason)
            deadline = time.monotonic() + loop.settings.action_timeout_s
            for bus, job in jobs.items():
                if not job.wait(deadline):
                    results[bus] = "safe stop not done in time"
                elif job.error is not None:
                    results[bus] = f"{type(job.error).__name__}: {job.error}"
                else:
                    results[bus] = None
            for bus, h in plant.health.items():
                if bus not in results:
                    results[bus] = f"dead ({h.dead})"
        elapsed = time.monotonic() - t0
        if loop.lifecycle.state is not State.FAULT:
            tr = loop.lifecycle.fire("fault", reason)
            self._record(tr.as_dict())
        loop.event("fault", reason, buses=results, elapsed_s=elapsed)
        return {"state": loop.lifecycle.state.value, "safe_state": loop.plant.hand.safe_state
                if loop.plant else None, "buses": {b: p or "ok" for b, p in results.items()},
                "elapsed_s": elapsed}

    def shutdown(self, reason: str = "shutdown") -> dict[str, Any]:
        loop = self.loop
        results: dict[str, str | None] = {}
        if loop.plant is not None:
            results = loop.plant.safe_stop(loop.settings.action_timeout_s)
            loop.plant.close()
        tr = loop.lifecycle.fire("shutdown", reason)
        self._record(tr.as_dict())
        return {"state": tr.target.value, "buses": {b: p or "ok" for b, p in results.items()}}

    # -- from the cycle ----------------------------------------------------------------------
    def fault(self, reason: str) -> None:
        """Safe state, then ``fault`` with ``reason`` (once; repeats are events only)."""
        loop = self.loop
        if loop.lifecycle.state is State.FAULT:
            loop.event("fault", reason, throttle=True)
            return
        results: dict[str, str | None] = {}
        if loop.plant is not None:
            results = loop.plant.safe_stop(loop.settings.action_timeout_s)
        tr = loop.lifecycle.fire("fault", reason)
        self._record(tr.as_dict())
        loop.event("fault", reason, buses={b: p or "ok" for b, p in results.items()},
                   recent_requests=list(loop.recent_requests))

    def action(self, decision: Decision) -> None:
        """The supervisor's device action of this cycle."""
        loop = self.loop
        plant = loop.plant
        assert plant is not None
        timeout = loop.settings.action_timeout_s
        if decision.action == "recover":
            busy = {bus for _, bus, _ in self._recoveries}
            for joint in decision.recover:
                bus = plant.hand.bus_of(joint)
                if bus in busy:
                    continue
                self._recoveries.append((joint, bus, plant.submit_recover(joint)))
                loop.event("info", f"recovering {joint}", joint=joint)
            return
        fn = {"enable": lambda g: g.enable(), "hold": lambda g: g.hold(),
              "safe_stop": lambda g: g.safe_stop()}.get(decision.action)
        if fn is None:
            loop.event("warning", f"unknown supervisor action {decision.action!r}",
                       throttle=True)
            return
        action = decision.action
        failed = {b: p for b, p in plant.each(fn, action, timeout).items() if p}
        # errors the adapter raised on a live bus (not a dead or hung bus, not a refusal)
        answered = {b: p for b, p in failed.items()
                    if not p.startswith(("dead", f"{action} refused", f"{action} not done"))}
        if answered and action in ("safe_stop", "enable"):
            # Both idempotent (enable: mode, gains, limits, goal = present, torque on): one
            # lost reply on a lossy or loaded bus gets a second try. Each transaction is
            # already retried once by the driver; with 1 % of reply bytes lost, enable's
            # few dozen transactions lost one twice in a row in 3 of 6 activations.
            failed = {b: p for b, p in plant.each(fn, action, timeout).items()
                      if p and b in failed}
            answered = {b: p for b, p in failed.items() if b in answered}
        if answered and len(answered) == len(failed) and action in ("hold", "safe_stop"):
            # A hold (and a safe stop whose policy is hold) reads the joints it freezes;
            # a joint that did not answer keeps its last goal. A torque-off safe stop
            # only writes, so it does not fail this way. That is the supervisor's staged
            # degradation at work, not a lifecycle fault (which would leave the hand
            # exactly so, and the daemon waiting for `recover`): the monitor escalates
            # (hold -> safe -> stop) while the feedback stays stale, and the stale
            # backstop faults the daemon after --stale-fault seconds. A dead or hung
            # bus is still a fault at once.
            loop.event("warning", f"{action} incomplete (the joints that answered hold, "
                       "the others keep their last goal): " + "; ".join(
                           f"{b}: {p}" for b, p in answered.items()),
                       throttle=f"{action}-incomplete")
            return
        problems = [f"{b}: {p}" for b, p in failed.items()]
        if problems:
            self.fault(f"{action} failed: " + "; ".join(problems))

    def poll_recoveries(self) -> None:
        """Report recoveries that finished."""
        still = []
        for joint, bus, job in self._recoveries:
            if not job.done:
                still.append((joint, bus, job))
            elif job.error is not None:
                self.loop.event("fault", f"recovery of {joint} failed: {job.error}",
                                joint=joint)
            else:
                self.loop.event("info", f"recovered {joint}: {job.result}", joint=joint)
        self._recoveries = still

    def recovering_buses(self) -> set[str]:
        return {bus for _, bus, job in self._recoveries if not job.done}

    def _record(self, transition: dict[str, Any]) -> None:
        loop = self.loop
        loop.recorder.put("lifecycle", transition, transition["t_s"])
        loop.board.events.add({"kind": "lifecycle", **transition,
                               "message": f"{transition['from']} -> {transition['to']}: "
                                          f"{transition['reason']}"})
        log.info("lifecycle %s -> %s: %s", transition["from"], transition["to"],
                 transition["reason"], extra={"event": transition})
