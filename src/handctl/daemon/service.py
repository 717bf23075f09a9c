"""The daemon as one object: profile -> hand -> loop, API server, telemetry, systemd.

Start-up order, each step before the next: load and validate the profile
(a bad file is a :class:`~handctl.errors.ConfigError`); build the hand (opens
every bus); start telemetry; start the loop thread and ``configure``
(devices verified, state read -> ``inactive``); bind the API socket; tell
systemd ``READY=1``; ``activate`` if asked. Any failure undoes what was done
and raises, so ``handctl daemon`` exits with one line saying why.

Shutdown (SIGTERM, SIGINT, or :meth:`Daemon.shutdown`): ``STOPPING=1``, the
loop puts every bus in the profile's safe state and closes it, the API
socket is removed, the recording is finished (summary and footer written).

The supervisor for a hand is ``handctl.supervisor.build(hand)`` for a hand listed
in ``handctl.supervisor.SUPERVISORS``, or given as ``supervisor="module:callable"``
(the callable taking the :class:`~handctl.hands.base.Hand`).
"""

from __future__ import annotations

import importlib
import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from handctl.config import load_toml
from handctl.daemon.lifecycle import State
from handctl.daemon.loop import ControlLoop
from handctl.daemon.methods import Dispatcher
from handctl.daemon.realtime import DEFAULT_PRIORITY as DEFAULT_RT_PRIORITY
from handctl.daemon.rpc import RpcError
from handctl.daemon.sdnotify import Notifier
from handctl.daemon.server import ApiServer
from handctl.daemon.settings import LoopSettings
from handctl.daemon.telemetry import Telemetry, TelemetrySettings
from handctl.errors import ConfigError, HandctlError
from handctl.hands.base import HANDS, Hand, HandModule, hand_module
from handctl.supervisor.api import Supervisor

log = logging.getLogger(__name__)

SupervisorFactory = Callable[[Hand], Supervisor]


@dataclass
class DaemonConfig:
    """Everything ``handctl daemon`` was told."""

    profile: Path
    socket: Path
    endpoints: dict[str, str] = field(default_factory=dict)
    record: TelemetrySettings = field(default_factory=lambda: TelemetrySettings(None))
    activate: bool = False
    #: None: the profile's loop rate
    rate_hz: float | None = None
    #: SCHED_FIFO priority of the loop and bus owner threads (0: normal scheduler)
    rt_priority: int = DEFAULT_RT_PRIORITY
    device_watchdog_s: float = 0.25
    stale_fault_s: float = 0.5
    supervisor: str | None = None
    #: per-client output bound of the API server (see handctl.daemon.server)
    client_buffer_bytes: int = 256 * 1024
    #: overrides of :class:`LoopSettings` fields (tests, benchmarks)
    loop: dict[str, Any] = field(default_factory=dict)
    #: the zenoh fleet bridge (``handctl.fleet.bridge.ZenohSpec``), or None
    zenoh: Any = None


def hand_name(profile: Path) -> str:
    """The hand a profile is for: its ``name`` key (older profiles: ``profile``), else
    its file name."""
    data = load_toml(profile)
    for key in ("name", "profile"):
        value = data.get(key)
        if isinstance(value, str):
            if value not in HANDS:
                raise ConfigError(str(profile), key, f"unknown hand {value!r}; known: "
                                                     f"{', '.join(HANDS)}")
            return value
    if profile.stem in HANDS:
        return profile.stem
    raise ConfigError(str(profile), "profile", f"names no hand; add profile = \"NAME\" "
                                               f"with NAME one of {', '.join(HANDS)}")


def feedback_age(profile: Path) -> float | None:
    """The profile's ``max_feedback_age_s`` (None: the loop's default of three periods)."""
    data = load_toml(profile)
    value = data.get("max_feedback_age_s")
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            0.0 < value <= 1.0):
        raise ConfigError(str(profile), "max_feedback_age_s", f"{value!r} outside (0, 1] s")
    return float(value)


def profile_ports(profile: Path) -> dict[str, str]:
    """Endpoint -> bus name from the profile's ``[bus.NAME]`` tables (raw-traffic channels)."""
    buses = load_toml(profile).get("bus")
    if not isinstance(buses, dict):
        return {}
    return {b["endpoint"]: name for name, b in buses.items()
            if isinstance(b, dict) and isinstance(b.get("endpoint"), str)}


def load_callable(spec: str, what: str) -> Callable[..., Any]:
    """``"package.module:function"`` -> the function (ConfigError naming ``what``)."""
    module, sep, name = spec.partition(":")
    if not sep or not module or not name:
        raise ConfigError(what, "", f"expected MODULE:CALLABLE, got {spec!r}")
    try:
        obj = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(what, "", f"cannot load {spec!r}: {exc}") from None
    if not callable(obj):
        raise ConfigError(what, "", f"{spec!r} is not callable")
    return obj


def find_supervisor(name: str, spec: str | None) -> SupervisorFactory:
    """The supervisor factory for hand ``name``: ``spec`` (``"module:callable"``) when
    given, else ``handctl.supervisor.build`` for a hand listed in
    ``handctl.supervisor.SUPERVISORS`` (ConfigError naming the hand otherwise)."""
    if spec is not None:
        return load_callable(spec, "--supervisor")
    package = importlib.import_module("handctl.supervisor")
    registry: Mapping[str, str] = getattr(package, "SUPERVISORS", {})
    if name not in registry:
        raise ConfigError("--supervisor", "", f"no supervisor is registered for hand "
                          f"{name!r} (handctl.supervisor.SUPERVISORS); give one as "
                          "--supervisor MODULE:CALLABLE")
    build = getattr(package, "build", None)
    if callable(build):
        factory: SupervisorFactory = build  # picks the sequence by hand.name
        return factory
    return load_callable(registry[name], "--supervisor")


class Daemon:
    """See the module docstring."""

    def __init__(self, config: DaemonConfig, *, module: HandModule | None = None,
                 name: str | None = None) -> None:
        self.config = config
        # ``module``: a hand module not in the registry (a lab's own hand, the test rig)
        self.name = name or (hand_name(config.profile) if module is None else "hand")
        self.supervisor_factory = find_supervisor(self.name, config.supervisor)
        if module is None:
            try:
                module = hand_module(self.name)
            except ImportError as exc:
                raise ConfigError(str(config.profile), "name", f"hand {self.name!r}: its "
                                  f"module cannot be imported ({exc})") from None
        self.module = module
        for fn in ("load_profile", "build"):
            if not callable(getattr(self.module, fn, None)):
                raise ConfigError(str(config.profile), "name", f"hand {self.name!r}: its "
                                  f"module has no {fn}(); the daemon cannot drive it yet")
        self.profile = self.module.load_profile(config.profile)
        self.notifier = Notifier()
        self.loop: ControlLoop | None = None
        self.server: ApiServer | None = None
        self.telemetry: Telemetry | None = None
        self.dispatcher: Dispatcher | None = None
        self.bridge: Any = None
        self._first_hand: Hand | None = None
        self.stopped = threading.Event()
        self._stop_requested = threading.Event()
        self._torn_down = False
        self._stop_reason = "shutdown"

    def _build_hand(self) -> Hand:
        """The pre-built hand the first time, a freshly opened one after (recover)."""
        if self._first_hand is not None:
            hand, self._first_hand = self._first_hand, None
            return hand
        return self.module.build(self.profile, self.config.endpoints or None)

    def start(self) -> dict[str, Any]:
        """Bring the daemon up (module docstring); returns what READY announces."""
        cfg = self.config
        self._first_hand = self.module.build(self.profile, cfg.endpoints or None)
        try:
            rate = cfg.rate_hz or self._first_hand.loop_rate_hz
            settings = replace(LoopSettings(rate_hz=rate, device_watchdog_s=cfg.device_watchdog_s,
                                            rt_priority=cfg.rt_priority,
                                            stale_fault_s=cfg.stale_fault_s,
                                            max_feedback_age_s=feedback_age(cfg.profile)),
                               **cfg.loop)
            self.telemetry = Telemetry(
                self.name, cfg.record,
                ports=profile_ports(cfg.profile) | {v: k for k, v in cfg.endpoints.items()},
                metadata={"hand": self.name, "profile": str(cfg.profile),
                          "rate_hz": f"{rate:g}"},
                attachments={cfg.profile.name: cfg.profile.read_bytes()})
            self.loop = ControlLoop(self._build_hand, self.supervisor_factory, settings,
                                    recorder=self.telemetry, watchdog=self.notifier)
            self.telemetry._stats = self.loop.stats.as_dict
            self.telemetry.start()
            self.loop.start()
            self.loop.submit("configure").result(timeout=60)
            self._first_cycle(5.0)
            self.dispatcher = Dispatcher(self.loop)
            self.dispatcher.providers.update(telemetry=self.telemetry.as_dict,
                                             systemd=self.notifier.as_dict)
            self.server = ApiServer(cfg.socket, self.dispatcher,
                                    high_water=cfg.client_buffer_bytes)
            self.dispatcher.providers["api"] = self.server.as_dict
            self.server.start()
            if cfg.zenoh is not None:
                from handctl.fleet.bridge import start_bridge

                self.bridge = start_bridge(cfg.zenoh, self.dispatcher, self.loop.board,
                                           self.name, rate)
        except BaseException:
            self._teardown("start-up failed")
            raise
        if cfg.activate:
            try:
                self.dispatcher.call("activate")
            except RpcError as exc:
                # a device that refuses activation (a servo with a latched alert) is a
                # device failure with its facts, one line for `handctl daemon`, not a
                # traceback of the API's error type
                self._teardown("activation failed")
                problems = "; ".join(str(p) for p in (exc.data or {}).get("problems", []))
                raise HandctlError(f"--activate: {exc.message}"
                                   + (f" ({problems})" if problems and problems not in
                                      exc.message else "")) from None
            except Exception:
                self._teardown("activation failed")
                raise
        state = self.loop.lifecycle.state.value
        self.notifier.ready(f"{self.name}: {state}, API on {cfg.socket}")
        ready = {"socket": str(cfg.socket), "hand": self.name, "state": state,
                 "rate_hz": rate, "recording": str(self.telemetry.path)
                 if self.telemetry.path else None}
        if self.bridge is not None:
            ready["zenoh"] = self.bridge.as_dict()["key"]
        return ready

    def _first_cycle(self, timeout_s: float) -> None:
        """Wait until the loop published a cycle with state (so ``status`` has joints)."""
        assert self.loop is not None
        deadline = time.monotonic() + timeout_s
        while self.loop.board.snapshot.state is None:
            if time.monotonic() > deadline:
                raise RuntimeError(f"the control loop ran no cycle within {timeout_s:.0f} s")
            time.sleep(0.005)

    def request_stop(self, reason: str) -> None:
        """Ask :meth:`wait` to shut down (safe from a signal handler: sets a flag)."""
        self._stop_reason = reason
        self._stop_requested.set()

    def wait(self) -> None:
        """Serve until :meth:`request_stop` (SIGTERM, SIGINT), then shut down."""
        while not self._stop_requested.wait(0.5):
            if self.loop is not None and not self.loop.alive:
                log.error("the control loop thread ended unexpectedly")
                self.request_stop("control loop ended")
        self.shutdown(self._stop_reason)

    def shutdown(self, reason: str = "shutdown") -> None:
        """Safe state, close buses, finish the recording, remove the socket."""
        if self.stopped.is_set():
            return
        self.notifier.stopping(f"{self.name}: {reason}")
        self._teardown(reason)
        self.stopped.set()

    def _teardown(self, reason: str) -> None:
        if self._torn_down:
            return
        self._torn_down = True
        if self.bridge is not None:  # first: no network request during the shutdown
            self.bridge.close()
        loop = self.loop
        if loop is not None and loop.alive:
            if loop.lifecycle.state is not State.FINALIZED:
                try:
                    loop.submit("shutdown", reason=reason).result(timeout=15)
                except Exception as exc:
                    log.error("shutdown: %s", exc)
            loop.join(5.0)
        elif self._first_hand is not None:
            self._first_hand.close()
            self._first_hand = None
        if self.server is not None:
            self.server.close()
        if self.telemetry is not None:
            self.telemetry.close()
        self.notifier.close()
        log.info("daemon stopped: %s", reason)

    def status_line(self) -> str:
        loop = self.loop
        if loop is None:
            return "starting"
        return f"{loop.lifecycle.state.value}: {loop.lifecycle.reason}"


