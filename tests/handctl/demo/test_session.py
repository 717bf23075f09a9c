"""The demo's child processes, for real: READY lines, a child that dies, clean stops."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from handctl.children import ChildFailed, ReadyChild, parse_ready
from handctl.demo.session import DaemonProcess, HandEndpoints, SimulatedHandProcess


def test_parse_ready_takes_the_object_and_refuses_anything_else() -> None:
    assert parse_ready('READY {"dxl": "serial:/dev/pts/3"}\n') == {"dxl": "serial:/dev/pts/3"}
    for bad in ("", "hello", "READY [1, 2]", "READY {not json"):
        with pytest.raises(ValueError):
            parse_ready(bad)


def test_endpoints_split_the_backdoor_from_the_buses() -> None:
    ep = HandEndpoints.from_ready({"can": "slcan:/dev/pts/4", "loadcell": "tcp://127.0.0.1:5",
                                   "backdoor": "unix:/tmp/b.sock"})
    assert ep.buses == {"can": "slcan:/dev/pts/4", "loadcell": "tcp://127.0.0.1:5"}
    assert ep.backdoor == "unix:/tmp/b.sock" and "backdoor" not in ep.json()


def test_a_simulator_that_refuses_its_options_is_one_line_with_its_stderr() -> None:
    with pytest.raises(ChildFailed) as info:
        SimulatedHandProcess.start("ruth", object_spec="pyramid:r=3mm")
    message = str(info.value)
    assert "\n" not in message and message.startswith("simulator: exited with status 2")
    assert "pyramid" in message  # the simulator's own one-line reason, from its stderr


def test_a_child_that_prints_no_ready_is_stopped_and_reported() -> None:
    child = ReadyChild("sleeper", [sys.executable, "-c", "import time; time.sleep(30)"])
    with pytest.raises(ChildFailed, match=r"did not announce READY within 0\.5 s"):
        child.start(ready_timeout_s=0.5)
    assert not child.alive


def test_a_child_dies_with_its_parent(tmp_path: Path) -> None:
    """PR_SET_PDEATHSIG: the parent killed with SIGKILL takes its child with it."""
    script = tmp_path / "parent.py"
    script.write_text(
        "import sys, time\n"
        "from handctl.children import ReadyChild\n"
        "c = ReadyChild('c', [sys.executable, '-c', "
        "'import time; print(\"READY {}\", flush=True); time.sleep(60)'])\n"
        "c.start()\n"
        "print(c.pid, flush=True)\n"
        "time.sleep(60)\n")
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    assert parent.stdout is not None
    child_pid = int(parent.stdout.readline())
    parent.kill()
    parent.wait(10)
    parent.stdout.close()
    for _ in range(100):
        try:
            os.kill(child_pid, 0)
        except ProcessLookupError:
            return
        # a zombie until init reaps it counts as gone
        with open(f"/proc/{child_pid}/stat") as fh:
            if fh.read().split()[2] == "Z":
                return
        import time

        time.sleep(0.05)
    os.kill(child_pid, signal.SIGKILL)
    pytest.fail("the child outlived its killed parent")


def test_hand_and_daemon_up_status_and_down(tmp_path: Path) -> None:
    with SimulatedHandProcess.start("ruth") as sim, \
            DaemonProcess.start("ruth", sim.endpoints, tmp_path / "d.sock",
                                tmp_path / "rec") as daemon:
        assert set(sim.endpoints.buses) == {"dxl"}
        # READY comes before the activation through the API (with its retry)
        assert daemon.ready["hand"] == "ruth" and daemon.ready["state"] == "inactive"
        status = daemon.client().call("status", {"sections": ["lifecycle", "hand"]})
        assert status["lifecycle"]["state"] == "active"
        assert status["hand"]["endpoints"] == sim.endpoints.buses
        assert sim.backdoor().call("hand")["hand"] == "ruth"
        sim_pid, daemon_pid = sim.child.pid, daemon.child.pid
    assert daemon.child.proc is not None and daemon.child.proc.returncode == 0
    assert not sim.alive and not daemon.alive
    for pid in (sim_pid, daemon_pid):
        assert pid is not None
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert daemon.recording is not None and daemon.recording.exists()


def test_a_daemon_without_its_hand_is_one_line_with_its_stderr(tmp_path: Path) -> None:
    with pytest.raises(ChildFailed) as info:
        DaemonProcess.start("ruth", {"dxl": f"serial:{tmp_path}/no-such-port"},
                            tmp_path / "d.sock", None)
    message = str(info.value)
    assert message.startswith("daemon: exited with status 1") and "no-such-port" in message
