"""Benchmark every hand through the daemon with its simulator running; prints one JSON object.

    .venv/bin/python tools/bench_hands.py [--profiles ruth,srrs,heidari,tum] [--seconds 20]
                                          [--rtt 200] [--estops 5] [--rt-priority 50]

Per profile: the simulated hand (``python -m firmware_sim hand``, wire timing on)
and ``handctl daemon`` (the profile's rate, recording), each its own process
(:func:`soak_hands.hand_session`), scheduled as ``handctl demo`` runs them (the
daemon's loop and bus threads under SCHED_FIFO ``--rt-priority``, the simulator
one below; ``loop.scheduling`` says what each got). Figures:

* ``loop``: while grasp/release cycles run for ``--seconds``: the achieved loop
  rate and deadline-miss fraction from the daemon's counters (exact), start
  lateness p50/p99/max and per-stage mean execution times from the cycle records
  of the recording (``bench_daemon.summarise_recording``; ``recorded_cycles`` of
  them: the recorder drops the oldest when it falls behind), and the CPU time of
  the daemon and of the simulator as a fraction of one core and per loop cycle
  (``cpu_us_per_cycle``: the measure that the others' load on a shared machine
  distorts least), and per thread (``thread_cpu_us_per_cycle``; with ``--threads``
  the threads carry their Python names). ``limited_by`` names
  the largest share of the period: a stage, or "the machine" when the lateness
  (the wait for a core) dominates;
* ``status_rtt_ms``: ``status`` round trips (all sections, lifecycle only) from a
  client in this process (``bench_daemon.status_rtt``);
* ``estop_ms``: from just before ``emergency_stop`` is sent, during a closing
  motion, to the safe state seen on the bus through the simulator's backdoor:
  Dynamixel hands whose safe state is hold (ruth, srrs): every servo at rest
  (|velocity| < 0.05 rad/s on two polls running); heidari (torque off): no
  Maestro channel driving; tum (hold): every drive's actuator at rest
  (|v| < 0.1 mm/s). ``poll_ms`` is the observation's resolution; next to it the
  daemon's own safe-stop time and the API reply time.

The machine is shared (2 cores): ``machine.load`` before and after; the lead
re-runs this on a quiet machine.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from bench_daemon import _cpu_s, status_rtt, summarise_recording
from soak_hands import bring_back, hand_session, one_cycle, pct, state_of, wait_for

from handctl.backdoor import SimulatorBackdoor
from handctl.daemon.client import ApiError, DaemonClient

PROFILES = ("ruth", "srrs", "heidari", "tum")


def _counters(c: DaemonClient) -> tuple[float, int, int, int]:
    loop = c.call("status", {"sections": ["loop"]})["loop"]
    # CLOCK_MONOTONIC: the daemon's clock too (one clock for every process of the machine)
    return time.monotonic(), int(loop["cycles"]), int(loop["misses"]), int(loop["skipped"])


def thread_cpu_s(pid: int) -> dict[str, float]:
    """CPU seconds (user + system) of each thread of process ``pid``, by OS thread name
    (Linux /proc; threads of one name summed). The names are Python's thread names
    only when the process was started with ``HANDCTL_THREAD_NAMES=1`` and
    ``tools/profiling`` on its path (``--threads``); else most are the program's."""
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            name = (task / "comm").read_text().strip()
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # the thread ended meanwhile
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / tick
    return out


def _per_cycle_us(before: dict[str, float], after: dict[str, float], n: int
                  ) -> dict[str, float]:
    """CPU µs per loop cycle of each thread (threads that ran in the interval)."""
    out = {k: round((v - before.get(k, 0.0)) / n * 1e6, 1) for k, v in after.items()}
    return dict(sorted(((k, v) for k, v in out.items() if v > 0), key=lambda kv: -kv[1]))


def loop_phase(c: DaemonClient, pids: dict[str, int | None], seconds: float,
               rate_hz: float) -> dict[str, Any]:
    """Grasp/release cycles for ``seconds``; the counters' deltas, CPU fractions, and CPU
    per loop cycle of each process and each of its threads."""
    t0, n0, m0, s0 = _counters(c)
    cpu0 = {k: _cpu_s(p) for k, p in pids.items() if p}
    threads0 = {k: thread_cpu_s(p) for k, p in pids.items() if p}
    wall0 = time.monotonic()
    cycles, failures = 0, 0
    while time.monotonic() - wall0 < seconds:
        try:
            one_cycle(c, 0.3, 30.0)
            cycles += 1
        except (ApiError, TimeoutError):
            failures += 1
            bring_back(c)
    wall = time.monotonic() - wall0
    t1, n1, m1, s1 = _counters(c)
    cpu_s = {k: _cpu_s(p) - cpu0[k] for k, p in pids.items() if p}
    threads1 = {k: thread_cpu_s(p) for k, p in pids.items() if p}
    n = n1 - n0
    return {"span": (t0, t1), "rate_hz": rate_hz, "achieved_rate_hz": n / (t1 - t0),
            "loop_cycles": n, "miss_fraction": (m1 - m0) / n if n else None,
            "skipped_slots": s1 - s0, "grasp_release_cycles": cycles, "failures": failures,
            "cpu_core_fraction": {k: v / wall for k, v in cpu_s.items()},
            "cpu_us_per_cycle": {k: round(v / n * 1e6, 1) if n else None
                                 for k, v in cpu_s.items()},
            "thread_cpu_us_per_cycle": {k: _per_cycle_us(threads0[k], threads1[k], n)
                                        for k in threads1} if n else {}}


def _dxl_at_rest(door: SimulatorBackdoor, bus: str) -> bool:
    return all(abs(s["velocity_rad_s"]) < 0.05 for s in door.call(f"{bus}.servos")["servos"])


def _dxl_torque_off(door: SimulatorBackdoor, bus: str) -> bool:
    return not any(s["torque"] for s in door.call(f"{bus}.servos")["servos"])


def _maestro_off(door: SimulatorBackdoor, bus: str) -> bool:
    return not any(ch["driving"] for ch in door.call(f"{bus}.state")["channels"])


def _drives_at_rest(door: SimulatorBackdoor, bus: str) -> bool:
    nodes = door.call(f"{bus}.nodes")["nodes"]
    return all(abs(door.call(f"{bus}.truth", node=int(n))["truth"]["v_a_m_s"]) < 1e-4
               for n in nodes)


def safe_predicate(profile: str, safe_state: str) -> tuple[str, Callable[..., bool], str]:
    """(bus, predicate(door, bus), what it means) of the safe state seen on the bus."""
    if profile in ("ruth", "srrs"):
        if safe_state == "torque_off":
            return "dxl", _dxl_torque_off, "every servo's torque off"
        return "dxl", _dxl_at_rest, "every servo at rest (hold)"
    if profile == "heidari":
        return "maestro", _maestro_off, "no Maestro channel driving (torque off)"
    return "can", _drives_at_rest, "every drive's actuator at rest (hold)"


def estop_phase(c: DaemonClient, door: SimulatorBackdoor, profile: str, n: int
                ) -> dict[str, Any]:
    safe_state = c.call("status", {"sections": ["hand"]})["hand"]["safe_state"]
    bus, safe, meaning = safe_predicate(profile, safe_state)
    truth, polls, daemon_ms, reply_ms = [], [], [], []
    skipped: list[str] = []
    for k in range(n):
        bring_back(c)
        try:  # into the motion (pre-shape or closing), where a stop has something to stop
            c.call("grasp", {})
            wait_for(c, lambda s: s not in ("idle",), 10.0)
        except (ApiError, TimeoutError) as exc:
            skipped.append(str(exc)[:200])
            continue
        time.sleep(0.15)
        seen: dict[str, float] = {}
        stop = threading.Event()
        w = threading.Thread(target=_watch, args=(door, bus, safe, seen, stop), daemon=True)
        t0 = time.perf_counter()
        seen["t0"] = t0
        w.start()
        out = c.call("emergency_stop", {"reason": f"bench {k}"})
        reply_ms.append((time.perf_counter() - t0) * 1e3)
        w.join(5.0)
        stop.set()
        if "t" in seen:
            truth.append((seen["t"] - t0) * 1e3)
            polls.append(seen["poll_s"] * 1e3)
        daemon_ms.append(out["elapsed_s"] * 1e3)
    bring_back(c)
    return {"n": len(truth), "not_run": skipped, "safe_state": safe_state,
            "seen_on_bus": meaning,
            "to_safe_on_bus_ms": {"p50": pct(truth, 50), "max": max(truth) if truth else None},
            "poll_ms": {"p50": pct(polls, 50)},
            "daemon_safe_stop_ms": {"p50": pct(daemon_ms, 50)},
            "api_reply_ms": {"p50": pct(reply_ms, 50)}}


def _watch(door: SimulatorBackdoor, bus: str, safe: Callable[..., bool],
           seen: dict[str, float], stop: threading.Event) -> None:
    """Poll until ``safe`` holds on two polls running (5 s at most); the first's time."""
    first = None
    while not stop.is_set() and time.perf_counter() - seen["t0"] < 5.0:
        t0 = time.perf_counter()
        ok = safe(door, bus)
        t1 = time.perf_counter()
        if ok and first is None:
            first = (t1, t1 - t0)
        elif ok and first is not None:
            seen["t"], seen["poll_s"] = first
            return
        elif not ok:
            first = None


def limited_by(loop: dict[str, Any], rec: dict[str, Any]) -> str:
    stages = {k: v for k, v in (rec.get("stage_mean_ms") or {}).items() if v is not None}
    period_ms = 1e3 / loop["rate_hz"]
    lat = (rec.get("lateness_ms") or {}).get("p50") or 0.0
    if not stages:
        return "unknown"
    name, worst = max(stages.items(), key=lambda kv: kv[1])
    if lat > worst:
        return (f"the machine: the median start lateness {lat:.2f} ms (waiting for a core) "
                f"exceeds every stage (largest: {name} {worst:.2f} ms of {period_ms:.1f} ms)")
    return f"the {name} stage: {worst:.2f} ms mean of the {period_ms:.1f} ms period"


def bench_profile(profile: str, seconds: float, rtt_n: int, estops: int,
                  rt_priority: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix=f"handctl-bench-{profile}-") as tmp_s:
        tmp = Path(tmp_s)
        with hand_session(profile, tmp, rt_priority=rt_priority) as (sim, daemon):
            c = daemon.client(timeout_s=30.0)
            rate = float(daemon.ready["rate_hz"])
            pids = {"daemon": daemon.child.pid, "simulator": sim.child.pid}
            wait_for(c, lambda s: s == "idle", 30.0)
            loop = loop_phase(c, pids, seconds, rate)
            loop["scheduling"] = c.call("status", {"sections": ["loop"]})["loop"]["scheduling"]
            rtt = status_rtt(c, rtt_n)
            estop = estop_phase(c, sim.backdoor(), profile, estops)
            state = state_of(c)
            c.close()
        recs = sorted((tmp / "rec").glob("*.mcap"))
        t0, t1 = loop.pop("span")
        rec = summarise_recording(recs[0], t0, t1) if recs else {}
    rec_out = {"recorded_cycles": rec.get("cycles"), "lateness_ms": rec.get("lateness_ms"),
               "stage_mean_ms": rec.get("stage_mean_ms"),
               "missed_cycles": rec.get("missed_cycles")}
    return {"loop": {**loop, **rec_out, "limited_by": limited_by(loop, rec)},
            "status_rtt_ms": rtt, "estop_ms": estop, "final_state": state[:2]}


def main(argv: list[str] | None = None) -> int:
    from handctl.cli_support import ArgumentParser, int_range, positive_float, positive_int
    from handctl.daemon.realtime import DEFAULT_PRIORITY as DEFAULT_RT_PRIORITY

    ap = ArgumentParser(prog="bench_hands", description=__doc__.split("\n\n")[0])
    ap.add_argument("--profiles", default=",".join(PROFILES),
                    help="comma-separated profiles (default all four)")
    ap.add_argument("--seconds", type=positive_float, default=20.0)
    ap.add_argument("--rtt", type=positive_int, default=200, help="status round trips")
    ap.add_argument("--estops", type=positive_int, default=5)
    ap.add_argument("--rt-priority", type=int_range(0, 99), default=DEFAULT_RT_PRIORITY,
                    metavar="N", help="the daemon's SCHED_FIFO priority as handctl demo "
                    f"runs it, the simulator's one below (default {DEFAULT_RT_PRIORITY}; "
                    "0: both on the normal scheduler)")
    ap.add_argument("--threads", action="store_true",
                    help="name the children's threads in the OS (tools/profiling) so "
                         "thread_cpu_us_per_cycle is per Python thread")
    args = ap.parse_args(argv)
    if args.threads:  # the children inherit the environment (ReadyChild)
        here = str(Path(__file__).resolve().parent / "profiling")
        os.environ["PYTHONPATH"] = os.pathsep.join(
            p for p in (here, os.environ.get("PYTHONPATH")) if p)
        os.environ["HANDCTL_THREAD_NAMES"] = "1"
    names = [p.strip() for p in args.profiles.split(",") if p.strip()]
    bad = [p for p in names if p not in PROFILES]
    if bad:
        ap.error(f"--profiles: unknown profile(s) {', '.join(bad)}; known: {', '.join(PROFILES)}")
    load0 = os.getloadavg()
    out: dict[str, Any] = {"profiles": {}}
    for p in names:
        t = time.monotonic()
        try:
            out["profiles"][p] = bench_profile(p, args.seconds, args.rtt, args.estops,
                                               args.rt_priority)
        except Exception as exc:  # one profile's failure is a result, not the end of the run
            out["profiles"][p] = {"error": f"{type(exc).__name__}: {exc}"[:500]}
        out["profiles"][p]["wall_s"] = time.monotonic() - t
    out["machine"] = {"cpus": os.cpu_count(), "load_before": load0,
                      "load_after": os.getloadavg(), "python": sys.version.split()[0]}
    print(json.dumps(out, indent=1, default=lambda o: float(o) if isinstance(o, np.floating)
                     else str(o)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
