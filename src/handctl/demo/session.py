"""A hand session: a simulated hand and the control daemon, each as a child process.

This is how ``handctl demo`` (and HIL tests or a fleet simulation that want a
whole hand without writing their own launcher) bring a hand up::

    from handctl.demo.session import DaemonProcess, SimulatedHandProcess

    with SimulatedHandProcess.start("ruth") as sim, \\
         DaemonProcess.start("ruth", sim.endpoints, socket=tmp / "d.sock",
                             record_dir=tmp / "rec") as daemon:
        client = daemon.client()
        client.call("grasp", {})
        truth = sim.backdoor().call("truth")["truth"]

* :class:`SimulatedHandProcess` runs ``python -m firmware_sim hand --profile P``
  (``sys.executable``; handctl never imports ``firmware_sim``) and reads its
  ``READY`` line into :class:`HandEndpoints`: the bus endpoints (what the daemon
  is given) and the backdoor (ground truth and faults, for the demo's report).
* :class:`DaemonProcess` runs ``handctl daemon --profile P --endpoints ...
  --socket S --record DIR [--activate]`` as ``python -m handctl.cli daemon`` and
  reads its ``READY`` line (socket, state, recording).

**Why the daemon is a child process and not in-process** (``handctl.daemon.service``
would also do): it is exactly what a user runs (``handctl daemon``), so the demo
shows the real path, signals and exit included; and it has its own interpreter
lock: the demo's own work (JSON, plotting, reading the recording) cannot delay a
200 Hz control cycle, on 2 cores that matters. The cost is start-up time
(~1-2 s of imports), which the one-minute budget allows.

Both are context managers, and both stop on exit whatever happened, the daemon
with SIGTERM (safe state, recording finished), the simulator with SIGINT. Each
child runs in its own session and dies with its parent
(:mod:`handctl.children`), so Ctrl-C or a crash of the parent leaves no
process behind. A child that dies is reported as :class:`ChildFailed`: one line
with the last lines of its stderr.
"""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from handctl.backdoor import SimulatorBackdoor
from handctl.children import ChildFailed, ReadyChild, module_argv, parse_ready
from handctl.daemon.client import ApiError, DaemonClient
from handctl.hands.base import profile_path

__all__ = ["ChildFailed", "DaemonProcess", "HandEndpoints", "SimulatedHandProcess",
           "parse_ready", "resolve_profile"]


def resolve_profile(profile: str | Path) -> Path:
    """``"ruth"`` -> the shipped ``configs/ruth.toml``; a path stays a path (must exist)."""
    path = profile_path(str(profile))
    if not path.is_file():
        raise ChildFailed("profile", f"no such profile file {str(path)!r}")
    return path


@dataclass(frozen=True)
class HandEndpoints:
    """What a simulated hand's READY line announced.

    ``buses``: bus name (the profile's ``[bus.NAME]``) -> endpoint
    (``serial:/dev/pts/5?baud=1000000``, ``slcan:...``, ``tcp://127.0.0.1:P?unit=1``);
    ``backdoor``: ``unix:PATH`` or None; ``ready``: the whole READY object.
    """

    buses: dict[str, str]
    backdoor: str | None
    ready: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_ready(cls, ready: Mapping[str, Any]) -> HandEndpoints:
        """Split a READY object into bus endpoints and the backdoor."""
        backdoor = ready.get("backdoor")
        buses = {str(k): str(v) for k, v in ready.items() if k != "backdoor"}
        return cls(buses, str(backdoor) if backdoor else None, dict(ready))

    def json(self) -> str:
        """The bus endpoints as the JSON object ``handctl daemon --endpoints`` takes."""
        return json.dumps(self.buses)


class SimulatedHandProcess:
    """``python -m firmware_sim hand --profile P`` as a child process.

    ``object_spec`` (``sphere:r=30mm`` ...), ``faults`` (the hand-level fault spec,
    passed through unparsed), ``realism`` (``backlash,y_offset``) and
    ``wire_timing`` are the launcher's options (docs/simulated_hands.md);
    ``rt_priority`` > 0 runs the simulator's threads under ``SCHED_FIFO`` (it stands
    in for the devices' own microcontrollers).
    """

    def __init__(self, profile: str | Path, *, object_spec: str | None = None,
                 faults: str | None = None, realism: str | None = None,
                 wire_timing: bool = True, extra_args: Sequence[str] = (),
                 rt_priority: int = 0) -> None:
        self.profile = resolve_profile(profile)
        args: list[str] = ["hand", "--profile", str(self.profile)]
        if object_spec:
            args += ["--object", object_spec]
        if faults:
            args += ["--faults", faults]
        if realism:
            args += ["--realism", realism]
        if not wire_timing:
            args.append("--no-wire-timing")
        if rt_priority:
            args += ["--rt-priority", str(rt_priority)]
        args += list(extra_args)
        self.child = ReadyChild("simulator", module_argv("firmware_sim", *args))
        self._endpoints: HandEndpoints | None = None
        self._backdoor: SimulatorBackdoor | None = None

    @classmethod
    def start(cls, profile: str | Path, *, object_spec: str | None = None,
              faults: str | None = None, realism: str | None = None,
              wire_timing: bool = True, extra_args: Sequence[str] = (),
              ready_timeout_s: float = 30.0, rt_priority: int = 0) -> SimulatedHandProcess:
        """Start the simulated hand and wait for READY; returns the running process."""
        sim = cls(profile, object_spec=object_spec, faults=faults, realism=realism,
                  wire_timing=wire_timing, extra_args=extra_args, rt_priority=rt_priority)
        sim.launch(ready_timeout_s)
        return sim

    def launch(self, ready_timeout_s: float = 30.0) -> HandEndpoints:
        """Start the child (if not yet) and return its endpoints."""
        if self._endpoints is None:
            self._endpoints = HandEndpoints.from_ready(self.child.start(ready_timeout_s))
        return self._endpoints

    @property
    def endpoints(self) -> HandEndpoints:
        """The READY line's endpoints (the hand must have been started)."""
        if self._endpoints is None:
            raise ChildFailed("simulator", "not started")
        return self._endpoints

    def backdoor(self, timeout_s: float = 5.0) -> SimulatorBackdoor:
        """The simulator's backdoor (one connection, kept; closed by :meth:`stop`)."""
        if self._backdoor is None:
            if self.endpoints.backdoor is None:
                raise ChildFailed("simulator", "its READY line names no backdoor")
            self.check()
            self._backdoor = SimulatorBackdoor(self.endpoints.backdoor, timeout_s=timeout_s)
        return self._backdoor

    def check(self) -> None:
        """Raise :class:`ChildFailed` (with the stderr tail) if the simulator died."""
        self.child.check()

    @property
    def alive(self) -> bool:
        """True while the simulator runs."""
        return self.child.alive

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """Stop the simulator (SIGINT, then SIGKILL); returns its exit status."""
        if self._backdoor is not None:
            self._backdoor.close()
            self._backdoor = None
        return self.child.stop(signal.SIGINT, timeout_s)

    def __enter__(self) -> SimulatedHandProcess:
        self.launch()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class DaemonProcess:
    """``handctl daemon`` for one hand as a child process (see the module docstring)."""

    def __init__(self, profile: str | Path, endpoints: HandEndpoints | Mapping[str, str],
                 socket: Path, record_dir: Path | None, extra_args: Sequence[str] = (),
                 *, activate: bool = True) -> None:
        self.profile = resolve_profile(profile)
        self.socket = Path(socket)
        buses = endpoints.buses if isinstance(endpoints, HandEndpoints) else \
            {k: v for k, v in endpoints.items() if k != "backdoor"}
        args: list[str] = ["daemon", "--profile", str(self.profile),
                           "--endpoints", json.dumps(buses), "--socket", str(self.socket),
                           "--log-format", "json"]
        args += ["--record", str(record_dir)] if record_dir is not None else ["--no-record"]
        if activate:  # only for launch() alone; start() activates through the API
            args.append("--activate")
        args += list(extra_args)
        self.child = ReadyChild("daemon", module_argv("handctl.cli", *args))
        self._clients: list[DaemonClient] = []

    @classmethod
    def start(cls, profile: str | Path, endpoints: HandEndpoints | Mapping[str, str],
              socket: Path, record_dir: Path | None, extra_args: Sequence[str] = (),
              *, activate: bool = True, ready_timeout_s: float = 30.0,
              launches: int = 1) -> DaemonProcess:
        """Start the daemon and wait for its READY line (hand configured), then, when
        ``activate``, :meth:`activate` it (through the API, with a retry after a
        timeout); returns the running process. :meth:`client` talks to it.

        ``launches`` > 1: a daemon that fails to come up (on a loaded machine one write
        of the configuration or activation may miss its reply window and the daemon
        refuses to start) is started again, 1 s later, up to that many times in all."""
        for attempt in range(1, launches + 1):
            daemon = cls(profile, endpoints, socket, record_dir, extra_args, activate=False)
            try:
                daemon.launch(ready_timeout_s)
                if activate:
                    daemon.activate()
                return daemon
            except ChildFailed:
                daemon.stop()
                if attempt == launches:
                    raise
                time.sleep(1.0)
            except BaseException:
                daemon.stop()
                raise
        raise AssertionError("unreachable")

    def activate(self, attempts: int = 3) -> dict[str, Any]:
        """``activate`` through the API; a device that did not answer in time (one reply
        lost on a loaded bus during enable) is tried again, up to ``attempts`` times.
        Any other refusal, or the last timeout, raises :class:`ChildFailed` naming it.
        Returns the ``activate`` result."""
        with DaemonClient(self.socket, timeout_s=15.0) as client:
            for attempt in range(1, attempts + 1):
                try:
                    result: dict[str, Any] = client.call("activate")
                    return result
                except ApiError as exc:
                    if exc.code != -32001 or "Timeout" not in str(exc) or attempt == attempts:
                        raise ChildFailed("daemon", f"activate failed: {exc}") from None
        raise AssertionError("unreachable")

    def launch(self, ready_timeout_s: float = 30.0) -> dict[str, Any]:
        """Start the child (if not yet); returns its READY object."""
        if not self.child.ready:
            self.child.start(ready_timeout_s)
        return self.child.ready

    @property
    def ready(self) -> dict[str, Any]:
        """The daemon's READY object (``socket``, ``hand``, ``state``, ``rate_hz``,
        ``recording``), as printed at start-up: ``state`` is the one before
        :meth:`activate` (ask ``status`` for the present one)."""
        return self.child.ready

    @property
    def recording(self) -> Path | None:
        """The MCAP file being written (None without ``record_dir``)."""
        value = self.child.ready.get("recording")
        return Path(value) if value else None

    def client(self, timeout_s: float = 10.0) -> DaemonClient:
        """A new API connection (closed by :meth:`stop`)."""
        self.check()
        c = DaemonClient(self.socket, timeout_s=timeout_s)
        self._clients.append(c)
        return c

    def check(self) -> None:
        """Raise :class:`ChildFailed` (with the stderr tail) if the daemon died."""
        self.child.check()

    @property
    def alive(self) -> bool:
        """True while the daemon runs."""
        return self.child.alive

    @property
    def pid(self) -> int:
        """The daemon's process id (once launched)."""
        pid = self.child.pid
        if pid is None:
            raise ChildFailed("daemon", "not started")
        return pid

    def send_signal(self, signum: int) -> None:
        """Send ``signum`` to the daemon while it runs (tests: SIGSTOP, SIGKILL)."""
        if self.child.alive and self.child.proc is not None:
            self.child.proc.send_signal(signum)

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 20.0) -> int | None:
        """Close the clients, signal the daemon (SIGTERM: safe state, recording
        finished), wait, SIGKILL if it does not exit; returns its exit status. A
        daemon a test froze (SIGSTOP) is continued first, so it can stop cleanly."""
        for c in self._clients:
            c.close()
        self._clients.clear()
        self.send_signal(signal.SIGCONT)
        return self.child.stop(sig, timeout_s)

    def __enter__(self) -> DaemonProcess:
        self.launch()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
