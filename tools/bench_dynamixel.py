"""Benchmark the Dynamixel stack on this machine; prints one JSON object.

    .venv/bin/python tools/bench_dynamixel.py [--cycles 2000]
                                              [--only a,b,c,sdk,hand,wait,scan,replies]

Every figure comes from a simulator run as a child process
(``python -m firmware_sim dynamixel``), reached through its pty like hardware.
Timing figures depend on the machine's load (other processes share the CPUs):
compare ratios measured in the same run, and re-run on a quiet machine for
absolute numbers.

(a) ``host_us_per_cycle``: host CPU time (this process only) per SYNC_READ
    Present Position + SYNC_WRITE Goal Position cycle (``DynamixelBus.sync_read``
    / ``sync_write``), N = 3, 6, 12, wire timing off: the median over 5 blocks
    of cycles, the blocks' range in ``host_us_per_cycle_range``.
(b) ``rate_hz``: the same cycle with honest wire timing at 1 Mbps, Return Delay
    Time 0, against the wire-time limit (protocols.dynamixel.wire,
    reference §5: T = t_b·bytes + N·(RDT + t_proc)); ``theoretical`` includes the
    firmware turnaround t_proc the simulator models for the model
    (firmware_sim/devices/dynamixel models: no bus can beat it), ``wire_only``
    leaves it out; ``fraction`` = achieved / theoretical.
(c) ``parser_packets_per_s``: Protocol 2.0 stream parser throughput.
(sdk) ``vs_sdk``: ROBOTIS ``dynamixel-sdk`` as a peer on the same simulator in
    the same run, blocks alternating: N = 3 at 1 Mbps, SYNC_READ Present Position
    + SYNC_WRITE Goal Position (handctl: a compiled group read/write). Rates,
    CPU per cycle, p99 cycle time, and the ratios handctl/SDK.
(hand) ``hand_16_at_4M``: 16 servos (IDs 0-15) at 4 Mbps, Return Delay Time 0,
    FAST_SYNC_READ of Present Current + Velocity + Position (10 bytes) and
    SYNC_WRITE of the 16 goal positions: handctl's whole-hand path
    (``group_reader``/``group_writer``) and the SDK's ``fastSyncRead`` +
    ``GroupSyncWrite``, the same way.
(wait) ``wait_modes``: how the host waits for a reply (SerialPort.wait):
    ``kernel`` (sleep until the expected bytes are there: the default),
    ``chunks`` (wake per chunk), ``spin`` (poll without sleeping, as the SDK
    does), on the N = 3 / 1 Mbps cycle of (sdk).
(scan) ``scan_16_at_4M_s``: a broadcast-PING scan of all IDs (0-252) finding
    the 16 servos of (hand).
(replies) ``sim_replies``: the simulator's two ways of sending a reply, two
    simulator processes side by side, blocks alternating (the same load for
    both): ``inline`` (paced by the reader thread that decoded the request, the
    default) and ``writer`` (handed to the pty's writer thread:
    ``INLINE_REPLIES=False``, set in the child through tools/profiling). The N = 3
    / 1 Mbps cycle of (sdk) and the 16-servo cycle of (hand), handctl as the
    client; per variant the rate, host CPU, reply lateness and the simulator's
    CPU per cycle (/proc).
(``--compare SETTINGS``) ``sim_compare``: the same side-by-side run of the simulator
    as it is against one with module constants set (e.g.
    ``firmware_sim.transports.pacing.IDLE_WORK_MIN_S=1.0``), to measure a change
    under the same load.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from firmware_sim.devices.dynamixel.models import model_number, servo_model
from handctl.drivers.dynamixel import DynamixelBus
from handctl.simlaunch import SimulatorProcess
from protocols.dynamixel import protocol2 as p2
from protocols.dynamixel.parser2 import Protocol2Parser
from protocols.dynamixel.wire import sync_cycle_rate_hz
from protocols.endpoint import Endpoint

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_loops import HandctlLoop, Loop, SdkLoop, _blocks, _wait_loops

BAUD = 1_000_000
BLOCKS = 5  # each figure is the median over this many blocks of cycles (spread reported)
MODEL = "XM430-W350"


@contextmanager
def _simulator(ids: str, baud: int, *extra: str) -> Iterator[str]:
    args = ["dynamixel", "--model", MODEL, "--ids", ids, "--baud", str(baud), *extra]
    with SimulatorProcess(args) as sim:
        yield sim.endpoints["dynamixel"]


def _t_proc() -> float:
    return servo_model(model_number(MODEL, 2)).processing_time_s


def _zero_return_delay(bus: DynamixelBus, ids: list[int]) -> None:
    for i in ids:
        bus.write(i, "Return Delay Time", 0)
    bus.return_delay_s = 0.0


def _cycle_blocks(bus: DynamixelBus, ids: list[int], cycles: int
                  ) -> tuple[list[float], list[float]]:
    """CPU and wall seconds per cycle for each of BLOCKS blocks of ``cycles // BLOCKS``."""
    goals = {i: v["Present Position"] for i, v in bus.sync_read(ids, "Present Position").items()}
    for _ in range(50):  # warm up caches and the simulator
        bus.sync_read(ids, "Present Position")
        bus.sync_write("Goal Position", goals)
    per_block = max(1, cycles // BLOCKS)
    cpu, wall = [], []
    for _ in range(BLOCKS):
        cpu0, wall0 = time.process_time(), time.perf_counter()
        for _ in range(per_block):
            bus.sync_read(ids, "Present Position")
            bus.sync_write("Goal Position", goals)
        cpu.append((time.process_time() - cpu0) / per_block)
        wall.append((time.perf_counter() - wall0) / per_block)
    return cpu, wall


def bench_host_cpu(n: int, cycles: int) -> dict[str, float]:
    """(a) host CPU µs per cycle with wire timing off: median and range over blocks."""
    with _simulator(f"1-{n}", BAUD, "--no-wire-timing") as port, \
            DynamixelBus(port, BAUD, host_latency_s=0.05) as bus:
        ids = [r.id for r in bus.scan(max_id=n + 2)]
        cpu, _ = _cycle_blocks(bus, ids, cycles)
    us = [c * 1e6 for c in cpu]
    return {"median": round(statistics.median(us), 1), "min": round(min(us), 1),
            "max": round(max(us), 1)}


def bench_rate(n: int, cycles: int) -> dict[str, float]:
    """(b) achieved vs theoretical cycle rate, wire timing on, Return Delay Time 0."""
    with _simulator(f"1-{n}", BAUD) as port, \
            DynamixelBus(port, BAUD, host_latency_s=0.05) as bus:
        ids = [r.id for r in bus.scan(max_id=n + 2)]
        _zero_return_delay(bus, ids)
        _, wall = _cycle_blocks(bus, ids, cycles)
    t_proc = _t_proc()
    rates = [1.0 / w for w in wall]
    achieved = statistics.median(rates)
    theoretical = sync_cycle_rate_hz(n, 4, 4, BAUD, 0.0, processing_s=t_proc)
    return {"achieved": round(achieved, 1), "achieved_min": round(min(rates), 1),
            "achieved_max": round(max(rates), 1), "theoretical": round(theoretical, 1),
            "wire_only": round(sync_cycle_rate_hz(n, 4, 4, BAUD, 0.0), 1),
            "t_proc_us": round(t_proc * 1e6, 1), "fraction": round(achieved / theoretical, 3)}


def bench_parser(packets: int = 200_000) -> float:
    """(c) status packets parsed per second."""
    one = p2.StatusPacket(1, 0, bytes((0x00, 0x08, 0x00, 0x00))).encode()
    stream = one * packets
    chunks = [stream[i:i + 4096] for i in range(0, len(stream), 4096)]
    parser = Protocol2Parser()
    t0 = time.perf_counter()
    count = 0
    for chunk in chunks:
        count += len(parser.feed(chunk))
    elapsed = time.perf_counter() - t0
    assert count == packets, (count, packets)
    return packets / elapsed


def _versus(n: int, baud: int, items: list[str], fast: bool, cycles: int,
            extra_loops: Callable[[DynamixelBus, list[int]], list[Loop]] | None = None
            ) -> dict[str, Any]:
    first = 0 if n > 3 else 1
    ids = list(range(first, first + n))
    with _simulator(f"{first}-{first + n - 1}", baud) as endpoint, \
            DynamixelBus(endpoint, baud, host_latency_s=0.05) as bus:
        _zero_return_delay(bus, ids)
        reader_items = [bus.table(ids[0]).item(i) for i in items]
        address = min(i.address for i in reader_items)
        length = max(i.address + i.size for i in reader_items) - address
        ours = HandctlLoop(bus, ids, items, fast)
        sdk = SdkLoop(Endpoint.parse(endpoint).address, baud, ids, address, length, fast)
        try:
            result = _blocks([ours, sdk], cycles)
            extra = _blocks(extra_loops(bus, ids), cycles) if extra_loops else None
        finally:
            sdk.close()
    t_proc = _t_proc()
    limit = sync_cycle_rate_hz(n, length, 4, baud, 0.0, processing_s=t_proc, fast=fast)
    h, s = result["handctl"], result["sdk"]
    out: dict[str, Any] = {
        "servos": n, "baud": baud, "read": f"{'FAST_' if fast else ''}SYNC_READ {length} bytes",
        "handctl": h, "sdk": s,
        # the wire-time limit counts the servo turnaround the simulator models (t_proc
        # per status, Return Delay Time 0): no client can beat it on this simulator
        "limit_hz": round(limit, 1), "t_proc_us": round(t_proc * 1e6, 1),
        "wire_only_limit_hz": round(sync_cycle_rate_hz(n, length, 4, baud, 0.0, fast=fast), 1),
        "ratio_rate_handctl_over_sdk": round(h["rate_hz"] / s["rate_hz"], 3),
        "ratio_cpu_handctl_over_sdk": round(h["cpu_us_per_cycle"] / s["cpu_us_per_cycle"], 3),
        "fraction_of_limit_handctl": round(h["rate_hz"] / limit, 3),
        "fraction_of_limit_sdk": round(s["rate_hz"] / limit, 3),
    }
    if extra is not None:
        out["wait_modes"] = extra
    return out


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@contextmanager
def _variant_simulator(ids: str, baud: int, settings: str) -> Iterator[tuple[str, int]]:
    """A simulator child with module constants set (``HANDCTL_BENCH_SET``); yields its
    endpoint and pid."""
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "profiling")
    saved = {k: os.environ.get(k) for k in ("PYTHONPATH", "HANDCTL_BENCH_SET")}
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (here, saved["PYTHONPATH"]) if p)
    os.environ["HANDCTL_BENCH_SET"] = settings
    try:
        sim = SimulatorProcess(["dynamixel", "--model", MODEL, "--ids", ids, "--baud",
                                str(baud)])
        sim.start()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    try:
        assert sim.pid is not None
        yield sim.endpoints["dynamixel"], sim.pid
    finally:
        sim.stop()


def bench_variants(n: int, baud: int, items: list[str], fast: bool, cycles: int,
                   variants: dict[str, str]) -> dict[str, Any]:
    """Two simulator processes side by side, each with its module settings
    (``HANDCTL_BENCH_SET``), handctl's cycle on each in alternating blocks (the same
    load for both): rate, host CPU, reply lateness, simulator CPU per cycle."""
    first = 0 if n > 3 else 1
    ids = list(range(first, first + n))
    spec = f"{first}-{first + n - 1}"
    (name_a, set_a), (name_b, set_b) = variants.items()
    with _variant_simulator(spec, baud, set_a) as (ep_a, pid_a), \
            _variant_simulator(spec, baud, set_b) as (ep_b, pid_b), \
            DynamixelBus(ep_a, baud, host_latency_s=0.05) as bus_a, \
            DynamixelBus(ep_b, baud, host_latency_s=0.05) as bus_b:
        loops: list[Loop] = []
        for name, bus in ((name_a, bus_a), (name_b, bus_b)):
            _zero_return_delay(bus, ids)
            loop = HandctlLoop(bus, ids, items, fast)
            loop.name = name
            loops.append(loop)
        cpu0 = {name_a: _cpu_s(pid_a), name_b: _cpu_s(pid_b)}
        result = _blocks(loops, cycles)
        cpu1 = {name_a: _cpu_s(pid_a), name_b: _cpu_s(pid_b)}
    per_block = max(1, cycles // 4)
    for name, r in result.items():
        r["sim_cpu_us_per_cycle"] = round((cpu1[name] - cpu0[name]) / (4 * per_block) * 1e6, 1)
    return {"servos": n, "baud": baud, "settings": variants, **result,
            f"ratio_rate_{name_a}_over_{name_b}": round(result[name_a]["rate_hz"]
                                                        / result[name_b]["rate_hz"], 3)}


def bench_replies(n: int, baud: int, items: list[str], fast: bool, cycles: int
                  ) -> dict[str, Any]:
    """(replies) inline vs writer-thread replies, alternating blocks (module docstring)."""
    flag = "firmware_sim.devices.dynamixel.bus.INLINE_REPLIES"
    return bench_variants(n, baud, items, fast, cycles,
                          {"inline": f"{flag}=True", "writer": f"{flag}=False"})


def bench_scan(cycles: int) -> float:
    """(scan) seconds of a broadcast scan of IDs 0..252 finding 16 servos at 4 Mbps."""
    with _simulator("0-15", 4_000_000) as endpoint, \
            DynamixelBus(endpoint, 4_000_000, host_latency_s=0.02) as bus:
        t0 = time.monotonic()
        found = bus.scan()
        elapsed = time.monotonic() - t0
    assert [r.id for r in found] == list(range(16)), found
    return elapsed


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--cycles", type=int, default=2000)
    ap.add_argument("--only", default="a,b,c,sdk,hand,wait,scan,replies",
                    help="comma-separated sections to run (default all)")
    ap.add_argument("--compare", metavar="MODULE.ATTR=VALUE[,...]", default=None,
                    help="also compare the simulator as it is ('default') with one with "
                         "these module settings ('variant'), side by side (sim_compare)")
    args = ap.parse_args()
    if args.cycles <= 0:
        ap.error(f"argument --cycles: must be a positive integer, got {args.cycles}")
    only = set(args.only.split(","))
    # absolute figures follow the machine's load: it is reported at both ends of the run
    result: dict[str, Any] = {"load_average_start": [round(x, 2) for x in os.getloadavg()]}
    if "a" in only:
        host = {str(n): bench_host_cpu(n, args.cycles) for n in (3, 6, 12)}
        result["host_us_per_cycle"] = {n: h["median"] for n, h in host.items()}
        result["host_us_per_cycle_range"] = {n: [h["min"], h["max"]] for n, h in host.items()}
    if "b" in only:
        result["rate_hz"] = {str(n): bench_rate(n, max(200, args.cycles // 4)) for n in (3, 6, 12)}
    if "c" in only:
        result["parser_packets_per_s"] = round(bench_parser())
    if "sdk" in only or "wait" in only:
        result["vs_sdk"] = _versus(3, BAUD, ["Present Position"], False, args.cycles,
                                   _wait_loops if "wait" in only else None)
        if "wait" in only:
            result["wait_modes"] = result["vs_sdk"].pop("wait_modes")
    if "hand" in only:
        result["hand_16_at_4M"] = _versus(
            16, 4_000_000, ["Present Current", "Present Velocity", "Present Position"], True,
            args.cycles)
    if "replies" in only:
        result["sim_replies"] = {
            "3_at_1M": bench_replies(3, BAUD, ["Present Position"], False, args.cycles),
            "16_at_4M": bench_replies(16, 4_000_000, ["Present Current", "Present Velocity",
                                                      "Present Position"], True, args.cycles)}
    if args.compare:
        pair = {"default": "", "variant": args.compare}
        result["sim_compare"] = {
            "3_at_1M": bench_variants(3, BAUD, ["Present Position"], False, args.cycles, pair),
            "16_at_4M": bench_variants(16, 4_000_000, ["Present Current", "Present Velocity",
                                                       "Present Position"], True, args.cycles,
                                       pair)}
    if "scan" in only:
        result["scan_16_at_4M_s"] = round(bench_scan(args.cycles), 3)
    result["command"] = " ".join([os.path.basename(sys.executable), *sys.argv])
    result["machine"] = (f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} "
                         f"cpu, Python {platform.python_version()}, load average "
                         f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
