"""Fleet simulation on one machine: N simulated hands, N daemons with zenoh bridges, one
planner (this process) commanding grasp -> manipulate -> release on all of them and
subscribed to all their states; then one daemon is killed. JSON on stdout (or --out).

    python tools/fleet_sim.py --hands 1,4,8 --profiles ruth,heidari --out fleet.json

Every hand is ``python -m firmware_sim hand --profile configs/<p>.toml`` and every daemon
``handctl daemon --zenoh <its config>`` (a loopback port of its own, multicast scouting
off); the planner's config names each daemon's port. Nothing leaves 127.0.0.1.

Per run (one N) it reports, per hand and summed: state samples/s received (and the
configured rate, gaps in the bridge's sequence numbers = samples dropped), end-to-end
latency from the daemon loop's sample (``t_sample_s``, CLOCK_MONOTONIC in the state
message) to the planner's callback (p50/p99) split into sample -> bridge publish and
publish -> planner, command round trips (``status`` probes at --probe-hz, and every
sequence command), the daemons' loop (cycles/s, deadline misses), CPU of each process
group and of the machine, the sequence's outcome per hand, and the kill: how long until
the planner's liveliness subscriber said the hand was gone, what a call to it then
gives, and whether the other hands' states kept their rate.

Timing figures depend on the machine's load (the JSON carries the load average); the
daemons run at --rate and allow --host-latency-ms for the simulated servos because N
simulators share the cores with everything else (docs/fleet.md).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from handctl.daemon.client import ApiError
from handctl.demo.session import ChildFailed, DaemonProcess
from handctl.fleet.client import FleetClient
from handctl.fleet.launch import (
    activate,
    free_port,
    hand_config,
    hand_daemon,
    loaded_profile,
    planner_config,
)
from handctl.fleet.sequence import sequence, timed
from handctl.simlaunch import SimulatorProcess

ROOT = Path(__file__).resolve().parents[1]
TICK = os.sysconf("SC_CLK_TCK")


def q(values: list[float], p: float) -> float | None:
    return float(np.quantile(values, p)) if values else None


def ms(values: list[float]) -> dict[str, Any]:
    v = [x * 1e3 for x in values]
    return {"n": len(v), "p50_ms": q(v, 0.5), "p99_ms": q(v, 0.99),
            "max_ms": max(v) if v else None}


def sim_pid(sim: SimulatorProcess) -> int:
    """The simulator child's pid (it has been started)."""
    pid = sim.pid
    assert pid is not None
    return pid


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (0 once it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / TICK


def machine_busy() -> tuple[float, float]:
    """(busy, total) CPU seconds of the whole machine since boot."""
    parts = [int(x) for x in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    idle = parts[3] + parts[4]
    return (sum(parts) - idle) / TICK, sum(parts) / TICK


class Planner:
    """What the planner receives, per hand (zenoh callbacks fill it)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.arrivals: dict[str, list[float]] = {}
        self.latency: dict[str, list[float]] = {}
        self.to_pub: dict[str, list[float]] = {}
        self.transport: dict[str, list[float]] = {}
        self.gaps: dict[str, int] = {}
        self.last_seq: dict[str, int] = {}
        self.events: dict[str, int] = {}
        self.alive: list[tuple[str, bool, float]] = []
        self.last_state: dict[str, dict[str, Any]] = {}

    def on_state(self, hand: str, msg: dict[str, Any]) -> None:
        now = time.monotonic()
        with self.lock:
            self.arrivals.setdefault(hand, []).append(now)
            self.latency.setdefault(hand, []).append(now - msg["t_sample_s"])
            self.to_pub.setdefault(hand, []).append(msg["t_pub_s"] - msg["t_sample_s"])
            self.transport.setdefault(hand, []).append(now - msg["t_pub_s"])
            last = self.last_seq.get(hand)
            if last is not None and msg["seq"] > last + 1:
                self.gaps[hand] = self.gaps.get(hand, 0) + msg["seq"] - last - 1
            self.last_seq[hand] = msg["seq"]
            self.last_state[hand] = msg

    def on_event(self, hand: str, msg: dict[str, Any]) -> None:
        with self.lock:
            self.events[hand] = self.events.get(hand, 0) + 1

    def on_alive(self, hand: str, up: bool) -> None:
        with self.lock:
            self.alive.append((hand, up, time.monotonic()))

    def latest(self, hand: str) -> dict[str, Any] | None:
        with self.lock:
            return self.last_state.get(hand)

    def window(self, hand: str, t0: float, t1: float) -> dict[str, Any]:
        with self.lock:
            idx = [i for i, t in enumerate(self.arrivals.get(hand, [])) if t0 <= t < t1]
            lat = [self.latency[hand][i] for i in idx]
            pub = [self.to_pub[hand][i] for i in idx]
            tr = [self.transport[hand][i] for i in idx]
        return {"states_per_s": len(idx) / (t1 - t0), "latency": ms(lat),
                "sample_to_publish": ms(pub), "publish_to_planner": ms(tr)}


def baseline_busy(s: float) -> float:
    """Cores the machine kept busy over ``s`` seconds before this run started anything
    (everyone else's work on a shared machine)."""
    b0, t0 = machine_busy()
    time.sleep(s)
    b1, t1 = machine_busy()
    return (b1 - b0) / ((t1 - t0) / (os.cpu_count() or 1))


def activate_hand(fleet: FleetClient, hand: str) -> str:
    """Activate over zenoh (tries again after a late simulator answer); the outcome."""
    try:
        n = activate(lambda m, p=None: fleet.call(hand, m, p), tries=5)
    except ApiError as exc:
        return f"failed: {exc}"
    return f"active after {n} attempt(s)"


def run(n: int, profiles: list[str], args: argparse.Namespace, tmp: Path) -> dict[str, Any]:
    names = [f"{profiles[i % len(profiles)]}{i + 1}" for i in range(n)]
    kinds = {name: profiles[i % len(profiles)] for i, name in enumerate(names)}
    sims: dict[str, SimulatorProcess] = {}
    daemons: dict[str, DaemonProcess] = {}
    ports = {name: free_port() for name in names}
    out: dict[str, Any] = {"hands": n, "names": names, "profiles": kinds,
                           "baseline_busy_cores": baseline_busy(2.0)}
    restarts: dict[str, int] = {}
    out["daemon_start_retries"] = restarts
    t_start = time.monotonic()
    try:
        def start_sim(name: str) -> None:
            sim = SimulatorProcess(["hand", "--profile", str(ROOT / "configs" /
                                                             f"{kinds[name]}.toml"),
                                    *(["--no-wire-timing"] if args.no_wire_timing else [])])
            sims[name] = sim
            sim.start()

        def start_daemon(name: str) -> None:
            eps = {k: v for k, v in sims[name].endpoints.items() if k != "backdoor"}
            prof = loaded_profile(ROOT / "configs" / f"{kinds[name]}.toml",
                                  tmp / f"{name}.toml", args.host_latency_ms)
            for left in range(2, -1, -1):  # configure may time out on a starved simulator
                d = hand_daemon(prof, eps, tmp / f"{name}.sock",
                                zenoh=hand_config(tmp / f"{name}.json5", ports[name]),
                                name=name, state_hz=args.state_hz, rate_hz=args.rate,
                                activate=False)
                daemons[name] = d
                try:
                    d.launch(60.0)
                    return
                except ChildFailed:
                    if not left:
                        raise
                    restarts[name] = restarts.get(name, 0) + 1

        with ThreadPoolExecutor(4) as pool:
            list(pool.map(start_sim, names))
            list(pool.map(start_daemon, names))
        out["startup_s"] = time.monotonic() - t_start
        planner = Planner()
        with FleetClient(planner_config(tmp / f"planner{n}.json5", list(ports.values())),
                         timeout_s=10.0) as fleet:
            fleet.on_alive(planner.on_alive)
            fleet.on_state(planner.on_state)
            fleet.on_events(planner.on_event)
            fleet.wait_for(set(names), timeout_s=30.0)
            out["activate"] = {h: activate_hand(fleet, h) for h in names}
            time.sleep(1.0)
            out["window"] = measure(fleet, planner, daemons, sims, names, args)
            with ThreadPoolExecutor(len(names)) as pool:
                runs = pool.map(lambda h: sequence(fleet, h, planner.latest, args.tries),
                                names)
                seqs = dict(zip(names, runs, strict=True))
            out["sequence"] = seqs
            out["sequence_completed"] = sum(s["completed"] for s in seqs.values())
            out["kill"] = kill_one(fleet, planner, daemons, names)
    finally:
        for d in daemons.values():
            d.stop()
        for s in sims.values():
            s.stop()
    return out


def measure(fleet: FleetClient, planner: Planner, daemons: dict[str, DaemonProcess],
            sims: dict[str, SimulatorProcess], names: list[str],
            args: argparse.Namespace) -> dict[str, Any]:
    """A steady window: states, status round trips at --probe-hz per hand, loop, CPU."""
    loop0 = {h: fleet.call(h, "status", {"sections": ["loop"]})["loop"] for h in names}
    cpu0 = {h: (cpu_s(daemons[h].pid), cpu_s(sim_pid(sims[h]))) for h in names}
    me0 = time.process_time()
    busy0, total0 = machine_busy()
    load0 = os.getloadavg()
    rtts: dict[str, list[float]] = {h: [] for h in names}
    stop = threading.Event()

    def probe(h: str) -> None:
        while not stop.wait(1.0 / args.probe_hz):
            rtt, _, err = timed(fleet.call, h, "status", {"sections": ["lifecycle"]})
            if err is None:
                rtts[h].append(rtt)

    t0 = time.monotonic()
    threads = [threading.Thread(target=probe, args=(h,), daemon=True) for h in names]
    for t in threads:
        t.start()
    time.sleep(args.window)
    stop.set()
    for t in threads:
        t.join()
    t1 = time.monotonic()
    busy1, total1 = machine_busy()
    wall = t1 - t0
    per_hand: dict[str, Any] = {}
    for h in names:
        loop1 = fleet.call(h, "status", {"sections": ["loop"]})["loop"]
        cycles = loop1["cycles"] - loop0[h]["cycles"]
        misses = loop1["misses"] - loop0[h]["misses"]
        per_hand[h] = {**planner.window(h, t0, t1), "rtt_status": ms(rtts[h]),
                       "gaps_total": planner.gaps.get(h, 0),
                       "loop": {"configured_hz": loop1["rate_hz"],
                                "cycles_per_s": cycles / wall,
                                "miss_fraction": misses / cycles if cycles else None,
                                "lateness_p99_ms": (loop1["lateness_s"]["p99"] or 0) * 1e3},
                       "cpu_daemon": (cpu_s(daemons[h].pid) - cpu0[h][0]) / wall,
                       "cpu_simulator": (cpu_s(sim_pid(sims[h])) - cpu0[h][1]) / wall}
    lat_all = [x for h in names for x in planner.latency.get(h, [])]
    return {"s": wall, "load_avg_before": load0, "load_avg_after": os.getloadavg(),
            "machine_cpu_busy_cores": (busy1 - busy0) / ((total1 - total0) / (os.cpu_count() or 1)
                                                          if total1 > total0 else 1),
            "cpu_planner": (time.process_time() - me0) / wall,
            "cpu_daemons": sum(p["cpu_daemon"] for p in per_hand.values()),
            "cpu_simulators": sum(p["cpu_simulator"] for p in per_hand.values()),
            "states_per_s_total": sum(p["states_per_s"] for p in per_hand.values()),
            "latency_all_run": ms(lat_all), "per_hand": per_hand}


def kill_one(fleet: FleetClient, planner: Planner, daemons: dict[str, DaemonProcess],
             names: list[str]) -> dict[str, Any]:
    """SIGKILL the first hand's daemon: liveliness, a call to it, the others' states."""
    victim, others = names[0], names[1:]
    t_before = time.monotonic()
    time.sleep(2.0)
    t_kill = time.monotonic()
    os.kill(daemons[victim].pid, signal.SIGKILL)
    gone_s = None
    while time.monotonic() < t_kill + 10.0 and gone_s is None:
        with planner.lock:
            for h, up, t in planner.alive:
                if h == victim and not up and t >= t_kill:
                    gone_s = t - t_kill
        time.sleep(0.005)
    rtt, _, err = timed(fleet.call, victim, "status", {}, )
    time.sleep(2.0)
    t_after = time.monotonic()
    rates = {h: {"before": planner.window(h, t_before, t_kill)["states_per_s"],
                 "after": planner.window(h, t_kill, t_after)["states_per_s"]} for h in others}
    ok = {}
    for h in others:
        _, res, e = timed(fleet.call, h, "status", {"sections": ["lifecycle"]})
        ok[h] = e or res["lifecycle"]["state"]
    return {"killed": victim, "liveliness_gone_after_ms": None if gone_s is None
            else gone_s * 1e3, "alive_now": sorted(fleet.alive()),
            "call_to_killed": {"error": err, "after_ms": rtt * 1e3},
            "others_states_per_s": rates, "others_status": ok}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--hands", default="1,4,8", help="comma-separated N to run (1,4,8)")
    p.add_argument("--profiles", default="ruth,heidari",
                   help="profiles assigned in turn (ruth,heidari; srrs,tum need branch "
                        "`profiles` end to end)")
    p.add_argument("--rate", type=float, default=100.0, help="daemon loop rate, Hz")
    p.add_argument("--state-hz", type=float, default=50.0, help="state samples/s published")
    p.add_argument("--host-latency-ms", type=float, default=10.0)
    p.add_argument("--window", type=float, default=8.0, help="steady measurement, s")
    p.add_argument("--probe-hz", type=float, default=5.0, help="status probes per hand/s")
    p.add_argument("--tries", type=int, default=3,
                   help="sequence attempts per hand (reset between them)")
    p.add_argument("--no-wire-timing", action="store_true",
                   help="simulators deliver bytes without modelling their wire time")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    counts = [int(x) for x in args.hands.split(",")]
    profiles = [x.strip() for x in args.profiles.split(",") if x.strip()]
    result: dict[str, Any] = {"tool": "fleet_sim", "cpus": os.cpu_count(),
                              "settings": {k: (str(v) if isinstance(v, Path) else v)
                                           for k, v in vars(args).items()}, "runs": []}
    for n in counts:
        with tempfile.TemporaryDirectory(prefix="handctl-fleet-") as tmp:
            print(f"fleet_sim: N={n} ...", file=sys.stderr, flush=True)
            try:
                result["runs"].append(run(n, profiles, args, Path(tmp)))
            except Exception as exc:  # a run that could not finish is reported, not lost
                result["runs"].append({"hands": n, "error": f"{type(exc).__name__}: {exc}"})
    text = json.dumps(result, indent=2)
    if args.out:
        from handctl.fileio import atomic_write_text

        atomic_write_text(args.out, text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
