"""Two pieces of the loop's cycle (:mod:`handctl.daemon.loop`) kept apart from it:
a request's validation on the slow-work thread, and the write stage.

:func:`validate` runs on the slow-work thread, :func:`write` on the loop thread.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np

from handctl.actuator import Setpoint
from handctl.daemon.lifecycle import NotActiveError, State
from handctl.errors import LimitError
from handctl.hands.base import HandState
from handctl.supervisor.api import Decision, RequestError, Supervisor

if TYPE_CHECKING:
    from handctl.daemon.loop import ControlLoop, _Inbox

log = logging.getLogger("handctl.daemon.loop")


def validate(loop: ControlLoop, supervisor: Supervisor, r: _Inbox) -> None:
    """Validate and plan one API request (``Supervisor.request``) and answer its future:
    the result, or the error naming the bad field. Queued in order on the slow-work
    thread by :meth:`ControlLoop._run_requests`; a supervisor replaced meanwhile (the
    hand re-activated) would never apply it, so it is refused."""
    method, params = r.args["method"], r.args["params"]
    try:
        result = supervisor.request(method, params)
    except RequestError as exc:
        r.future.set_exception(exc)
        return
    except Exception as exc:
        log.exception("supervisor request %s raised", method)
        r.future.set_exception(exc)
        return
    if supervisor is not loop.supervisor:  # re-activated meanwhile: it would never apply
        r.future.set_exception(NotActiveError(loop.lifecycle.state, "the hand was "
                                              "re-activated before the request applied"))
        return
    loop.event("request", f"{method} accepted", method=method, params=params)
    r.future.set_result(result)


def write(loop: ControlLoop, decision: Decision, hs: HandState, fresh: np.ndarray,
          deadline_s: float) -> dict[str, Setpoint]:
    """The write stage: the decision's action, then its setpoints, checked whole
    against the limits first (one outside them faults the hand and nothing is sent);
    setpoints of a joint whose feedback is stale are withheld (stale feedback means
    the safe command). Sends by the monotonic ``deadline_s``; returns what was sent."""
    plant = loop.plant
    assert plant is not None
    if decision.action != "none":
        loop.ops.action(decision)
        # The supervisor's enable is the device side of an activation (its first step
        # after `activate`, or after a recovery): mode, gains, limits, goals, torque, a
        # few dozen transactions (~12 ms for three servos). The schedule re-phases after
        # it, as after a lifecycle operation, and counts a pause rather than a missed
        # deadline; hold and safe stop are the loop's own fault reactions and are
        # judged like any other cycle.
        if decision.action == "enable":
            loop.rephase_after_cycle = True
    if decision.severity == "stop":
        loop.ops.fault(f"supervisor: {decision.status or 'stop'}")
        return {}
    if not decision.setpoints or loop.lifecycle.state is not State.ACTIVE:
        return {}
    try:
        plant.hand.check(decision.setpoints)
    except LimitError as exc:
        loop.ops.fault(f"supervisor asked for a setpoint outside the limits, none sent: "
                       f"{exc}")
        return {}
    sendable: dict[str, Setpoint] = {}
    withheld: list[str] = []
    index = {name: i for i, name in enumerate(hs.joints)}
    for name, sp in decision.setpoints.items():
        joint = plant.hand.joint(name)
        if joint.feedback and not fresh[index[name]]:
            withheld.append(name)
        else:
            sendable[name] = sp
    if withheld:
        loop.event("warning", "stale feedback: setpoints withheld for "
                   + ", ".join(withheld), joints=withheld, throttle="stale")
    if sendable:
        for problem in plant.command(sendable, deadline_s):
            loop.event("warning", problem, throttle="command")
    return sendable
