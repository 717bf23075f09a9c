"""The daemon's API methods and the one place a request is validated.

Every transport (the local JSON-RPC socket, the zenoh bridge) calls
:meth:`Dispatcher.validate` and :meth:`Dispatcher.submit` with a method name
and its parameters; none checks anything itself, so a request refused on one
is refused on all, with the same error. The order of checks:

1. the method exists (else ``-32601`` listing the known ones);
2. every parameter name is one the method takes (else ``-32602`` naming it),
   and the daemon's own parameters have the right type and range;
3. motion methods (``grasp``, ``release``, ``move_to``, ``rotate``) need the
   daemon ``active`` (else ``-32000`` with the state);
4. motion methods then go to ``Supervisor.request`` on the loop thread, which
   judges the values against the hand's profile and raises ``RequestError``
   naming the field (``-32602``) *before anything moves*.

``stop`` is always accepted (while not active nothing moves, and the reply
says so). ``emergency_stop`` is always accepted and acts at once.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

from handctl.daemon.board import plain, setpoints
from handctl.daemon.lifecycle import TRANSITIONS, LifecycleError, NotActiveError, State
from handctl.daemon.operations import OperationError
from handctl.daemon.rpc import (
    DEVICE_ERROR,
    INTERNAL_ERROR,
    METHOD_NOT_FOUND,
    NOT_ALLOWED,
    TIMEOUT,
    RpcError,
)
from handctl.errors import HandctlError
from handctl.supervisor.api import METHOD_PARAMS, RequestError

if TYPE_CHECKING:
    from handctl.daemon.loop import ControlLoop

Kind = Literal["motion", "lifecycle", "daemon", "stream"]

#: what ``subscribe`` can stream (see :mod:`handctl.daemon.subscriptions`)
TOPICS: tuple[str, ...] = ("state", "supervisor", "loop", "lifecycle", "buses", "events")
#: fastest ``subscribe`` rate: the stream is for programs and UIs; every cycle's data
#: is in the recording and the live Foxglove view
MAX_SUBSCRIBE_HZ = 50.0
#: sections of ``status``
SECTIONS: tuple[str, ...] = ("lifecycle", "hand", "state", "supervisor", "loop", "buses",
                             "device_watchdog", "events", "requests", "telemetry", "api",
                             "systemd")


@dataclass(frozen=True)
class Method:
    """One API method: what it does, its parameters (name -> description), its kind."""

    name: str
    doc: str
    kind: Kind
    params: dict[str, str] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"doc": self.doc, "kind": self.kind, "params": self.params}


def _methods() -> dict[str, Method]:
    docs = {"grasp": "close the hand on an object (the profile's grasp sequence)",
            "release": "open the hand and let go", "move_to": "move the grasped object or "
            "the joints to a target", "rotate": "rotate the grasped object (3-RRS)",
            "stop": "stop the sequence and hold where the hand is"}
    out = {name: Method(name, docs.get(name, name), "motion", dict(params))
           for name, params in METHOD_PARAMS.items()}
    out["stop"] = Method("stop", docs["stop"], "motion", dict(METHOD_PARAMS.get("stop", {})))
    out.update({m.name: m for m in (
        Method("status", "lifecycle, joints, supervisor, loop statistics, buses, telemetry",
               "daemon", {"sections": f"optional list of: {', '.join(SECTIONS)}"}),
        Method("emergency_stop", "every bus to its safe state at once, then fault", "daemon",
               {"reason": "optional text recorded with the stop"}),
        Method("activate", "inactive -> active: enable, arm the device watchdogs", "lifecycle"),
        Method("deactivate", "active -> inactive: hold, stop stepping the supervisor",
               "lifecycle"),
        Method("recover", "fault -> inactive without a restart (reopens dead buses)",
               "lifecycle"),
        Method("subscribe", "stream what changed, as 'notify' messages", "stream",
               {"topics": f"list of: {', '.join(TOPICS)} (default all)",
                "rate_hz": f"notifications per second, > 0 and <= {MAX_SUBSCRIBE_HZ:g} and the "
                           "loop rate (default 10)"}),
        Method("unsubscribe", "stop this connection's stream", "stream"),
        Method("list_methods", "these methods with their parameters", "daemon"),
    )})
    return out


#: the API, by name
METHODS: dict[str, Method] = _methods()


class Dispatcher:
    """Validates and runs API methods against one :class:`ControlLoop`."""

    def __init__(self, loop: ControlLoop, *, request_timeout_s: float = 2.0,
                 operation_timeout_s: float = 30.0) -> None:
        self.loop = loop
        self.request_timeout_s = max(request_timeout_s, 20 * loop.settings.period_s)
        self.operation_timeout_s = operation_timeout_s
        #: extra ``status`` sections provided by other parts (telemetry, api, systemd)
        self.providers: dict[str, Callable[[], Any]] = {}
        self.recent = loop.recent_requests

    # -- validation ----------------------------------------------------------------------
    def validate(self, method: str, params: dict[str, Any]) -> Method:
        """Checks 1-2 of the module docstring; raises :class:`RpcError`."""
        spec = METHODS.get(method)
        if spec is None:
            raise RpcError(METHOD_NOT_FOUND, f"method not found: {method!r}",
                           {"method": method, "methods": sorted(METHODS)})
        for name in params:
            if name not in spec.params:
                allowed = ", ".join(spec.params) or "none"
                raise RpcError.invalid_params(method, name, f"unknown parameter; "
                                                            f"allowed: {allowed}")
        check = getattr(self, f"_check_{method}", None)
        if check is not None:
            check(params)
        return spec

    def _check_status(self, params: dict[str, Any]) -> None:
        sections = params.get("sections")
        if sections is None:
            return
        if not isinstance(sections, list) or not all(isinstance(s, str) for s in sections):
            raise RpcError.invalid_params("status", "sections", "must be a list of names")
        for s in sections:
            if s not in SECTIONS:
                raise RpcError.invalid_params("status", "sections",
                                              f"unknown section {s!r}; known: "
                                              f"{', '.join(SECTIONS)}")

    def _check_emergency_stop(self, params: dict[str, Any]) -> None:
        reason = params.get("reason")
        if reason is not None and (not isinstance(reason, str) or len(reason) > 200):
            raise RpcError.invalid_params("emergency_stop", "reason",
                                          "must be a text of at most 200 characters")

    def _check_subscribe(self, params: dict[str, Any]) -> None:
        topics = params.get("topics")
        if topics is not None:
            if not isinstance(topics, list) or not topics or not all(
                    isinstance(t, str) for t in topics):
                raise RpcError.invalid_params("subscribe", "topics",
                                              "must be a non-empty list of names")
            for t in topics:
                if t not in TOPICS:
                    raise RpcError.invalid_params("subscribe", "topics",
                                                  f"unknown topic {t!r}; known: "
                                                  f"{', '.join(TOPICS)}")
        rate = params.get("rate_hz")
        if rate is not None:
            top = min(MAX_SUBSCRIBE_HZ, self.loop.settings.rate_hz)
            if isinstance(rate, bool) or not isinstance(rate, int | float) or not (
                    math.isfinite(rate) and 0 < rate <= top):
                raise RpcError.invalid_params("subscribe", "rate_hz",
                                              f"must be a number > 0 and <= {top:g}")

    # -- running -----------------------------------------------------------------------------
    def submit(self, method: str, params: dict[str, Any], *, client: str = "") -> Any:
        """Validate and start ``method``. Returns the result, or a Future for work the
        loop thread does (settle it with :meth:`settle`). ``stream`` methods are the
        transport's: this only validates them and returns None."""
        self._note(method, params, client)
        spec = self.validate(method, params)
        loop = self.loop
        if spec.kind == "stream":
            return None
        if method == "list_methods":
            return self.list_methods()
        if method == "status":
            return self.status(params.get("sections"))
        if method == "emergency_stop":
            reason = params.get("reason") or "emergency stop requested"
            who = f" by {client}" if client else ""
            return loop.emergency_stop(f"{reason}{who}")
        if spec.kind == "lifecycle":
            try:
                loop.lifecycle.check(method)
            except LifecycleError as exc:
                raise self._not_allowed(exc) from None
            return loop.submit(method)
        # motion
        state = loop.lifecycle.state
        if state is not State.ACTIVE:
            if method == "stop":
                return {"state": state.value, "note": "not active: nothing is moving"}
            raise RpcError(NOT_ALLOWED, f"{method}: the daemon is {state.value}; motion "
                           "requests need it active (call activate)"
                           + (f" — {loop.lifecycle.reason}" if state is State.FAULT else ""),
                           {"state": state.value, "reason": loop.lifecycle.reason})
        return loop.submit("request", method=method, params=params)

    def list_methods(self) -> dict[str, Any]:
        """Every method with its parameters; for a registered hand, motion methods only as
        far as it serves them (``handctl.supervisor.requests.methods_for``)."""
        out = {name: m.as_dict() for name, m in METHODS.items()}
        plant = self.loop.plant
        try:
            from handctl.supervisor import SUPERVISORS
            from handctl.supervisor.requests import methods_for
        except ImportError:
            return out
        if plant is None or plant.hand.name not in SUPERVISORS:
            return out  # a hand of its own (--supervisor): its methods are not listed there
        served = methods_for(plant.hand.name)
        for name, m in METHODS.items():
            if m.kind != "motion" or name == "stop":
                continue
            if name not in served:
                del out[name]
            else:
                out[name]["params"] = dict(served[name])
        return out

    def settle(self, method: str, fut: Future[Any]) -> Any:
        """The result of a Future from :meth:`submit` (done), or its error as RpcError."""
        try:
            result = fut.result(timeout=0)
        except RequestError as exc:
            raise RpcError.invalid_params(exc.method, exc.field, exc.why) from None
        except LifecycleError as exc:
            raise self._not_allowed(exc) from None
        except OperationError as exc:
            raise RpcError(DEVICE_ERROR, str(exc), {"problems": exc.problems}) from None
        except NotActiveError as exc:
            raise RpcError(NOT_ALLOWED, f"{method}: {exc}", {"state": exc.state.value}) from None
        except HandctlError as exc:
            raise RpcError(DEVICE_ERROR, f"{method}: {exc}") from None
        except Exception as exc:
            raise RpcError(INTERNAL_ERROR, f"{method}: internal error: "
                           f"{type(exc).__name__}: {exc}") from None
        return plain(result)

    def timeout_s(self, method: str) -> float:
        """How long to wait for the loop's answer to ``method``."""
        return self.request_timeout_s if METHODS[method].kind == "motion" \
            else self.operation_timeout_s

    def call(self, method: str, params: dict[str, Any] | None = None, *,
             client: str = "") -> Any:
        """Validate, run and wait (blocking): for threads such as the zenoh bridge."""
        out = self.submit(method, params or {}, client=client)
        if not isinstance(out, Future):
            return out
        try:
            out.result(timeout=self.timeout_s(method))
        except FutureTimeout:
            raise self.timed_out(method) from None
        except Exception:
            pass
        return self.settle(method, out)

    def timed_out(self, method: str) -> RpcError:
        return RpcError(TIMEOUT, f"{method}: the control loop did not answer within "
                        f"{self.timeout_s(method):.1f} s", {"method": method})

    def _not_allowed(self, exc: LifecycleError) -> RpcError:
        allowed = sorted(e for (s, e) in TRANSITIONS if s is exc.state)
        return RpcError(NOT_ALLOWED, str(exc), {"state": exc.state.value, "allowed": allowed})

    def _note(self, method: str, params: dict[str, Any], client: str) -> None:
        text = repr(params)
        self.recent.append({"t_s": time.monotonic(), "method": method[:64],
                            "params": text if len(text) <= 200 else text[:197] + "...",
                            "client": client})

    # -- status ----------------------------------------------------------------------------
    def status(self, sections: list[str] | None = None) -> dict[str, Any]:
        """The daemon's status as plain data (every section, or the ones named)."""
        want = set(sections or SECTIONS)
        loop = self.loop
        snap = loop.board.snapshot
        now = time.monotonic()
        out: dict[str, Any] = {}
        plant = loop.plant
        if "lifecycle" in want:
            out["lifecycle"] = loop.lifecycle.as_dict()
            out["lifecycle"]["loop_alive"] = loop.alive
            out["lifecycle"]["last_cycle_age_s"] = (None if loop.last_cycle_end_s is None
                                                    else now - loop.last_cycle_end_s)
        if "hand" in want:
            out["hand"] = plant.hand.describe() if plant else None
        if "state" in want:
            out["state"] = {"cycle": snap.cycle, **snap.state_dict(),
                            "sent": setpoints(snap.sent), "action": snap.action}
        if "supervisor" in want:
            out["supervisor"] = {"status": snap.status_line, "severity": snap.severity,
                                 "detail": plain(snap.supervisor)}
        if "loop" in want:
            out["loop"] = {**loop.stats.as_dict(), "health": loop.health_why,
                           "scheduling": {"control-loop": loop.scheduling,
                                          **({f"bus-{b}": o.scheduling
                                              for b, o in plant.owners.items()}
                                             if plant else {})}}
        if "buses" in want:
            out["buses"] = ({b: h.as_dict(plant.owners[b], now) for b, h in plant.health.items()}
                            if plant else {})
        if "device_watchdog" in want:
            out["device_watchdog"] = dict(loop.device_watchdog)
        if "events" in want:
            out["events"] = plain(loop.board.events.last(10))
        if "requests" in want:
            out["requests"] = list(self.recent)
        for name, provider in self.providers.items():
            if name in want:
                out[name] = plain(provider())
        return out
