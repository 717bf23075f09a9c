"""Fixtures for the daemon's HIL tests: the real daemon (loop, owner threads, API
server, telemetry) over three Dynamixel servos, simulated by default.

On the simulator the servos are an in-process ``SimulatedDynamixelBus`` on a
pty, so a test can read the ground truth (goal positions, torque) directly;
with ``--hil-port`` the daemon drives the real bus and ground-truth tests are
skipped (``@pytest.mark.backdoor("dynamixel")``).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from daemon_rig import IDS, RIG_MODULE, profile_file, rig_daemon_cmd

from handctl.daemon.client import DaemonClient
from handctl.daemon.service import Daemon, DaemonConfig
from handctl.daemon.telemetry import TelemetrySettings
from handctl.drivers.dynamixel import DynamixelBus
from handctl.simlaunch import SimulatorProcess


@dataclass
class DaemonRig:
    """A running daemon and what is behind it."""

    daemon: Daemon
    socket: Path
    record_dir: Path
    sim: Any | None
    clients: list[DaemonClient] = field(default_factory=list)

    def client(self) -> DaemonClient:
        c = DaemonClient(self.socket, timeout_s=10.0)
        self.clients.append(c)
        return c

    def goals(self) -> dict[int, int]:
        """Goal Position (raw) of every servo, from the simulator's truth."""
        assert self.sim is not None
        return {i: self.sim.servos[i].read_item("Goal Position") for i in IDS}

    def torque(self) -> dict[int, bool]:
        assert self.sim is not None
        return {i: self.sim.servos[i].torque_on for i in IDS}


@pytest.fixture
def make_daemon(hil_target: Any, tmp_path: Path) -> Iterator[Any]:
    """Factory: ``make_daemon(activate=True, faults="", loop={...})`` -> DaemonRig."""
    made: list[DaemonRig] = []
    sims: list[Any] = []
    # As `handctl daemon` and `python -m firmware_sim` do: the loop, the bus threads and
    # the simulator's pty threads all need the GIL within a fraction of a millisecond.
    old_switch = sys.getswitchinterval()
    sys.setswitchinterval(0.0002)

    def make(*, activate: bool = True, faults: str = "", wire_timing: bool = True,
             loop: dict[str, Any] | None = None, flush_s: float = 0.2) -> DaemonRig:
        sim = None
        if hil_target.is_real("dynamixel"):
            endpoint = hil_target.real("dynamixel")
        else:
            from firmware_sim.devices.dynamixel import SimulatedDynamixelBus

            sim = SimulatedDynamixelBus(model="XM430-W350", ids=list(IDS), baud=1_000_000,
                                        wire_timing=wire_timing, faults=faults)
            sims.append(sim)
            endpoint = sim.path
        n = len(made)
        config = DaemonConfig(profile=profile_file(tmp_path), socket=tmp_path / f"d{n}.sock",
                              endpoints={"dynamixel": endpoint},
                              record=TelemetrySettings(tmp_path / f"rec{n}", flush_s=flush_s),
                              activate=activate, supervisor="daemon_rig:JointSupervisor",
                              loop=loop or {})
        daemon = Daemon(config, module=RIG_MODULE, name="rig")  # type: ignore[arg-type]
        daemon.start()
        rig = DaemonRig(daemon, config.socket, tmp_path / f"rec{n}", sim)
        made.append(rig)
        return rig

    try:
        yield make
    finally:
        for rig in made:
            with contextlib.suppress(Exception):
                for c in rig.clients:
                    c.close()
                rig.daemon.shutdown("test over")
        for sim in sims:
            sim.close()
        sys.setswitchinterval(old_switch)


@pytest.fixture
def rig(make_daemon: Any) -> DaemonRig:
    """A daemon, active, over three servos."""
    return make_daemon()



@dataclass
class DaemonProcess:
    """``handctl daemon`` over the rig in its own process, the simulator in another."""

    proc: subprocess.Popen[str]
    ready: dict[str, Any]
    socket: Path
    endpoint: str
    sim: Any | None
    stderr_path: Path
    clients: list[DaemonClient] = field(default_factory=list)

    def client(self, timeout_s: float = 10.0) -> DaemonClient:
        c = DaemonClient(self.socket, timeout_s=timeout_s)
        self.clients.append(c)
        return c

    @property
    def recording(self) -> Path:
        return Path(self.ready["recording"])

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 20.0) -> int:
        """Signal the daemon and wait for it; returns its exit status."""
        for c in self.clients:
            c.close()
        self.clients.clear()
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        return self.proc.wait(timeout_s)

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def bus_truth(self) -> DynamixelBus:
        """The servos reached through their port by the test, once the daemon let go."""
        return DynamixelBus(self.endpoint, 1_000_000, 2, host_latency_s=0.05, retries=2)


@pytest.fixture
def make_daemon_process(hil_target: Any, tmp_path: Path) -> Iterator[Any]:
    """Factory: ``make_daemon_process(activate=True, args=[...], env={...})``."""
    started: list[DaemonProcess] = []
    sims: list[SimulatorProcess] = []

    def make(*, activate: bool = True, args: list[str] | None = None,
             env: dict[str, str] | None = None, sim_args: list[str] | None = None
             ) -> DaemonProcess:
        sim = None
        if hil_target.is_real("dynamixel"):
            endpoint = hil_target.real("dynamixel")
        else:
            sim = SimulatorProcess(["dynamixel", "--ids", "1-3", "--baud", "1000000",
                                    *(sim_args or [])])
            sim.start()
            sims.append(sim)
            endpoint = sim.endpoints["dynamixel"]
        n = len(started)
        sock = tmp_path / f"p{n}.sock"
        cmd = rig_daemon_cmd("--profile", str(profile_file(tmp_path)), "--endpoints",
                             json.dumps({"dynamixel": endpoint}), "--socket", str(sock),
                             "--record", str(tmp_path / f"prec{n}"), "--log-format", "json",
                             *(["--activate"] if activate else []), *(args or []))
        err_path = tmp_path / f"p{n}.stderr"
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err_path.open("w"),
                                text=True, env={**os.environ, **(env or {})})
        assert proc.stdout is not None
        line = proc.stdout.readline()
        if not line.startswith("READY "):
            proc.wait(10)
            raise AssertionError(f"daemon did not start: {line!r}\n{err_path.read_text()}")
        dp = DaemonProcess(proc, json.loads(line[len("READY "):]), sock, endpoint, sim,
                           err_path)
        started.append(dp)
        return dp

    try:
        yield make
    finally:
        for dp in started:
            with contextlib.suppress(Exception):
                if dp.proc.poll() is None:
                    dp.stop(signal.SIGKILL)
                if dp.proc.stdout is not None:
                    dp.proc.stdout.close()
        for sim in sims:
            sim.stop()


@pytest.fixture(autouse=True)
def no_tap_left_behind() -> Iterator[None]:
    """Every in-process daemon detaches its raw-traffic tap when it stops (a tap left
    attached would record every later test's bus traffic)."""
    from handctl.transports import tap

    yield
    assert tap.sink is None, "a daemon's raw-traffic tap is still attached"
