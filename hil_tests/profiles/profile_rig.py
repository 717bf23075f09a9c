"""One hand (a profile) end to end: the simulated hand and ``handctl daemon`` as processes.

:class:`ProfileRig` is what the per-profile HIL tests drive: the simulator
(``python -m firmware_sim hand --profile configs/P.toml``) and the daemon
(``handctl daemon --profile ... --endpoints READY --activate --record DIR``),
both started through :mod:`handctl.demo.session` exactly as a user starts
them, a client on the daemon's socket, and the simulator's backdoor for the
ground truth and for injecting faults.

Against real hardware (``--hil-port`` for the Dynamixel hands, ``--hil-maestro``
for heidari, ``--hil-can`` for tum) the daemon gets the real endpoint instead of
the simulator's and :attr:`ProfileRig.sim` is None: the tests that need the
ground truth or inject a fault are marked ``backdoor`` and skipped there.

Timing: every wait here is on the daemon's own state (polled through ``status``)
with a generous bound: the machine is shared (2 cores, several suites), and a
bound is a hang detector, not a performance claim.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import time
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomlkit
from e2e_cases import (
    E2E,
    KIND,
    LOSSY,
    LOSSY_HARSH,
    OPT_IN,
    PROFILES,
)

from handctl.daemon.client import ApiError, DaemonClient
from handctl.daemon.realtime import DEFAULT_PRIORITY as DEFAULT_RT_PRIORITY
from handctl.daemon.telemetry import read_recording
from handctl.demo.session import (
    DaemonProcess,
    SimulatedHandProcess,
    resolve_profile,
)

#: the reply window's host latency the daemon gets against the *simulated* hand, ms, where
#: the profile's (2 ms: a USB adapter's latency timer) is too tight: the simulator is a
#: process on the same loaded 2 cores, and a reply that waits 10-40 ms for it to be
#: scheduled timed out, aged the data past the supervisor's 0.25 s safe threshold and
#: failed these tests by the load (enable refused, "hold not done", the safe state). The
#: profile itself stays as it is (it describes the real hand); on hardware it is used.
SIM_HOST_LATENCY_MS = {"srrs": 20.0}


def simulator_profile(profile: str, tmp: Path) -> str | Path:
    """The profile the daemon gets against the simulator: a copy with the bus's
    ``host_latency_ms`` of :data:`SIM_HOST_LATENCY_MS`, or the profile itself."""
    latency = SIM_HOST_LATENCY_MS.get(profile)
    if latency is None:
        return profile
    doc = tomlkit.parse(resolve_profile(profile).read_text(encoding="utf-8"))
    doc["bus"][KIND[profile][1]]["host_latency_ms"] = latency  # type: ignore[index]
    out = tmp / f"{profile}-sim.toml"
    out.write_text(tomlkit.dumps(doc), encoding="utf-8")
    return out


@dataclass
class ProfileRig:
    """A running hand: simulator (None on hardware), daemon, a client."""

    profile: str
    daemon: DaemonProcess
    sim: SimulatedHandProcess | None
    record_dir: Path
    clients: list[DaemonClient] = field(default_factory=list)
    #: how it was started (``restart`` repeats it)
    how: dict[str, Any] = field(default_factory=dict)
    restarts: int = 0

    def object_gone(self) -> bool:
        """The simulated object was dropped (it leaves the scene: nothing to grasp)."""
        if self.sim is None:
            return False
        obj = self.truth().get("object")
        return obj is None or bool(obj.get("dropped")) or obj.get("phase") == "dropped"

    def restart(self) -> None:
        """Stop both processes and start them again (a dropped object is back in place)."""
        self.stop()
        fresh = start_rig(self.profile, self.how["tmp"] / f"restart{self.restarts + 1}",
                          self.how["hil_target"], **self.how["kw"])
        self.daemon, self.sim, self.record_dir = fresh.daemon, fresh.sim, fresh.record_dir
        self.restarts += 1

    def client(self, timeout_s: float = 30.0) -> DaemonClient:
        c = self.daemon.client(timeout_s=timeout_s)
        self.clients.append(c)
        return c

    @property
    def api(self) -> DaemonClient:
        if not self.clients:
            self.client()
        return self.clients[0]

    def call(self, method: str, params: dict[str, Any] | None = None) -> Any:
        return self.api.call(method, params or {})

    def request(self, method: str, params: dict[str, Any] | None = None,
                patience_s: float = 15.0) -> Any:
        """A sequence request as a user's program sends it: refused while the hand is in
        a transient hold or its safe state for a monitored condition ("hand is in
        fault_hold: finger1: data 0.19 s old ..." — a read that missed its deadline on
        the loaded machine — or "the hand is busy (fault_hold)"), it is sent again once
        that has cleared, for ``patience_s``.
        Any other refusal, or one that outlasts the patience, is raised."""
        end = time.monotonic() + patience_s
        while True:
            try:
                return self.call(method, params)
            except ApiError as exc:
                text = str(exc)
                transient = "hand is in " in text or "busy (fault_hold)" in text
                if not transient or time.monotonic() > end:
                    raise
            time.sleep(0.2)

    def status(self, *sections: str) -> dict[str, Any]:
        out: dict[str, Any] = self.call("status", {"sections": list(sections)} if sections
                                        else {})
        return out

    def state(self) -> str:
        """The supervisor's state (``holding``, ``fault_hold``, ``safe`` ...)."""
        return str(self.status("supervisor")["supervisor"]["detail"]["state"])

    def lifecycle(self) -> str:
        return str(self.status("lifecycle")["lifecycle"]["state"])

    def truth(self) -> dict[str, Any]:
        assert self.sim is not None
        out: dict[str, Any] = self.sim.backdoor().call("truth")["truth"]
        return out

    def backdoor(self, op: str, **params: Any) -> Any:
        assert self.sim is not None
        return self.sim.backdoor().call(op, **params)

    def wait(self, done: Callable[[], bool], timeout_s: float, what: str,
             every_s: float = 0.05) -> None:
        """Poll ``done()`` until it holds; fail naming ``what`` and the supervisor's status."""
        end = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > end:
                sup = self.status("supervisor", "lifecycle")
                life = sup["lifecycle"]
                raise AssertionError(f"{self.profile}: {what} not within {timeout_s} s; "
                                     f"lifecycle {life['state']} ({life.get('reason')}); "
                                     f"{sup['supervisor']['status']}")
            time.sleep(every_s)

    def wait_state(self, state: str, timeout_s: float = 30.0, leave_first: str | None = None
                   ) -> None:
        """Wait for the supervisor state ``state`` (after leaving ``leave_first``, if given:
        a request takes effect at the next step, so the old state may still be reported)."""
        if leave_first is not None:
            with contextlib.suppress(AssertionError):
                self.wait(lambda: self.state() != leave_first, 2.0, f"leaving {leave_first}")
        self.wait(lambda: self.state() == state, timeout_s, f"state {state}")

    def wait_through(self, through: str, then: str, timeout_s: float = 30.0) -> None:
        """Wait until the supervisor has been in ``through`` and is now in ``then``: a
        motion request (``rotate``, ``move_to``) is judged after the motion, not after a
        transient hold it met on the way (``holding -> fault_hold -> holding`` before the
        rotation started had passed :meth:`wait_state` with ``leave_first``, and the
        object was measured before it turned)."""
        seen: list[bool] = []

        def done() -> bool:
            state = self.state()
            if state == through:
                seen.append(True)
            return bool(seen) and state == then
        self.wait(done, timeout_s, f"{through}, then {then}")

    def starved(self) -> str | None:
        """Why the supervisor is in its safe state for a starved process, or None: every
        joint's data too old at once ("Safe state - f1_basic_1: data 0.252 s old; ...
        f4_middle: data 0.245 s old"), the daemon and simulator not scheduled for the
        supervisor's 0.25 s (its safe state by design; one joint or one bus stale is not
        this), on a machine with more runnable work than cores (1-minute load average >=
        the core count): a bus or simulator that hangs on a quiet machine looks the same
        to the daemon and is not excused."""
        sup = self.status("supervisor")["supervisor"]
        text = str(sup["status"])
        load = os.getloadavg()[0]
        cores = os.cpu_count() or 1
        if sup["detail"]["state"] != "safe" or load < cores:
            return None
        if all(f"{name}: data " in text for name in self.limits()):
            return f"{text} (load average {load:.1f} on {cores} cores)"
        return None

    def limits(self) -> dict[str, dict[str, Any]]:
        """Joint limits the daemon reports (``status`` hand.joints), by joint."""
        joints = self.status("hand")["hand"]["joints"]
        return {j["name"]: j for j in joints}

    def recording(self) -> Path:
        path = self.daemon.recording
        assert path is not None
        return path

    def commands(self) -> list[dict[str, Any]]:
        """Every ``/hand/command`` message recorded so far (files of this daemon, in order)."""
        out = []
        for path in sorted(self.record_dir.glob("*.mcap")):
            records, _complete = read_recording(path)
            out += [r.json() for r in records if r.topic == "/hand/command"]
        return out

    def stop(self) -> None:
        for c in self.clients:
            with contextlib.suppress(Exception):
                c.close()
        self.clients.clear()
        with contextlib.suppress(Exception):
            self.daemon.stop()
        if self.sim is not None:
            with contextlib.suppress(Exception):
                self.sim.stop()


def start_rig(profile: str, tmp: Path, hil_target: Any, *, faults: str | None = None,
              daemon_args: tuple[str, ...] = (), profile_window: bool = False
              ) -> ProfileRig:
    """Start the simulated hand (unless its bus is real) and the daemon, active.

    ``profile_window``: the daemon keeps the profile's own reply window against the
    simulator too (not :data:`SIM_HOST_LATENCY_MS`): on a lossy bus every lost byte
    costs a whole reply window and the resync after it, and with 20 ms a streak of
    losses kept every read from getting through for the supervisor's 0.25 s (measured
    on srrs with 1 % dropped bytes: longest gap between good reads 222 ms with a 20 ms
    window, 65 ms with the profile's 2 ms)."""
    kind, bus = KIND[profile]
    sim = None
    tmp.mkdir(parents=True, exist_ok=True)
    daemon_profile: str | Path = profile
    if hil_target.is_real(kind):
        endpoints: dict[str, str] = {bus: str(hil_target.real(kind))}
    else:
        # as handctl demo runs it: the simulator (the devices' microcontrollers) under
        # SCHED_FIFO one below the daemon's loop (docs/daemon.md, "Real-time scheduling")
        sim = SimulatedHandProcess.start(profile, faults=faults, ready_timeout_s=60.0,
                                         rt_priority=DEFAULT_RT_PRIORITY - 1)
        endpoints = sim.endpoints.buses
        daemon_profile = profile if profile_window else simulator_profile(profile, tmp)
    record = tmp / f"{profile}-rec"
    try:
        daemon = DaemonProcess.start(daemon_profile, endpoints,
                                     socket=tmp / f"{profile}.sock", record_dir=record,
                                     extra_args=("--flush", "0.2", *daemon_args),
                                     ready_timeout_s=90.0, launches=3)
    except BaseException:
        if sim is not None:
            sim.stop()
        raise
    return ProfileRig(profile, daemon, sim, record,
                      how={"tmp": tmp, "hil_target": hil_target,
                           "kw": {"faults": faults, "daemon_args": daemon_args}})


@contextlib.contextmanager
def running(profile: str, tmp: Path, hil_target: Any, **kw: Any) -> Iterator[ProfileRig]:
    rig = start_rig(profile, tmp, hil_target, **kw)
    try:
        yield rig
    finally:
        rig.stop()


def start_grasp(rig: ProfileRig) -> None:
    """Request the profile's grasp and wait until the hand has left ``idle``."""
    rig.wait(lambda: rig.state() == "idle", 20.0, "idle before the grasp")
    for _attempt in range(3):
        # an accepted request is dropped if the hand is in a (transient) hold when it
        # would apply (supervisor/shared.py: "grasp dropped: the hand moved on"); a user's
        # program sees the hand still idle and asks again
        rig.request("grasp", {})
        with contextlib.suppress(AssertionError):
            rig.wait(lambda: rig.state() != "idle", 3.0, "the grasp starting")
            return
    rig.wait(lambda: rig.state() != "idle", 0.0, "the grasp starting (asked 3 times)")


def grasp(rig: ProfileRig, timeout_s: float = 40.0) -> None:
    """Request the profile's grasp and wait until it holds."""
    start_grasp(rig)
    rig.wait_state("holding", timeout_s)


def release(rig: ProfileRig, timeout_s: float = 30.0) -> None:
    rig.request("release", {})
    rig.wait_state("idle", timeout_s, leave_first="holding")


def outside_limits(commands: list[dict[str, Any]], limits: dict[str, dict[str, Any]]
                   ) -> list[str]:
    """Every recorded setpoint value outside its joint's limits (empty: none)."""
    bad = []
    for msg in commands:
        for joint, sp in (msg.get("setpoints") or {}).items():
            lim = limits[joint]
            pos, eff = sp.get("position"), sp.get("effort")
            if pos is not None and not (math.isfinite(pos)
                                        and lim["lower"] - 1e-9 <= pos <= lim["upper"] + 1e-9):
                bad.append(f"cycle {msg.get('cycle')}: {joint} position {pos}")
            if eff is not None:
                cap = lim.get("effort_limit")
                if cap is None or not (math.isfinite(eff) and abs(eff) <= cap + 1e-9):
                    bad.append(f"cycle {msg.get('cycle')}: {joint} effort {eff}")
    return bad


def toml_limits_rad(profile: str) -> dict[str, tuple[float, float]]:
    """The Dynamixel profiles' joint limits read straight from the TOML (deg -> rad): an
    independent statement of the limits the daemon reports."""
    data = tomllib.loads(resolve_profile(profile).read_text())
    return {n: (math.radians(j["lower_deg"]), math.radians(j["upper_deg"]))
            for n, j in data["joint"].items() if "lower_deg" in j}


def kill_hard(rig: ProfileRig) -> int | None:
    """``kill -9`` the daemon; returns its exit status."""
    return rig.daemon.stop(signal.SIGKILL, timeout_s=10.0)


__all__ = ["E2E", "KIND", "LOSSY", "LOSSY_HARSH", "OPT_IN", "PROFILES", "ApiError", "ProfileRig",
           "grasp", "kill_hard", "outside_limits", "release", "running", "start_grasp",
           "start_rig", "toml_limits_rad"]
