"""Real-time factor of each whole-hand simulator under a daemon-like host loop: ONE JSON object.

For each hand, ``python -m firmware_sim hand --profile configs/<hand>.toml`` runs as a
child process with wire timing on (as the demo starts it), and this process drives
it at the profile's ``loop_rate_hz`` on absolute deadlines (skipping, never
bursting, after an overrun) doing what the control daemon will do each cycle:

* ruth, srrs: one (fast) sync read of every joint and one sync write of the goals
  (:class:`DynamixelActuators`): close until the grasp is detected, hold, then move
  the palm (ruth) or squeeze and relax the fingers (srrs) with the object held;
* heidari: Maestro targets for both channels (:class:`MaestroActuators`): close and
  open the tendons in turn;
* tum: 12 drives' status frames in, a command to every drive per frame out
  (:class:`HydraulicActuators`, the law runs on each sample): close to the closing
  pressures, hold, open, again.

Figures per hand, read from the simulator's backdoor ``stats`` at the start and end
of the run: ``rtf`` = simulated time advanced / wall time (the simulator keeps up
with real time when it is 1; below 1 it falls behind), ``sim_cpu_per_wall`` (the
simulator process's CPU seconds per wall second, all its threads),
``sim_cpu_per_sim_s`` (its CPU seconds per simulated second: the cost, which
depends little on how much CPU the machine had to give; quote it next to the rtf),
``sim_capacity_x`` = 1 / that (how many times real time one free core would carry
it; the simulator is one Python process, so its threads share one core's worth
under the GIL) and ``load_1min`` (the machine's 1-minute load average before and
after the hand's run: on a shared machine the rtf says more about the load than
about the simulator). Host side: achieved loop rate, deadline misses, cycle time
p50/p99/max, host CPU per wall second, faults the drivers reported. TUM adds
``max_lag_s``: the worst lag of the drives' 1 ms lock-step behind the wall clock.

Usage: ``.venv/bin/python tools/bench_worlds.py [--hands ruth,srrs,heidari,tum]
[--seconds 10] [--output FILE]``. Timing depends on the machine's load: run it on
a quiet machine for figures to quote.
"""

from __future__ import annotations

import math
import os
import platform
import sys
import time
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from handctl.actuator import Sample, Setpoint
from handctl.backdoor import SimulatorBackdoor
from handctl.cli_support import ArgumentParser, output_file, positive_float, print_json, run
from handctl.fileio import atomic_write_text
from handctl.simlaunch import SimulatorProcess

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
HANDS = ("ruth", "srrs", "heidari", "tum")


class HostLoop:
    """One cycle of the daemon's work on a hand's drivers (subclasses per hand kind)."""

    def __init__(self, hand: str, endpoints: dict[str, Any],
                 door: SimulatorBackdoor | None = None) -> None:
        self.hand = hand
        self.door = door
        self.faults = 0
        self.fault_kinds: dict[str, int] = {}
        self.actuators: Any = None

    def cycle(self, t_s: float) -> None:
        raise NotImplementedError

    def read(self) -> Sample:
        sample: Sample = self.actuators.read(time.monotonic() + 0.02)
        self.faults += len(sample.faults)
        for f in sample.faults:
            self.fault_kinds[f.kind] = self.fault_kinds.get(f.kind, 0) + 1
        return sample

    def close(self) -> None:
        self.actuators.close()


class DynamixelLoop(HostLoop):
    """Sync read + sync write per cycle: close to a grasp, hold, then move."""

    def __init__(self, hand: str, endpoints: dict[str, Any],
                 door: SimulatorBackdoor | None = None) -> None:
        super().__init__(hand, endpoints, door)
        from handctl.drivers.dynamixel import DynamixelBus
        from handctl.drivers.dynamixel.actuators import DynamixelActuators

        joints = _dynamixel_joints(hand)
        # The first transactions on a fresh connection take 20-100 ms (first-use costs on
        # both sides, measured against the plain dynamixel simulator too): warm up with a
        # patient bus, then loop with the profile's 2 ms FTDI allowance plus 3 ms for a
        # loaded machine's scheduling.
        with DynamixelBus(endpoints["dxl"], return_delay_s=0.0, host_latency_s=0.5) as warm:
            for j in joints:
                warm.ping(j.servo_id)
        bus = DynamixelBus(endpoints["dxl"], return_delay_s=0.0, host_latency_s=0.005)
        self.actuators = DynamixelActuators(bus, joints)
        self.actuators.enable()
        self.names = [j.name for j in joints]
        self.closing = {"ruth": {"tendon": (math.radians(150.0), 0.6)},
                        "srrs": {n: (math.radians(35.0), 0.27) for n in self.names}}[hand]
        self.held: dict[str, float] | None = None
        self.t_held = 0.0
        self.still = 0
        self.start = self.actuators.read(time.monotonic() + 0.1).position.copy()

    def cycle(self, t_s: float) -> None:
        s = self.read()
        if self.held is None:
            rows = [s.joints.index(n) for n in self.closing]
            limits = np.array([e for _, e in self.closing.values()])
            stopped = (np.all(np.abs(s.velocity[rows]) < 0.05)
                       and np.all(s.effort[rows] > 0.8 * limits)
                       and np.all(np.abs(s.position[rows] - self.start[rows]) > 0.09))
            self.still = self.still + 1 if stopped else 0
            if (self.still >= 5 or t_s > 3.0) and np.all(np.isfinite(s.position[rows])):
                self.held = {n: float(s.position[s.joints.index(n)]) for n in self.closing}
                self.t_held = t_s
            goals = {n: Setpoint(position=q, effort=e) for n, (q, e) in self.closing.items()}
        else:
            # after 1 s of holding (the object is lifted / let go), move smoothly from rest
            moving = max(0.0, t_s - self.t_held - 1.0)
            wave = math.sin(2.0 * math.pi * 0.25 * moving)
            effort = {n: e for n, (_, e) in self.closing.items()}
            goals = {n: Setpoint(position=q, effort=effort[n]) for n, q in self.held.items()}
            if self.hand == "ruth":
                for n in ("palm_left", "palm_right"):
                    goals[n] = Setpoint(position=math.radians(90.0 + 10.0 * wave))
            else:  # squeeze and relax the held grasp (0.5 ± 0.5° beyond where it stopped:
                # below the current limit, so no Overload alert)
                squeeze = math.radians(0.5 + 0.5 * wave)
                goals = {n: Setpoint(position=q + squeeze, effort=effort[n])
                         for n, q in self.held.items()}
        self.actuators.command(goals)


class MaestroLoop(HostLoop):
    """Maestro targets per cycle: the tendons close and open in turn (2 s each)."""

    def __init__(self, hand: str, endpoints: dict[str, Any],
                 door: SimulatorBackdoor | None = None) -> None:
        super().__init__(hand, endpoints, door)
        from handctl.drivers.maestro import Maestro
        from handctl.drivers.maestro_actuators import MaestroActuators
        from handctl.hands.heidari import load_profile

        profile = load_profile(CONFIGS / "heidari.toml")
        maestro = Maestro(endpoints["maestro"], calibration={
            profile.channels[f]: profile.calibrations[f] for f in ("thumb", "index")})
        self.actuators = MaestroActuators(maestro)
        self.open = {j.name: (j.lower + j.upper) / 2.0 for j in self.actuators.joints}
        self.span = {j.name: 0.4 * (j.upper - j.lower) for j in self.actuators.joints}

    def cycle(self, t_s: float) -> None:
        self.read()
        phase = 0.5 - 0.5 * math.cos(2.0 * math.pi * t_s / 4.0)
        self.actuators.command({n: Setpoint(position=self.open[n] + phase * self.span[n])
                                for n in self.open})


class CanLoop(HostLoop):
    """Status frames in, a command per drive per frame out: close, hold, open, again."""

    CLOSE_BAR: ClassVar[dict[str, float]] = {"basic_1": 8.0, "basic_2": 8.0, "middle": 12.0}
    SPEED: ClassVar[dict[str, float]] = {"basic_1": 0.002, "basic_2": 0.002, "middle": 0.004}

    def __init__(self, hand: str, endpoints: dict[str, Any],
                 door: SimulatorBackdoor | None = None) -> None:
        super().__init__(hand, endpoints, door)
        from handctl.drivers.hydraulic import DriveNetwork
        from handctl.drivers.hydraulic_actuators import HydraulicActuators
        from handctl.hands.tum import load_profile
        from handctl.transports.can_bus import CanBus

        profile = load_profile(CONFIGS / "tum.toml")
        network = DriveNetwork(CanBus(endpoints["can"]))
        self.actuators = HydraulicActuators(network, profile.make_drives(network),
                                            profile.limits.to_limits())
        self.actuators.enable()
        self.names = [j.name for j in self.actuators.joints]

    def cycle(self, t_s: float) -> None:
        s = self.read()
        p = s.extra["pressure_bar"]
        closing = (t_s % 4.0) < 3.0
        goals = {}
        for k, name in enumerate(self.names):
            cyl = name.split("_", 1)[1]
            push = closing and p[k] < self.CLOSE_BAR[cyl]
            goals[name] = Setpoint(velocity=self.SPEED[cyl] if push else
                                   (0.0 if closing else -self.SPEED[cyl]))
        try:
            self.actuators.command(goals)
        except Exception:  # a push refused on stale feedback (LimitError): counted
            self.faults += 1


#: hand -> its host loop (a new hand kind is one entry)
LOOPS: dict[str, Callable[[str, dict[str, Any], SimulatorBackdoor | None], HostLoop]] = {
    "ruth": DynamixelLoop, "srrs": DynamixelLoop, "heidari": MaestroLoop, "tum": CanLoop}


def _dynamixel_joints(hand: str) -> list[Any]:
    from handctl.drivers.dynamixel.joints import DynamixelJoint
    from protocols.dynamixel.items import OperatingMode

    modes = {"position": OperatingMode.POSITION,
             "current_position": OperatingMode.CURRENT_BASED_POSITION}
    data = tomllib.loads((CONFIGS / f"{hand}.toml").read_text())
    out = []
    for name, j in data["joint"].items():
        v = j.get("max_velocity_deg_s")
        out.append(DynamixelJoint(
            name, j["id"], math.radians(j["lower_deg"]), math.radians(j["upper_deg"]),
            int(modes[j.get("mode", "position")]), effort_limit=j.get("max_current_a"),
            velocity_limit=None if v is None else math.radians(v),
            zero=math.radians(j.get("zero_deg", 0.0)), reversed=j.get("sign", 1) == -1))
    return out


def _loop_rate(hand: str) -> float:
    data = tomllib.loads((CONFIGS / f"{hand}.toml").read_text())
    rate = data.get("loop_rate_hz")
    if rate is None:  # an older profile shape
        rate = data.get("can", {}).get("rate_hz", 50.0 if hand == "heidari" else 200.0)
    return float(rate)


def bench_hand(hand: str, seconds: float) -> dict[str, Any]:
    """Run ``hand``'s simulator and its host loop for ``seconds``; the figures."""
    rate = _loop_rate(hand)
    period = 1.0 / rate
    load_before = os.getloadavg()[0]
    with SimulatorProcess(["hand", "--profile", str(CONFIGS / f"{hand}.toml")]) as sim:
        door = SimulatorBackdoor(sim.endpoints["backdoor"])
        loop = LOOPS[hand](hand, sim.endpoints, door)
        try:
            time.sleep(0.2)
            before = door.call("stats")
            cpu0 = time.process_time()
            t0 = time.monotonic()
            durations, misses, cycles = [], 0, 0
            next_t = t0
            while True:
                now = time.monotonic()
                if now - t0 >= seconds:
                    break
                start = time.monotonic()
                loop.cycle(start - t0)
                durations.append(time.monotonic() - start)
                cycles += 1
                next_t += period
                now = time.monotonic()
                if now > next_t:  # overran: skip the missed cycles, never burst
                    misses += 1
                    next_t += math.ceil((now - next_t) / period) * period
                time.sleep(max(0.0, next_t - time.monotonic()))
            wall = time.monotonic() - t0
            host_cpu = time.process_time() - cpu0
            after = door.call("stats")
            truth = door.call("truth")["truth"]
        finally:
            loop.close()
            door.close()
    sim_wall = after["wall_s"] - before["wall_s"]
    sim_s = after["sim_s"] - before["sim_s"]
    sim_cpu_s = after["cpu_s"] - before["cpu_s"]
    d_ms = np.array(durations) * 1e3
    out: dict[str, Any] = {
        "loop_rate_hz": rate, "seconds": round(wall, 3),
        "rtf": round(sim_s / sim_wall, 4),
        # the 1-minute load average before and after this hand's run: rtf and the host's
        # figures depend on it (2 cores shared), the CPU cost per simulated second hardly
        "load_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "sim_cpu_per_wall": round(sim_cpu_s / sim_wall, 3),
        "sim_cpu_per_sim_s": round(sim_cpu_s / sim_s, 3) if sim_s > 0 else None,
        "sim_capacity_x": round(sim_s / sim_cpu_s, 2) if sim_cpu_s > 0 else None,
        "host": {"achieved_hz": round(cycles / wall, 2), "misses": misses,
                 "miss_fraction": round(misses / max(cycles, 1), 5),
                 "cycle_ms_p50": round(float(np.percentile(d_ms, 50)), 3),
                 "cycle_ms_p99": round(float(np.percentile(d_ms, 99)), 3),
                 "cycle_ms_max": round(float(d_ms.max()), 3),
                 "cpu_per_wall": round(host_cpu / wall, 3), "faults_reported": loop.faults,
                 "fault_kinds": loop.fault_kinds},
        "world": {"contacts": len(truth.get("contacts", [])),
                  "events": len(truth.get("events", []))},
    }
    if "max_lag_s" in after:
        out["max_lag_s"] = round(after["max_lag_s"], 4)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="bench_worlds", description=__doc__.splitlines()[0])
    parser.add_argument("--hands", default=",".join(HANDS),
                        help=f"comma-separated hands (default {','.join(HANDS)})")
    parser.add_argument("--seconds", type=positive_float, default=10.0,
                        help="host loop run per hand, s (default 10)")
    parser.add_argument("--output", type=output_file, default=None,
                        help="also write the JSON here")
    args = parser.parse_args(argv)
    hands = [h.strip() for h in args.hands.split(",") if h.strip()]
    bad = [h for h in hands if h not in LOOPS]
    if bad:
        parser.error(f"--hands: unknown hand(s) {', '.join(bad)}; known: {', '.join(LOOPS)}")

    def body() -> int:
        result: dict[str, Any] = {
            "command": " ".join(["tools/bench_worlds.py", *(argv or sys.argv[1:])]),
            "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                        "load_average": [round(v, 2) for v in os.getloadavg()]},
            "hands": {hand: bench_hand(hand, args.seconds) for hand in hands}}
        result["machine"]["load_average_after"] = [round(v, 2) for v in os.getloadavg()]
        print_json(result)
        if args.output is not None:
            import json

            atomic_write_text(args.output, json.dumps(result, indent=2) + "\n")
        return 0

    return run("bench_worlds", body)


if __name__ == "__main__":
    sys.exit(main())
