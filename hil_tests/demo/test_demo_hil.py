"""``handctl demo`` end to end, as a user runs it: a subprocess that starts the simulated
hand and the daemon as its own children, runs grasp -> manipulate -> release through the
API and reports.

Checked from the outside: exit status 0, the summary's achieved pose within the
tolerance the summary states (the comparison is recomputed here from the planned and
achieved numbers, not taken from its ``ok``), the plot and the MCAP recording exist and
the recording reads back with the ``mcap`` reader (every topic the daemon writes, the
grasp's transitions in ``/supervisor/events``), and no child process is left behind.

The demo always runs its own simulator (it reads the ground truth through the
backdoor), so these tests are skipped when the hand's bus kind is real hardware. The
wall-time bound (90 s against the demo's stated one minute) is generous because the
2-core CI machine is shared; the demo's own phase timeouts are what make it fail on a
stalled hand. On a machine so loaded that the simulator process is not scheduled for
a quarter of a second, the supervisor's stale-feedback rule (safe state after 0.25 s)
ends the run and the test fails with that reason: that is the hand's safety rule at
work, reported, not hidden here.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation


def _handctl(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "handctl.cli", *args], capture_output=True,
                          text=True, timeout=timeout_s, env={**os.environ,
                                                             "PYTHONUNBUFFERED": "1"})


def _children_of(pid_marker: str) -> list[str]:
    """Processes whose command line names this test's output directory (the daemon's
    --record and nothing else carries it)."""
    out = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout
    return [line for line in out.splitlines() if pid_marker in line and "ps -eo" not in line]


def _run_demo(profile: str, out: Path) -> dict:
    return _run_demo_args(profile, out)


def _run_demo_args(profile: str, out: Path, *extra: str) -> dict:
    t0 = time.monotonic()
    proc = _handctl("demo", "--profile", profile, "--out", str(out), "--json", *extra)
    wall = time.monotonic() - t0
    assert proc.returncode == 0, f"exit {proc.returncode}: {proc.stderr[-1500:]}"
    assert wall < 90.0, f"the demo took {wall:.0f} s"
    summary = json.loads(proc.stdout)
    assert summary == json.loads((out / "summary.json").read_text())
    assert not _children_of(str(out)), "a child of the demo is still running"
    return summary


def _check_outputs(summary: dict, topics: set[str]) -> None:
    plot = Path(summary["files"]["plot"])
    assert plot.stat().st_size > 10_000 and plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    recording = Path(summary["files"]["recording (MCAP)"])
    seen: dict[str, int] = {}
    transitions = []
    with recording.open("rb") as fh:
        reader = make_reader(fh)
        assert reader.get_summary() is not None  # the daemon finished the file on SIGTERM
        for _schema, channel, message in reader.iter_messages():
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            if channel.topic == "/supervisor/events":
                ev = json.loads(message.data)
                if ev.get("kind") == "transition":
                    transitions.append((ev.get("from"), ev.get("to")))
    assert topics <= set(seen), seen
    assert seen["/hand/state"] > 100
    assert ("checking", "holding") in transitions or ("settling", "holding") in transitions
    assert transitions[-1][1] == "idle"  # released


def _within(comparison: dict) -> None:
    for key, tolerance in comparison["tolerance"].items():
        assert abs(comparison["error"][key]) <= tolerance, comparison


@pytest.mark.backdoor("dynamixel")
def test_ruth_demo_grasps_moves_and_releases(tmp_path: Path) -> None:
    summary = _run_demo("ruth", tmp_path / "ruth")
    assert summary["ok"] and [p["name"] for p in summary["phases"]] == \
        ["grasp", "manipulate", "release"]
    move = next(p for p in summary["phases"] if p["name"] == "manipulate")
    planned = move["reply"]["planned_pose"]
    obj = next(c for c in summary["comparisons"] if c["what"].startswith("object pose"))
    assert obj["planned"]["pose"] == planned
    x, y, yaw = obj["achieved"]["pose"]
    # recomputed from the numbers: the summary's own error is not trusted
    assert math.hypot(x - planned[0], y - planned[1]) <= obj["tolerance"]["position_mm"]
    assert abs(yaw - planned[2]) <= obj["tolerance"]["angle_deg"]
    # ... and the object really moved (5 mm and 5° asked)
    x0, y0, yaw0 = obj["achieved"]["before"]
    assert math.hypot(x - x0, y - y0) > 3.0 and yaw - yaw0 < -3.0
    truth = summary["truth"]["manipulated"]["object"]
    assert not truth["dropped"]
    loop = summary["loop"]
    assert loop["rate_hz"] == 200.0 and loop["cycles"] > 100
    _check_outputs(summary, {"/hand/state", "/hand/command", "/supervisor/events",
                             "/daemon/lifecycle", "/bus/dxl/raw"})


@pytest.mark.backdoor("dynamixel")
def test_srrs_demo_grasps_rotates_and_releases(tmp_path: Path) -> None:
    summary = _run_demo("srrs", tmp_path / "srrs")
    assert summary["ok"] and [p["name"] for p in summary["phases"]] == \
        ["grasp", "manipulate", "release"]
    turn = summary["comparisons"][0]
    axis = np.asarray(turn["planned"]["axis"], dtype=float)
    # recomputed from the world's rotations before and after (not the summary's error)
    r0 = np.asarray(summary["truth"]["grasped"]["object"]["rotation"], dtype=float)
    r1 = np.asarray(summary["truth"]["manipulated"]["object"]["rotation"], dtype=float)
    rotvec = Rotation.from_matrix(r1 @ r0.T).as_rotvec()
    about_axis = math.degrees(float(rotvec @ axis))
    assert abs(about_axis - turn["planned"]["angle_deg"]) <= turn["tolerance"]["angle_deg"]
    assert summary["truth"]["manipulated"]["object"]["phase"] != "dropped"
    _check_outputs(summary, {"/hand/state", "/hand/command", "/supervisor/events",
                             "/daemon/lifecycle", "/bus/dxl/raw"})


@pytest.mark.backdoor("maestro")
def test_heidari_demo_is_open_loop_and_says_so(tmp_path: Path) -> None:
    summary = _run_demo("heidari", tmp_path / "heidari")
    assert summary["ok"]
    assert any("no feedback" in note for note in summary["notes"])
    grasp = summary["comparisons"][0]
    assert grasp["planned"]["encloses"] is True and grasp["achieved"]["encloses"] is True
    _within(grasp)
    # the world says the tendons pulled while held, and nothing after the release
    assert summary["truth"]["grasped"]["thumb_tension_n"] > 0.5
    assert summary["truth"]["released"]["encloses"] is False
    _check_outputs(summary, {"/hand/state", "/hand/command", "/supervisor/events"})


@pytest.mark.backdoor("dynamixel")
def test_a_servo_that_starts_overloaded_is_recovered_and_reported(tmp_path: Path) -> None:
    """``--faults overheat=tendon`` (in the servo's Shutdown mask; an Overload is not, the
    hands take it off so a held current-limited grasp keeps torque): the tendon servo
    refuses torque until a reboot, so
    activation fails; the program recovers it (reboot, settings restored), activates
    again, runs the whole sequence, and the summary says what happened and how."""
    summary = _run_demo_args("ruth", tmp_path / "ruth-overheat", "--faults", "overheat=tendon")
    assert summary["ok"]
    note = next(n for n in summary["notes"] if n.startswith("activation failed"))
    assert "servo 3" in note and "overheating" in note
    # the emergency stop that puts the hand in fault for `recover`, and the reboot after it
    fault = next(f for f in summary["faults"] if f["state"] == "daemon fault")
    assert "tendon" in fault["handled"] and "rebooted (overheating)" in fault["handled"]
    assert summary["lifecycle"] == "active"
    assert [p["name"] for p in summary["phases"]] == ["grasp", "manipulate", "release"]
