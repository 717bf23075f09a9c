"""A planner's grasp -> manipulate -> release on one hand over zenoh (tools/fleet_sim.py).

Each step is a request through :class:`~handctl.fleet.client.FleetClient` and a wait for
the hand's supervisor state (polled with ``status``); the manipulation is the hand's own
if it serves one (RUTH: a small object move on its map, candidates tried until the map
accepts one: a refused pose is -32602 and moves nothing). A hand that did not finish
is reset as a planner would (``recover`` + ``activate`` from fault, else ``deactivate``
+ ``activate``: a fresh, idle supervisor) and the sequence begun again.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from handctl.daemon.client import ApiError, ConnectionFailed
from handctl.fleet.client import FleetClient

#: the latest state message of a hand (None before the first)
Latest = Callable[[str], "dict[str, Any] | None"]


def timed(fn: Any, *args: Any) -> tuple[float, Any, str | None]:
    """``fn(*args)`` -> (seconds it took, result or None, the refusal's text or None)."""
    t = time.monotonic()
    try:
        result = fn(*args)
    except (ApiError, ConnectionFailed) as exc:
        return time.monotonic() - t, None, str(exc)
    return time.monotonic() - t, result, None


def supervisor_state(fleet: FleetClient, hand: str) -> str:
    """The supervisor's state name, or ``daemon <state>: <reason>`` when not active."""
    out = fleet.call(hand, "status", {"sections": ["supervisor", "lifecycle"]})
    if out["lifecycle"]["state"] != "active":
        return f"daemon {out['lifecycle']['state']}: {out['lifecycle']['reason']}"
    return str(out["supervisor"]["detail"].get("state"))


def wait_state(fleet: FleetClient, hand: str, want: set[str], timeout_s: float,
               visited: list[str]) -> str:
    """Poll the supervisor's state until one in ``want`` (a ``fault_hold`` on the way is
    the supervisor's own staged degradation: it resumes when feedback is fresh again),
    the daemon leaves ``active``, or ``timeout_s``; states seen go to ``visited``."""
    deadline = time.monotonic() + timeout_s
    state = ""
    while time.monotonic() < deadline:
        state = supervisor_state(fleet, hand)
        if not visited or visited[-1] != state:
            visited.append(state)
        if state in want or state.startswith("daemon"):
            return state
        time.sleep(0.1)
    return f"timeout in {state}"


#: small object moves (dx mm, dy mm, dphi deg) tried in turn: the first the hand's map
#: accepts is the manipulation (a refused one is -32602 and moves nothing)
MOVES = [(0.0, 1.5, 0.0), (1.5, 0.0, 0.0), (0.0, 0.0, 3.0), (0.0, -1.5, 0.0),
         (-1.5, 0.0, 0.0)]


def manipulation(fleet: FleetClient, hand: str, latest: Latest) -> list[dict[str, Any]]:
    """Candidate manipulation steps if the hand serves one (RUTH: a small object move from
    where the palm holds it), else none (reported so)."""
    methods = fleet.call(hand, "list_methods")
    if "move_to" not in methods or "x" not in methods["move_to"]["params"].get("pose", ""):
        return []
    msg = latest(hand)
    est = msg["state"].get("estimates", {}) if msg else {}
    if est.get("palm_x_mm") is None:
        return []
    x, y, phi = est["palm_x_mm"], est["palm_y_mm"], float(np.degrees(est["palm_phi_rad"]))
    return [{"pose": [x + dx, y + dy, phi + dp]} for dx, dy, dp in MOVES]


def attempt(fleet: FleetClient, hand: str, latest: Latest,
            steps: list[dict[str, Any]]) -> bool:
    """grasp -> manipulate -> release once; each step's round trip and outcome."""

    def step(method: str, params: dict[str, Any], want: set[str]) -> bool:
        t0 = time.monotonic()
        rtt, _, err = timed(fleet.call, hand, method, params)
        visited: list[str] = []
        done = err or wait_state(fleet, hand, want, 20.0, visited)
        steps.append({"method": method, "params": params, "rtt_ms": rtt * 1e3,
                      "reached": done, "visited": visited, "s": time.monotonic() - t0})
        return done in want

    visited: list[str] = []
    ready = wait_state(fleet, hand, {"idle"}, 5.0, visited)  # a fault_hold may resume
    if ready != "idle":
        steps.append({"method": "(wait for idle)", "reached": ready, "visited": visited})
        return False
    if not step("grasp", {}, {"holding"}):
        return False
    candidates = manipulation(fleet, hand, latest)
    if not candidates:
        steps.append({"method": "manipulate", "reached": "not served by this hand"})
    refused, err = 0, None
    for refused, params in enumerate(candidates):
        rtt, _, err = timed(fleet.call, hand, "move_to", params)
        if err is None:
            t0 = time.monotonic()
            visited = []
            done = wait_state(fleet, hand, {"holding"}, 20.0, visited)
            steps.append({"method": "move_to", "params": params, "rtt_ms": rtt * 1e3,
                          "refused_before": refused, "reached": done, "visited": visited,
                          "s": time.monotonic() - t0})
            if done != "holding":
                return False
            break
    else:
        if candidates:
            steps.append({"method": "move_to", "reached": f"all {len(candidates)} candidate poses "
                          "refused by the map", "last_error": err})
            return False
    return step("release", {}, {"idle"})


def reset(fleet: FleetClient, hand: str) -> str:
    """What a planner does with a hand that did not finish: a daemon in fault is
    recovered and activated; an active one whose supervisor stopped in a safe state is
    deactivated and activated (a fresh supervisor, idle). Returns what was done."""
    try:
        state = fleet.call(hand, "status", {"sections": ["lifecycle"]})["lifecycle"]["state"]
        if state == "fault":
            fleet.call(hand, "recover")
            fleet.call(hand, "activate")
            return "recover + activate"
        if state == "active":
            fleet.call(hand, "deactivate")
        fleet.call(hand, "activate")
        return f"{state}: deactivate + activate"
    except (ApiError, ConnectionFailed) as exc:
        return f"reset failed: {exc}"


def sequence(fleet: FleetClient, hand: str, latest: Latest,
             tries: int) -> dict[str, Any]:
    """The sequence, reset and begun again up to ``tries`` times."""
    steps: list[dict[str, Any]] = []
    resets: list[str] = []
    for n in range(1, tries + 1):
        steps.append({"attempt": n})
        if attempt(fleet, hand, latest, steps):
            return {"completed": True, "attempts": n, "resets": resets, "steps": steps}
        if n < tries:
            resets.append(reset(fleet, hand))
            time.sleep(0.5)
    return {"completed": False, "attempts": tries, "resets": resets, "steps": steps}
