"""CPU cost of the simulated TUM hand per simulated second, in one process: ONE JSON object.

``tools/bench_worlds.py`` runs the hand as its own process and reports its CPU
per simulated second, but on a shared machine that figure carries the load: a
simulator that falls behind (rtf < 1) spreads its per-wall-second costs (thread
wake-ups) over fewer simulated seconds. This tool measures the simulator's own
cost another way: the hand is built exactly as ``python -m firmware_sim hand
--profile configs/tum.toml`` builds it (``firmware_sim.hands.tum.build``, wire
timing on, the slcan pty, the load cell), but on a stepped clock advanced by
this loop, 5 ms per host cycle (the profile's 200 Hz) and never ahead of the
wall clock (the wire model runs on it). The host speaks raw LAWICEL on the pty
in the same thread: it reads every status line and sends a DriveCommand per
drive per cycle (close to the closing pressures, hold, open, again, as
bench_worlds does). Figures: ``sim_cpu_per_sim_s`` = the process's CPU time
minus the host code's own thread time, per simulated second (so the 1 ms
lock-step, the nodes, the world, the adapter's and the pty's threads, the load
cell); ``host_cpu_per_sim_s``; ``rtf``; statuses received, frames lost; the
load average before/after.

Usage: ``.venv/bin/python tools/bench_tum_cost.py [--seconds 10] [--output FILE]``.
"""

from __future__ import annotations

import os
import platform
import sys
import time
import tty
from pathlib import Path
from typing import Any

from firmware_sim.clock import SteppedClock
from firmware_sim.hands import tum
from firmware_sim.hands.base import HandOptions
from firmware_sim.hands.profile import read_profile
from handctl.cli_support import ArgumentParser, output_file, positive_float, print_json, run
from handctl.fileio import atomic_write_text
from protocols.hydraulic.frames import (
    CommandFrame,
    DriveMode,
    FrameError,
    StatusFrame,
    decode_frame,
    encode_command,
)

PROFILE = Path(__file__).resolve().parents[1] / "configs" / "tum.toml"
CYCLE_S = 0.005
CLOSE_BAR = {"basic_1": 8.0, "basic_2": 8.0, "middle": 12.0}
SPEED = {"basic_1": 0.002, "basic_2": 0.002, "middle": 0.004}


class RawHost:
    """The host side on the pty: LAWICEL lines in, DriveCommands out (non-blocking)."""

    def __init__(self, path: str, cylinders: dict[int, str]) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self.fd)
        self.cylinders = cylinders
        self.pressure = dict.fromkeys(cylinders, 0.0)
        self.statuses = 0
        self.buffer = b""
        os.write(self.fd, b"C\rS8\rO\r")

    def cycle(self, t_s: float, k: int) -> None:
        try:
            while chunk := os.read(self.fd, 65536):
                self.buffer += chunk
        except BlockingIOError:
            pass
        *lines, self.buffer = self.buffer.split(b"\r")
        for line in lines:
            if line[:1] == b"t" and len(line) >= 5:
                n = int(line[4:5], 16)
                try:
                    frame = decode_frame(int(line[1:4], 16), bytes.fromhex(
                        line[5:5 + 2 * n].decode("ascii")))
                except (FrameError, ValueError):
                    continue
                if isinstance(frame, StatusFrame):
                    self.pressure[frame.node] = frame.pressure_bar
                    self.statuses += 1
        closing = (t_s % 4.0) < 3.0
        out = []
        for node, cyl in self.cylinders.items():
            push = closing and self.pressure[node] < CLOSE_BAR[cyl]
            v = SPEED[cyl] if push else (0.0 if closing else -SPEED[cyl])
            ident, data = encode_command(CommandFrame(node, DriveMode.VELOCITY, v, True, k % 256))
            out.append(f"t{ident:03X}{len(data)}{data.hex().upper()}\r")
        os.write(self.fd, "".join(out).encode("ascii"))

    def close(self) -> None:
        os.close(self.fd)


def measure(seconds: float) -> dict[str, Any]:
    """Run the hand ``seconds`` of simulated time; the figures (module docstring)."""
    profile = read_profile(PROFILE)
    clock = SteppedClock()
    hand = tum.build(profile, HandOptions(clock=clock, wire_timing=True), None)
    load0 = os.getloadavg()[0]
    try:
        bus = hand.buses[profile.bus_of_kind("can").name]
        assert isinstance(bus, tum.CanHandBus)
        cylinders = {n: c for n, (_, c) in
                     tum._drive_map(profile, profile.joints_on(bus.name)).items()}
        host = RawHost(bus.adapter.path, cylinders)
        time.sleep(0.05)  # the adapter opens
        cpu0, wall0, host_cpu = time.process_time(), time.monotonic(), 0.0
        k, t = 0, 0.0
        while t < seconds - 1e-9:
            h0 = time.thread_time()
            host.cycle(t, k)
            host_cpu += time.thread_time() - h0
            clock.advance(CYCLE_S)
            k, t = k + 1, t + CYCLE_S
            ahead = wall0 + t - time.monotonic()
            if ahead > 0:  # never ahead of the wall clock: the wire model runs on it
                time.sleep(ahead)
        cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
        host.close()
        stats = bus.adapter.stats()
    finally:
        for b in hand.buses.values():
            b.close()
    return {"sim_seconds": round(t, 3), "sim_cpu_per_sim_s": round((cpu - host_cpu) / t, 4),
            "host_cpu_per_sim_s": round(host_cpu / t, 4), "rtf": round(t / wall, 3),
            "statuses_received": host.statuses, "frames_lost": stats["frames_lost"],
            "load_1min": [round(load0, 2), round(os.getloadavg()[0], 2)]}


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="bench_tum_cost", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=positive_float, default=10.0,
                        help="simulated seconds (default 10)")
    parser.add_argument("--output", type=output_file, default=None,
                        help="also write the JSON here")
    args = parser.parse_args(argv)

    def body() -> int:
        result = {"command": " ".join(["tools/bench_tum_cost.py", *(argv or sys.argv[1:])]),
                  "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
                  "tum": measure(args.seconds)}
        print_json(result)
        if args.output is not None:
            import json

            atomic_write_text(args.output, json.dumps(result, indent=2) + "\n")
        return 0

    return run("bench_tum_cost", body)


if __name__ == "__main__":
    sys.exit(main())
