"""What the zenoh bridge costs the daemon: one hand, its daemon run in alternating
windows without and with ``--zenoh`` (a planner subscribed to its state, events and
liveliness in the second), a fresh simulator for each. JSON on stdout.

    python tools/bench_bridge.py --profile ruth --windows 4 --window 6

Per window: the daemon's CPU (fraction of a core, from /proc), the loop's cycles/s,
deadline-miss fraction and lateness p99 (its own statistics over the socket, read at
the window's start and end), and with the bridge the states/s the planner received.
The machine's load average is in each window: on a shared machine compare windows
that ran at similar load.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from handctl.daemon.client import DaemonClient
from handctl.fleet.client import FleetClient
from handctl.fleet.launch import (
    activate,
    free_port,
    hand_config,
    hand_daemon,
    loaded_profile,
    planner_config,
)
from handctl.simlaunch import SimulatorProcess

ROOT = Path(__file__).resolve().parents[1]
TICK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def window(args: argparse.Namespace, tmp: Path, bridge: bool, k: int) -> dict[str, Any]:
    """One window with a fresh simulator (a second daemon's activation on a simulator
    the first one left is not what is measured here)."""
    with SimulatorProcess(["hand", "--profile",
                           str(ROOT / "configs" / f"{args.profile}.toml")]) as sim:
        return _window(sim, args, tmp, bridge, k)


def _window(sim: SimulatorProcess, args: argparse.Namespace, tmp: Path, bridge: bool,
            k: int) -> dict[str, Any]:
    eps = {key: v for key, v in sim.endpoints.items() if key != "backdoor"}
    prof = loaded_profile(ROOT / "configs" / f"{args.profile}.toml", tmp / "p.toml",
                          args.host_latency_ms)
    port = free_port()
    sock = tmp / f"d{k}.sock"
    zcfg = hand_config(tmp / f"h{k}.json5", port) if bridge else None
    states = [0]
    daemon = hand_daemon(prof, eps, sock, zenoh=zcfg, name="h", rate_hz=args.rate,
                         state_hz=args.state_hz, activate=False)
    daemon.launch(60.0)
    with daemon:
        fleet = None
        if bridge:
            fleet = FleetClient(planner_config(tmp / f"pl{k}.json5", [port]))
            fleet.wait_for({"h"})
            lock = threading.Lock()

            def on_state(hand: str, msg: dict[str, Any]) -> None:
                with lock:
                    states[0] += 1

            fleet.on_state(on_state)
            fleet.on_events(lambda hand, msg: None)
            fleet.on_alive(lambda hand, up: None)
        try:
            with DaemonClient(sock, timeout_s=30.0) as local:
                activate(local.call, tries=5)
                time.sleep(1.0)
                loop0 = local.call("status", {"sections": ["loop"]})["loop"]
                c0, s0, t0, load0 = cpu_s(daemon.pid), states[0], time.monotonic(), \
                    os.getloadavg()[0]
                time.sleep(args.window)
                loop1 = local.call("status", {"sections": ["loop"]})["loop"]
                c1, s1, t1 = cpu_s(daemon.pid), states[0], time.monotonic()
        finally:
            if fleet is not None:
                fleet.close()
    cycles = loop1["cycles"] - loop0["cycles"]
    return {"bridge": bridge, "load_avg": load0, "cpu_daemon": (c1 - c0) / (t1 - t0),
            "cycles_per_s": cycles / (t1 - t0),
            "miss_fraction": (loop1["misses"] - loop0["misses"]) / cycles if cycles else None,
            "lateness_p99_ms": (loop1["lateness_s"]["p99"] or 0.0) * 1e3,
            "states_per_s": (s1 - s0) / (t1 - t0) if bridge else None}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--profile", default="ruth")
    p.add_argument("--rate", type=float, default=100.0)
    p.add_argument("--state-hz", type=float, default=50.0)
    p.add_argument("--host-latency-ms", type=float, default=10.0)
    p.add_argument("--windows", type=int, default=4, help="alternating off/on windows")
    p.add_argument("--window", type=float, default=6.0, help="seconds each")
    args = p.parse_args()
    out: dict[str, Any] = {"tool": "bench_bridge", "settings": vars(args), "windows": []}
    with tempfile.TemporaryDirectory(prefix="handctl-bridge-") as tmp:
        for k in range(args.windows):
            out["windows"].append(window(args, Path(tmp), bool(k % 2), k))
    for flag in (False, True):
        ws = [w for w in out["windows"] if w["bridge"] is flag]
        out["mean_" + ("with" if flag else "without")] = {
            key: sum(w[key] or 0.0 for w in ws) / len(ws)
            for key in ("cpu_daemon", "cycles_per_s", "miss_fraction", "lateness_p99_ms",
                        "load_avg")}
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
