"""Benchmark the control daemon on this machine; prints one JSON object.

    .venv/bin/python tools/bench_daemon.py [--seconds 20] [--rate 200] [--estops 20]

Setup: three XM430-W350 servos simulated with honest wire timing at 1 Mbps
(``python -m firmware_sim dynamixel`` in its own process, its truth read through
its backdoor socket), the daemon in a second process (``handctl daemon`` over the HIL rig hand of
``hil_tests/daemon_rig.py``: one Dynamixel bus, three position joints, the
joint-level test supervisor; until the hand modules are on main), recording
telemetry as in use. Figures:

(a) ``loop``: the loop at ``--rate`` for ``--seconds`` while the joints move back
    and forth: cycles run, deadline-miss fraction (cycles whose work ended after
    their period), skipped slots, start lateness p50/p99/max, per-stage mean
    execution times. Lateness and misses come from every cycle's record in the
    MCAP file (exact, not the status histogram). ``cpu``: the daemon process's
    CPU time over the phase as a fraction of one core.
(b) ``status_rtt_ms``: round trip of ``status`` (all sections, and lifecycle
    only) over the Unix socket from a client in another process, p50/p99/max.
(c) ``slow_subscriber``: the loop's miss fraction and lateness in windows with and
    without a client that subscribes to everything at the fastest rate and never
    reads (alternating windows, so machine load drifts affect both alike).
(d) ``estop_ms``: from just before ``emergency_stop`` is sent to the moment the
    simulator's servos all report torque off (the rig's safe state), polled
    through the simulator's backdoor as fast as it answers (``poll_ms`` is that
    resolution), repeated ``--estops`` times; next to the daemon's own figure for
    its safe-stop transaction and the API reply time.

``machine``: load averages before and after. The machine is shared: figures
measured while other work runs are noisy and say so through ``load``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from handctl.backdoor import SimulatorBackdoor
from handctl.daemon.client import DaemonClient
from handctl.daemon.telemetry import messages
from handctl.simlaunch import SimulatorProcess

ROOT = Path(__file__).resolve().parents[1]
RIG_DAEMON = ROOT / "hil_tests" / "daemon" / "rig_daemon.py"
IDS = (1, 2, 3)


def _pct(xs: list[float], q: float) -> float:
    return float(np.percentile(xs, q)) if xs else float("nan")


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def start_daemon(tmp: Path, endpoint: str, rate: float) -> tuple[subprocess.Popen[str],
                                                                  dict[str, Any]]:
    profile = tmp / "rig.toml"
    profile.write_text(f'name = "rig"\nloop_rate_hz = {rate}\n')
    cmd = [sys.executable, str(RIG_DAEMON), "--profile", str(profile), "--endpoints",
           json.dumps({"dynamixel": endpoint}), "--socket", str(tmp / "d.sock"),
           "--record", str(tmp / "rec"), "--activate", "--log-format", "json",
           "--log-level", "error"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line.startswith("READY "):
        proc.kill()
        raise SystemExit(f"daemon did not start: {line!r}")
    return proc, json.loads(line[len("READY "):])


def loop_phase(c: DaemonClient, pid: int, seconds: float) -> dict[str, Any]:
    a = c.call("status", {"sections": ["loop"]})["loop"]
    cpu0, t0 = _cpu_s(pid), time.monotonic()
    k = 0
    while time.monotonic() - t0 < seconds:
        c.call("move_to", {"pose": {"j1": 2.0 if k % 2 else 4.0, "j2": 4.0 if k % 2 else 2.0,
                                    "j3": 3.0 + (0.5 if k % 2 else -0.5)}})
        k += 1
        time.sleep(0.5)
    wall = time.monotonic() - t0
    cpu = _cpu_s(pid) - cpu0
    b = c.call("status", {"sections": ["loop"]})["loop"]
    return {"status_before": a, "status_after": b, "cpu_core_fraction": cpu / wall,
            "moves": k, "seconds": wall}


def summarise_recording(path: Path, t_from: float, t_to: float) -> dict[str, Any]:
    states = [m for m in messages(path, "/hand/state")
              if t_from <= m["t_s"] <= t_to and m["lifecycle"] == "active"]
    late = [m["lateness_s"] for m in states]
    missed = sum(1 for m in states if m["missed"])
    skipped = sum(m["skipped"] for m in states)
    stages = {k: statistics.fmean(v) if (v := [m["stages_s"][k] for m in states
                                                 if k in m["stages_s"]]) else None
              for k in ("read", "estimate", "step", "write")}
    # Where a missed cycle's time went: per stage, the mean and max over the
    # missed cycles, and how often each stage was the longest (what to cut next)
    miss_states = [m for m in states if m["missed"]]
    missed_stages: dict[str, Any] = {}
    for k in ("read", "estimate", "step", "write"):
        v = [m["stages_s"][k] for m in miss_states if k in m["stages_s"]]
        if v:
            missed_stages[k] = {"mean_ms": statistics.fmean(v) * 1e3, "max_ms": max(v) * 1e3,
                                "longest": sum(1 for m in miss_states if k in m["stages_s"]
                                               and m["stages_s"][k] == max(m["stages_s"].values()))}
    missed_late = [m["lateness_s"] * 1e3 for m in miss_states]
    return {"cycles": len(states), "slots": len(states) + skipped,
            "missed_cycles": {"n": len(miss_states), "stages": missed_stages,
                              # the first few, as they were: lateness and stage times, ms
                              "examples": [{"late": round(m["lateness_s"] * 1e3, 2),
                                            **{k: round(v * 1e3, 2)
                                               for k, v in m["stages_s"].items()}}
                                           for m in miss_states[:8]],
                              "lateness_ms_mean": statistics.fmean(missed_late)
                              if missed_late else None},
            "achieved_rate_hz": len(states) / (t_to - t_from),
            "miss_fraction": missed / len(states) if states else None,
            "skipped_slots": skipped,
            "lateness_ms": {"p50": _pct(late, 50) * 1e3, "p99": _pct(late, 99) * 1e3,
                            "max": max(late) * 1e3 if late else None},
            "stage_mean_ms": {k: None if v is None else v * 1e3 for k, v in stages.items()}}


def status_rtt(c: DaemonClient, n: int) -> dict[str, Any]:
    out = {}
    for label, params in (("all_sections", None), ("lifecycle", {"sections": ["lifecycle"]})):
        ts = []
        for _ in range(n):
            t0 = time.perf_counter()
            c.call("status", params)
            ts.append((time.perf_counter() - t0) * 1e3)
        out[label] = {"p50": _pct(ts, 50), "p99": _pct(ts, 99), "max": max(ts), "n": n}
    return out


def slow_subscriber_phase(socket_path: str, windows: int, window_s: float
                          ) -> list[tuple[str, float, float]]:
    """Alternate windows without/with a subscriber that never reads; their time spans."""
    import socket

    spans = []
    for _ in range(windows):
        t0 = time.monotonic()
        time.sleep(window_s)
        spans.append(("without", t0, time.monotonic()))
        slow = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        slow.connect(socket_path)
        slow.sendall(b'{"jsonrpc":"2.0","id":1,"method":"subscribe",'
                     b'"params":{"rate_hz":50}}\n')
        t0 = time.monotonic()
        time.sleep(window_s)
        spans.append(("with", t0, time.monotonic()))
        slow.close()
    return spans


def _torque(door: SimulatorBackdoor) -> list[bool]:
    return [bool(s["torque"]) for s in door.call("servos")["servos"]]


def estop_phase(c: DaemonClient, door: SimulatorBackdoor, n: int) -> dict[str, Any]:
    truth, daemon_ms, reply_ms, polls = [], [], [], []
    for k in range(n):
        st = c.call("status", {"sections": ["lifecycle"]})["lifecycle"]["state"]
        if st == "fault":
            c.call("recover")
        if c.call("status", {"sections": ["lifecycle"]})["lifecycle"]["state"] != "active":
            c.call("activate")
        c.call("move_to", {"pose": {"j1": 2.0 + k % 3, "j2": 3.0}})
        time.sleep(0.3)
        assert all(_torque(door))
        seen: dict[str, float] = {}
        count = [0]
        w = threading.Thread(target=_watch, args=(door, seen, count))
        w.start()
        time.sleep(0.05)  # the watcher is polling
        t0 = time.perf_counter()
        out = c.call("emergency_stop", {"reason": f"bench {k}"})
        t_reply = time.perf_counter()
        w.join(5.0)
        if "t" in seen:
            truth.append((seen["t"] - t0) * 1e3)
            polls.append(seen["poll_s"] * 1e3)
        daemon_ms.append(out["elapsed_s"] * 1e3)
        reply_ms.append((t_reply - t0) * 1e3)
    return {"n": n, "to_torque_off_on_bus_ms": {"p50": _pct(truth, 50), "p99": _pct(truth, 99),
                                                "max": max(truth) if truth else None,
                                                "seen": len(truth)},
            "poll_ms": {"p50": _pct(polls, 50)},
            "daemon_safe_stop_ms": {"p50": _pct(daemon_ms, 50), "max": max(daemon_ms)},
            "api_reply_ms": {"p50": _pct(reply_ms, 50), "max": max(reply_ms)}}


def _watch(door: SimulatorBackdoor, seen: dict[str, float], count: list[int]) -> None:
    """Poll the simulator's truth until every servo's torque is off (5 s at most)."""
    t_start = time.perf_counter()
    while time.perf_counter() - t_start < 5.0:
        t0 = time.perf_counter()
        off = not any(_torque(door))
        t1 = time.perf_counter()
        count[0] += 1
        if off:
            seen["t"] = t1
            seen["poll_s"] = t1 - t0
            return


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="loop phase length (s)")
    ap.add_argument("--rate", type=float, default=200.0, help="loop rate (Hz)")
    ap.add_argument("--status-n", type=int, default=500, help="status round trips")
    ap.add_argument("--estops", type=int, default=20, help="emergency stops to time")
    args = ap.parse_args()
    load_before = os.getloadavg()
    sim = SimulatorProcess(["dynamixel", "--ids", "1-3", "--baud", "1000000"])
    sim.start()
    door = SimulatorBackdoor(sim.endpoints["backdoor"])
    result: dict[str, Any] = {"machine": {"python": platform.python_version(),
                                          "cpus": os.cpu_count(), "load_before": load_before}}
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        proc, ready = start_daemon(tmp, sim.endpoints["dynamixel"], args.rate)
        try:
            c = DaemonClient(ready["socket"], timeout_s=30.0)
            time.sleep(1.0)
            t_from = time.monotonic()
            loop = loop_phase(c, proc.pid, args.seconds)
            t_to = time.monotonic()
            result["lifecycle_after_loop_phase"] = c.call(
                "status", {"sections": ["lifecycle"]})["lifecycle"]
            result["status_rtt_ms"] = status_rtt(c, args.status_n)
            spans = slow_subscriber_phase(ready["socket"], 3, args.seconds / 4)
            result["estop"] = estop_phase(c, door, args.estops)
            c.close()
            proc.terminate()
            proc.wait(20)
            rec = summarise_recording(Path(ready["recording"]), t_from, t_to)
            slow_result: dict[str, Any] = {}
            for label in ("without", "with"):
                parts = [summarise_recording(Path(ready["recording"]), a, b)
                         for lab, a, b in spans if lab == label]
                slow_result[label] = {
                    "miss_fraction": [p["miss_fraction"] for p in parts],
                    "lateness_p99_ms": [p["lateness_ms"]["p99"] for p in parts],
                    "achieved_rate_hz": [p["achieved_rate_hz"] for p in parts]}
            result["slow_subscriber"] = slow_result
            after = loop["status_after"]
            result["loop"] = {"rate_hz": args.rate, **rec,
                              "cpu_core_fraction": loop["cpu_core_fraction"],
                              "status_histogram_p99_ms": (after["lateness_s"]["p99"] or 0) * 1e3}
        finally:
            if proc.poll() is None:
                proc.kill()
            door.close()
            sim.stop()
    result["machine"]["load_after"] = os.getloadavg()
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
