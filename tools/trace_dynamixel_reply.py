"""Where one Dynamixel transaction's time goes, host and simulator; prints one JSON object.

    .venv/bin/python tools/trace_dynamixel_reply.py [--servos 3|16] [--cycles 2000]

A simulated bus (XM430-W350, Return Delay Time 0; 3 servos at 1 Mbps or 16 at
4 Mbps) runs in a child process with its pty endpoint instrumented (every chunk
read, every reply handed over, every write to the pty stamped with
``time.monotonic()``, one clock for every process of the machine); the host runs
handctl's group read (Present Position; for 16 servos FAST_SYNC_READ of current,
velocity and position) and group write in this process, stamping each request it
writes and each reply it has. Per cycle (p50 / mean / p90, µs):

* ``host_write_to_sim_read``: the request written -> the simulator's reader has it
  (the reader's wake-up);
* ``sim_read_to_reply_ready``: -> the reply built (decoding, physics catch-up, the
  firmware's work) and handed to the pty;
* ``host_write_to_last_byte``: -> the reply's last byte written by the simulator
  (the wire time of request and reply is the floor: ``wire_us``);
* ``last_byte_to_host``: -> the host has the whole reply (the host's wake-up).

Also the CPU per cycle of each process. The machine is shared: the figures are
what this load gives (``load``), compare them in one run.
"""

from __future__ import annotations

import bisect
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from handctl.drivers.dynamixel import DynamixelBus

CHILD = r'''
import json, signal, sys, time, os
import firmware_sim.transports.pty_serial as ps
from firmware_sim.devices.dynamixel import SimulatedDynamixelBus
ids, baud, out = json.loads(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
rec = {"read": [], "ready": [], "written": []}
E = ps.PtySerialEndpoint
handle, chain, here, write = E._handle_chunk, E.send_chain, E.transmit_here, E._write_master
def _handle(self, chunk):
    rec["read"].append(time.monotonic()); handle(self, chunk)
def _chain(self, parts):
    rec["ready"].append(time.monotonic()); chain(self, parts)
def _here(self, parts):
    rec["ready"].append(time.monotonic()); return here(self, parts)
def _write(self, data):
    write(self, data); rec["written"].append(time.monotonic())
E._handle_chunk, E.send_chain, E.transmit_here, E._write_master = _handle, _chain, _here, _write
bus = SimulatedDynamixelBus("XM430-W350", ids=ids, baud=baud)
for s in bus.servos.values():
    s.write_item(s.RETURN_DELAY, 0)
print(bus.path, flush=True)
def stop(*_):
    rec["cpu_s"] = time.process_time()
    with open(out, "w") as f:
        json.dump(rec, f)
    os._exit(0)
signal.signal(signal.SIGTERM, stop)
while True:
    time.sleep(1)
'''


def _stats(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    s = sorted(values)
    return {"p50": round(statistics.median(s) * 1e6, 1),
            "mean": round(statistics.fmean(s) * 1e6, 1),
            "p90": round(s[int(0.9 * (len(s) - 1))] * 1e6, 1)}


def trace(n: int, cycles: int) -> dict[str, Any]:
    baud = 1_000_000 if n == 3 else 4_000_000
    ids = [1, 2, 3] if n == 3 else list(range(16))
    items = (["Present Position"] if n == 3
             else ["Present Current", "Present Velocity", "Present Position"])
    root = str(Path(__file__).resolve().parent.parent)
    with tempfile.TemporaryDirectory(prefix="handctl-trace-") as tmp:
        out = os.path.join(tmp, "sim.json")
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            p for p in (root, os.environ.get("PYTHONPATH")) if p))
        child = subprocess.Popen([sys.executable, "-c", CHILD, json.dumps(ids), str(baud), out],
                                 stdout=subprocess.PIPE, text=True, env=env)
        try:
            assert child.stdout is not None
            path = child.stdout.readline().strip()
            with DynamixelBus(f"serial:{path}?baud={baud}", baud, host_latency_s=0.05) as bus:
                bus.return_delay_s = 0.0
                reader = bus.group_reader(ids, items, fast=n > 3)
                writer = bus.group_writer(ids, "Goal Position")
                reader.read()
                goals = reader.column("Present Position").copy()
                for _ in range(50):
                    reader.read()
                    writer.write(goals)
                port = bus.port
                plain_write = port.write
                sent: list[float] = []

                def stamped(data: bytes | bytearray | memoryview) -> None:
                    sent.append(time.monotonic())
                    plain_write(data)

                port.write = stamped  # type: ignore[method-assign, unused-ignore]
                got: list[float] = []
                cpu0, wall0 = time.process_time(), time.perf_counter()
                for _ in range(cycles):
                    reader.read()
                    got.append(time.monotonic())
                    writer.write(goals)
                wall = time.perf_counter() - wall0
                host_cpu = time.process_time() - cpu0
                wire_s = (len(reader._request.data) + reader._request.reply_bytes) \
                    * port.byte_time_s
        finally:
            child.terminate()
            child.wait(10)
        with open(out) as f:
            rec = json.load(f)
    read, ready, written = rec["read"], rec["ready"], rec["written"]
    d_read, d_ready, d_last, d_host = [], [], [], []
    for k in range(cycles):
        t = sent[2 * k]  # the read request of cycle k (the write follows it)
        i, j = bisect.bisect_left(read, t), bisect.bisect_left(ready, t)
        m = bisect.bisect_right(written, got[k]) - 1  # the last write before the host had it
        if i < len(read) and j < len(ready) and m >= 0 and written[m] >= t:
            d_read.append(read[i] - t)
            d_ready.append(ready[j] - read[i])
            d_last.append(written[m] - t)
            d_host.append(got[k] - written[m])
    return {"servos": n, "baud": baud, "rate_hz": round(cycles / wall, 1),
            "wire_us": round(wire_s * 1e6, 1), "cycles_matched": len(d_last),
            "host_write_to_sim_read_us": _stats(d_read),
            "sim_read_to_reply_ready_us": _stats(d_ready),
            "host_write_to_last_byte_us": _stats(d_last),
            "last_byte_to_host_us": _stats(d_host),
            "host_cpu_us_per_cycle": round(host_cpu / cycles * 1e6, 1),
            # the child's whole CPU time over the cycles run (start-up included: an upper
            # bound on its share per cycle)
            "sim_cpu_us_per_cycle_max": round(rec["cpu_s"] / cycles * 1e6, 1)}


def main(argv: list[str] | None = None) -> int:
    from handctl.cli_support import ArgumentParser, positive_int

    ap = ArgumentParser(prog="trace_dynamixel_reply", description=__doc__.split("\n\n")[0])
    ap.add_argument("--servos", type=int, choices=(3, 16), default=3)
    ap.add_argument("--cycles", type=positive_int, default=2000)
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    out = trace(args.servos, args.cycles)
    out["load"] = [round(load0[0], 2), round(os.getloadavg()[0], 2)]
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
