"""Soak one hand: many grasp/release cycles through the daemon; prints one JSON object.

    .venv/bin/python tools/soak_hands.py --profile ruth --cycles 200 [--block 20]

Setup: the profile's simulated hand (``python -m firmware_sim hand``) and the daemon
(``handctl daemon ... --activate --record DIR``), each in its own process, started
through :mod:`handctl.demo.session` as a user starts them. Each cycle is ``grasp``,
wait for ``holding``, hold ``--hold`` seconds, ``release``, wait for ``idle``; a
cycle that does not get there in time (or is refused) is a failure, recorded with
its reason, and the hand is brought back (``recover``/``release``) before the next
(srrs: an object dropped is put back by the operator, ``world.place``, counted in
``objects_placed_again``).

Figures:

* ``cycles_done`` and ``failures`` (count and the first reasons);
* ``rss_mb``: resident memory of the daemon and of the simulator, sampled after
  every cycle: start, end, max and the least-squares slope in MB per 100 cycles
  (growth is what a soak looks for; a few MB of warm-up is not);
* ``blocks``: per block of ``--block`` cycles, from every cycle record of the MCAP
  daemon's counters, loop cycles and deadline-miss fraction (exact), and from the
  cycle records of the MCAP recording (``/hand/state``) the start lateness p99 (ms;
  ``recorded_cycles`` says how many records it is over: the recorder drops the
  oldest when it falls behind, ``telemetry_dropped``);
  ``lateness_p99_slope_ms_per_block`` over the blocks.

Not part of the test suite (minutes of wall time). The machine is shared: lateness
figures depend on its load, which ``machine.load`` reports before and after.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from handctl.daemon.client import ApiError, DaemonClient
from handctl.daemon.realtime import DEFAULT_PRIORITY as DEFAULT_RT_PRIORITY
from handctl.daemon.telemetry import read_recording
from handctl.demo.session import DaemonProcess, SimulatedHandProcess


def rss_mb(pid: int | None) -> float:
    """Resident set size of process ``pid`` (Linux /proc), MB."""
    if pid is None:
        return float("nan")
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def pct(xs: list[float] | np.ndarray, q: float) -> float | None:
    return float(np.percentile(xs, q)) if len(xs) else None


@contextlib.contextmanager
def hand_session(profile: str, tmp: Path, *, faults: str | None = None,
                 daemon_args: tuple[str, ...] = (), rt_priority: int = DEFAULT_RT_PRIORITY
                 ) -> Iterator[tuple[SimulatedHandProcess, DaemonProcess]]:
    """The simulated hand and the daemon (active, recording into ``tmp/rec``); as
    ``handctl demo`` runs them: the daemon's loop and bus threads under SCHED_FIFO
    ``rt_priority``, the simulator's one below (0: both normal)."""
    with SimulatedHandProcess.start(profile, faults=faults, ready_timeout_s=60.0,
                                    rt_priority=max(rt_priority - 1, 0)) as sim:
        daemon = DaemonProcess.start(profile, sim.endpoints, socket=tmp / "d.sock",
                                     record_dir=tmp / "rec",
                                     extra_args=("--log-level", "error",
                                                 "--rt-priority", str(rt_priority),
                                                 *daemon_args),
                                     ready_timeout_s=90.0, launches=3)
        with daemon:
            yield sim, daemon


def state_of(c: DaemonClient) -> tuple[str, str, str]:
    """(lifecycle, supervisor state, status line)."""
    s = c.call("status", {"sections": ["lifecycle", "supervisor"]})
    sup = s["supervisor"]
    # no supervisor state while the daemon is not active (inactive, fault): "none"
    return s["lifecycle"]["state"], str(sup["detail"].get("state", "none")), sup["status"]


def wait_for(c: DaemonClient, done: Callable[[str], bool], timeout_s: float,
             leave: str | None = None) -> str:
    """Poll the supervisor state until ``done(state)``; raise TimeoutError naming it."""
    t_end = time.monotonic() + timeout_s
    left = leave is None
    while True:
        life, state, line = state_of(c)
        left = left or state != leave
        if left and done(state):
            return state
        if time.monotonic() > t_end:
            raise TimeoutError(f"in {state} (lifecycle {life}): {line}")
        time.sleep(0.02)


def bring_back(c: DaemonClient) -> str:
    """After a failure: recover a faulted daemon, activate it, open the hand, wait for
    idle. Returns "" when the hand is back, else what stopped it (the next cycle tries
    again)."""
    try:
        life = state_of(c)[0]
        if life == "fault":
            c.call("recover")
            life = state_of(c)[0]
        if life == "inactive":
            c.call("activate")
        if state_of(c)[1] != "idle":
            c.call("release")
        wait_for(c, lambda s: s == "idle", 30.0)
    except (ApiError, TimeoutError) as exc:
        return str(exc)[:300]
    return ""


def _object_phase(sim: SimulatedHandProcess) -> str:
    """The world's object phase (placed, released, dropped), from its truth."""
    obj = sim.backdoor().call("world.truth")["truth"].get("object") or {}
    return str(obj.get("phase", "none"))


def one_cycle(c: DaemonClient, hold_s: float, timeout_s: float,
              before_release: Callable[[], object] | None = None) -> None:
    """grasp -> holding -> hold -> release -> idle (raises on anything else);
    ``before_release`` runs just before the release (srrs: the operator takes the object
    back, ``world.catch``, or the opened hand drops it and the next grasp finds nothing)."""
    wait_for(c, lambda s: s == "idle", timeout_s)
    for _attempt in range(3):
        # a grasp accepted just before a transient hold waits for it to clear; one that
        # meets the safe state is dropped: still idle after 3 s, ask again
        c.call("grasp", {})
        with contextlib.suppress(TimeoutError):
            wait_for(c, lambda s: s != "idle", 3.0)
            break
    wait_for(c, lambda s: s == "holding", timeout_s)
    time.sleep(hold_s)
    if before_release is not None:
        before_release()
    c.call("release", {})
    wait_for(c, lambda s: s == "idle", timeout_s, leave="holding")


def _mark(c: DaemonClient) -> tuple[float, tuple[int, int]]:
    """Now on the daemon's clock (CLOCK_MONOTONIC, one clock for every process of the
    machine) and its loop counters (cycles, misses)."""
    loop = c.call("status", {"sections": ["loop"]})["loop"]
    return time.monotonic(), (int(loop["cycles"]), int(loop["misses"]))


def block_figures(rec_dir: Path, spans: list[tuple[float, float]]) -> list[dict[str, Any]]:
    """Loop cycles, miss fraction and lateness p99 per (daemon-clock) time span."""
    t, late, missed = [], [], []
    for path in sorted(rec_dir.glob("*.mcap")):
        for r in read_recording(path)[0]:
            if r.topic == "/hand/state":
                m = r.json()
                if m.get("lifecycle") == "active":
                    t.append(m["t_s"])
                    late.append(m["lateness_s"])
                    missed.append(bool(m["missed"]))
    ta, la, ma = np.array(t), np.array(late), np.array(missed)
    out = []
    for t0, t1 in spans:
        sel = (ta >= t0) & (ta < t1)
        n = int(sel.sum())
        p99 = pct(la[sel], 99)
        out.append({"loop_cycles": n,
                    "miss_fraction": float(ma[sel].mean()) if n else None,
                    "lateness_p99_ms": None if p99 is None else p99 * 1e3})
    return out


def slope(ys: list[float], xs: list[float]) -> float | None:
    """Least-squares slope dy/dx (None with fewer than two finite points)."""
    pts = [(x, y) for x, y in zip(xs, ys, strict=True) if np.isfinite(y)]
    if len(pts) < 2:
        return None
    a = np.array(pts)
    return float(np.polyfit(a[:, 0], a[:, 1], 1)[0])


def memory(samples: list[float], cycles: list[float]) -> dict[str, Any]:
    s = slope(samples, cycles)
    return {"start": samples[0] if samples else None, "end": samples[-1] if samples else None,
            "max": max(samples) if samples else None,
            "slope_mb_per_100_cycles": None if s is None else 100.0 * s}


def soak(profile: str, cycles: int, block: int, hold_s: float, timeout_s: float,
         max_seconds: float | None) -> dict[str, Any]:
    load0 = os.getloadavg()
    t_start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="handctl-soak-") as tmp_s:
        tmp = Path(tmp_s)
        with hand_session(profile, tmp) as (sim, daemon):
            c = daemon.client(timeout_s=30.0)
            pids = {"daemon": daemon.child.pid, "simulator": sim.child.pid}
            # srrs: the world's operator takes the object back before each release (the
            # seed's socket); the other worlds keep it (ruth: on its table; heidari: fixed;
            # tum: dropped, see docs/hand_sequences.md)
            catch = (lambda: sim.backdoor().call("world.catch")) if profile == "srrs" \
                else None
            # srrs: after a failure the operator puts a dropped object back (backdoor
            # ``world.place``), or every later grasp finds nothing: a soak that lost its
            # object under load measured only failures (2026-12-22, beside other suites)
            place = (lambda: str(sim.backdoor().call("world.place")["phase"])) \
                if profile == "srrs" else None
            placed_again = 0
            rss: dict[str, list[float]] = {k: [] for k in pids}
            at: list[float] = []
            failures: list[dict[str, Any]] = []
            spans: list[tuple[float, float]] = []
            done = 0
            block_t0, marks = _mark(c)
            counters = [marks]
            for k in range(cycles):
                if max_seconds is not None and time.monotonic() - t_start > max_seconds:
                    break
                try:
                    one_cycle(c, hold_s, timeout_s, catch)
                except (ApiError, TimeoutError) as exc:
                    failures.append({"cycle": k, "why": str(exc)[:300]})
                    stuck = bring_back(c)
                    if stuck:
                        failures[-1]["not_brought_back"] = stuck
                    if place is not None:
                        before = _object_phase(sim)
                        if before == "dropped" and place() == "placed":
                            placed_again += 1
                            failures[-1]["object"] = "dropped: placed again"
                done += 1
                at.append(float(done))
                for name, pid in pids.items():
                    rss[name].append(rss_mb(pid))
                if done % block == 0:
                    t_now, marks = _mark(c)
                    spans.append((block_t0, t_now))
                    counters.append(marks)
                    block_t0 = t_now
                    # progress on stderr (stdout is the JSON result)
                    print(f"[soak {profile}] {done}/{cycles} cycles, {len(failures)} "
                          f"failed, daemon RSS {rss['daemon'][-1]:.1f} MB, "
                          f"{time.monotonic() - t_start:.0f} s", file=sys.stderr, flush=True)
            if done % block:
                t_now, marks = _mark(c)
                spans.append((block_t0, t_now))
                counters.append(marks)
            end = c.call("status", {"sections": ["loop", "telemetry"]})
            loop = end["loop"]
            c.close()
        # the daemon has stopped (SIGTERM): its recording is complete
        blocks = block_figures(tmp / "rec", spans)
    for b, (c0, c1) in zip(blocks, itertools.pairwise(counters), strict=True):
        n = c1[0] - c0[0]
        b["recorded_cycles"] = b.pop("loop_cycles")
        b["loop_cycles"] = n
        # exact, from the daemon's counters (the recording may have dropped records)
        b["miss_fraction"] = (c1[1] - c0[1]) / n if n else None
    p99s = [b["lateness_p99_ms"] for b in blocks]
    return {
        "profile": profile, "cycles_requested": cycles, "cycles_done": done,
        "failures": {"count": len(failures), "first": failures[:5]},
        "objects_placed_again": placed_again,
        "hold_s": hold_s, "wall_s": time.monotonic() - t_start,
        "rss_mb": {name: memory(v, at) for name, v in rss.items()},
        "blocks": [{"cycles": block, **b} for b in blocks],
        "lateness_p99_slope_ms_per_block": slope(
            [float("nan") if v is None else v for v in p99s], list(range(len(p99s)))),
        "loop_status_at_end": {k: loop.get(k) for k in ("rate_hz", "cycles", "misses",
                                                        "miss_fraction", "skipped")},
        "telemetry_dropped": (end.get("telemetry") or {}).get("dropped"),
        "machine": {"cpus": os.cpu_count(), "load_before": load0,
                    "load_after": os.getloadavg()},
    }


def main(argv: list[str] | None = None) -> int:
    from handctl.cli_support import (
        ArgumentParser,
        nonnegative_int,
        positive_float,
        positive_int,
    )

    ap = ArgumentParser(prog="soak_hands", description=__doc__.split("\n\n")[0])
    ap.add_argument("--profile", default="ruth", choices=("ruth", "srrs", "heidari", "tum"))
    ap.add_argument("--cycles", type=positive_int, default=200)
    ap.add_argument("--block", type=positive_int, default=20,
                    help="cycles per lateness block (default 20)")
    ap.add_argument("--hold", type=positive_float, default=0.3, help="hold time, s")
    ap.add_argument("--timeout", type=positive_float, default=30.0,
                    help="per phase of a cycle, s")
    ap.add_argument("--max-seconds", type=nonnegative_int, default=None,
                    help="stop starting cycles after this long (report what fit)")
    args = ap.parse_args(argv)
    out = soak(args.profile, args.cycles, args.block, args.hold, args.timeout,
               None if args.max_seconds is None else float(args.max_seconds))
    json.dump(out, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
