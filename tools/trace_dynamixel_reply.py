"""Where one Dynamixel control cycle's time goes, host and simulator; prints one JSON object.

    .venv/bin/python tools/trace_dynamixel_reply.py [--servos 3|16] [--cycles 2000]
                                                    [--set module.ATTR=value,...]

A simulated bus (XM430-W350, Return Delay Time 0; 3 servos at 1 Mbps with
SYNC_READ of Present Position, or 16 at 4 Mbps with FAST_SYNC_READ of current,
velocity and position) runs in a child process with its pty endpoint
instrumented (every chunk read, every reply handed over with its modelled
start and end on the wire, every write to the pty, stamped with
``time.monotonic()``: one clock for every process of the machine); the host
runs handctl's group read and group write in this process, stamping each
request it writes and each reply it has. ``--set`` changes module constants in
both processes first (a variant to compare, e.g.
``firmware_sim.transports.pty_serial.RX_SPIN_S=0``).

``cycle_us`` splits each cycle (from the host having one reply to having the
next) into four consecutive spans that add up to it (p50 / mean / p90, µs):

* ``host_work``: the host has the reply -> its SYNC_WRITE written (decoding, the
  control law, encoding: the host's work in series with the wire);
* ``sim_wake``: -> the simulator's reader has the first bytes (its wake-up);
* ``sim_span``: -> the reply's last byte written to the pty; the wire time of
  SYNC_WRITE, request, turnarounds and reply is its floor (``ideal_sim_span_us``),
  ``sim_excess`` what the simulator added to it;
* ``host_wake``: -> the host has the whole reply (its wake-up and read).

``pty_delivery_us`` is the floor a pty puts under ``sim_wake`` and ``host_wake``: a
write to a raw pty master until a process sleeping in ``select`` on the slave has
the bytes (the kernel hands pty input to the reader through a worker thread), and
the same with a reader that polls without sleeping (``spinning``).

Besides: ``reply_ready_after_modelled_start`` (the reply built after the instant
it should have started on the wire: the simulator's processing on the critical
path when positive), ``last_byte_after_modelled_end`` (the pacing's
overshoot), and each process's CPU per cycle. The machine is shared: the
figures are what this load gives (``load``); compare variants in one run.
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
from protocols.dynamixel.wire import sync_write_length

CHILD = r'''
import json, signal, sys, time, os
sys.path.insert(0, sys.argv[5])
from trace_settings import apply
apply(sys.argv[4])
import firmware_sim.transports.pty_serial as ps
from firmware_sim.devices.dynamixel import SimulatedDynamixelBus
ids, baud, out = json.loads(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
rec = {"read": [], "idle": [], "ready": [], "start": [], "end": [], "written": []}
E = ps.PtySerialEndpoint
handle, chain, here, write = E._handle_chunk, E.send_chain, E.transmit_here, E._write_master
def _note(self, parts):
    rec["ready"].append(time.monotonic())
    t, bt = self._line_free, self.byte_time_s
    first = None
    for at, data in parts:
        t = max(at, t)
        first = t if first is None else first
        t += len(data) * bt
    rec["start"].append(first)
    rec["end"].append(t)
def _handle(self, chunk):
    rec["read"].append(time.monotonic()); handle(self, chunk)
    rec["idle"].append(time.monotonic())
def _chain(self, parts):
    _note(self, parts); chain(self, parts)
def _here(self, parts, idle=None):
    _note(self, parts); return here(self, parts, idle)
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


def _host_cycles(path: str, baud: int, ids: list[int], items: list[str], fast: bool,
                 cycles: int) -> dict[str, Any]:
    """Run the host's cycles on the simulator at ``path``; its stamps and figures."""
    with DynamixelBus(f"serial:{path}?baud={baud}", baud, host_latency_s=0.05) as bus:
        bus.return_delay_s = 0.0
        reader = bus.group_reader(ids, items, fast=fast)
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
        plain_read = port.read_into
        has: list[float] = []

        def stamped_read(buf: memoryview, want: int, until: float) -> int:
            n = plain_read(buf, want, until)
            has.append(time.monotonic())
            return n

        port.read_into = stamped_read  # type: ignore[method-assign, unused-ignore]
        got: list[float] = []
        cpu0, wall0 = time.process_time(), time.perf_counter()
        for _ in range(cycles):
            reader.read()
            got.append(time.monotonic())
            writer.write(goals)
        wall = time.perf_counter() - wall0
        host_cpu = time.process_time() - cpu0
        request = reader._request
        cycle_bytes = (len(request.data) + request.reply_bytes
                       + sync_write_length(len(ids), 4))
        ideal = cycle_bytes * port.byte_time_s + request.turnarounds * _t_proc()
        failures = bus.stats.timeouts + bus.stats.corrupt
    return {"sent": sent, "got": got, "has": has, "wall": wall, "cpu": host_cpu, "ideal": ideal,
            "failures": failures}


def _t_proc() -> float:
    from firmware_sim.devices.dynamixel.models import model_number, servo_model

    return servo_model(model_number("XM430-W350", 2)).processing_time_s


def trace(n: int, cycles: int, settings: str = "") -> dict[str, Any]:
    """One traced run of ``cycles`` cycles with ``n`` servos (3 or 16)."""
    baud = 1_000_000 if n == 3 else 4_000_000
    ids = [1, 2, 3] if n == 3 else list(range(16))
    items = (["Present Position"] if n == 3
             else ["Present Current", "Present Velocity", "Present Position"])
    here = str(Path(__file__).resolve().parent)
    root = str(Path(here).parent)
    with tempfile.TemporaryDirectory(prefix="handctl-trace-") as tmp:
        out = os.path.join(tmp, "sim.json")
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            p for p in (root, os.environ.get("PYTHONPATH")) if p))
        child = subprocess.Popen([sys.executable, "-c", CHILD, json.dumps(ids), str(baud), out,
                                  settings, here], stdout=subprocess.PIPE, text=True, env=env)
        try:
            assert child.stdout is not None
            path = child.stdout.readline().strip()
            if not path:
                raise RuntimeError("the simulator child did not start (see its stderr)")
            host = _host_cycles(path, baud, ids, items, n > 3, cycles)
        finally:
            child.terminate()
            child.wait(10)
        with open(out) as f:
            rec = json.load(f)
    return _analyse(n, baud, cycles, host, rec)


def _analyse(n: int, baud: int, cycles: int, host: dict[str, Any],
             rec: dict[str, Any]) -> dict[str, Any]:
    sent, got = host["sent"], host["got"]
    read, ready, written, idle = rec["read"], rec["ready"], rec["written"], rec["idle"]
    has = host["has"]
    spans: dict[str, list[float]] = {k: [] for k in
                                     ("host_work", "sim_wake", "sim_span", "host_wake",
                                      "sim_excess", "cycle", "host_wake_to_bytes",
                                      "host_decode", "sim_busy_at_request")}
    ready_late: list[float] = []
    overshoot: list[float] = []
    for k in range(1, cycles):
        t_write = sent[2 * k - 1]  # the SYNC_WRITE after reply k-1 (the read request follows)
        i = bisect.bisect_left(read, t_write)
        j = bisect.bisect_left(ready, sent[2 * k])
        m = bisect.bisect_right(written, got[k]) - 1  # the last write before the host had it
        if i >= len(read) or j >= len(ready) or m < 0 or written[m] < sent[2 * k]:
            continue
        parts = (t_write - got[k - 1], read[i] - t_write, written[m] - read[i],
                 got[k] - written[m])
        for key, value in zip(("host_work", "sim_wake", "sim_span", "host_wake"), parts,
                              strict=True):
            spans[key].append(value)
        spans["sim_excess"].append(parts[2] - host["ideal"])
        spans["cycle"].append(got[k] - got[k - 1])
        h = bisect.bisect_right(has, got[k]) - 1  # the port's last read of this reply
        if h >= 0 and has[h] >= written[m]:
            spans["host_wake_to_bytes"].append(has[h] - written[m])
            spans["host_decode"].append(got[k] - has[h])
        q = bisect.bisect_left(idle, t_write)  # the reader's first return to poll after it
        if q < len(idle) and idle[q] < read[i]:
            # still busy with the previous reply (pacing, physics) when the request came
            spans["sim_busy_at_request"].append(idle[q] - t_write)
        else:
            spans["sim_busy_at_request"].append(0.0)
        ready_late.append(ready[j] - rec["start"][j])
        overshoot.append(written[m] - rec["end"][j])
    ideal = host["ideal"]
    return {"servos": n, "baud": baud, "rate_hz": round(cycles / host["wall"], 1),
            "limit_hz": round(1 / ideal, 1), "fraction_of_limit": round(ideal * cycles
                                                                         / host["wall"], 3),
            "ideal_sim_span_us": round(ideal * 1e6, 1), "cycles_matched": len(spans["cycle"]),
            "failed_reads": host["failures"],
            "cycle_us": {k: _stats(v) for k, v in spans.items()},
            "reply_ready_after_modelled_start_us": _stats(ready_late),
            "last_byte_after_modelled_end_us": _stats(overshoot),
            "host_cpu_us_per_cycle": round(host["cpu"] / cycles * 1e6, 1),
            # the child's whole CPU time over the cycles run (start-up included: an upper
            # bound on its share per cycle)
            "sim_cpu_us_per_cycle_max": round(rec["cpu_s"] / cycles * 1e6, 1)}


def pty_delivery(samples: int = 1000, spin: bool = False) -> dict[str, float] | None:
    """Write to a raw pty master -> a child process has the bytes from the slave, s."""
    import select
    import tty

    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the reader: stamp each arrival, report it through the pipe
        try:
            os.set_blocking(slave, False)
            for _ in range(samples):
                while True:
                    if not spin:
                        select.select([slave], [], [])
                    try:
                        os.read(slave, 64)
                        break
                    except BlockingIOError:
                        continue
                os.write(w, repr(time.monotonic()).encode().ljust(24))
        finally:
            os._exit(0)
    delays = []
    try:
        for _ in range(samples):
            time.sleep(0.0005)
            t = time.monotonic()
            os.write(master, b"\xff" * 8)
            delays.append(float(os.read(r, 24)) - t)
    finally:
        os.waitpid(pid, 0)
        for fd in (master, slave, r, w):
            os.close(fd)
    return _stats(delays)


def main(argv: list[str] | None = None) -> int:
    from handctl.cli_support import ArgumentParser, positive_int

    ap = ArgumentParser(prog="trace_dynamixel_reply", description=__doc__.split("\n\n")[0])
    ap.add_argument("--servos", type=int, choices=(3, 16), default=3)
    ap.add_argument("--cycles", type=positive_int, default=2000)
    ap.add_argument("--set", default="", metavar="MODULE.ATTR=VALUE,...",
                    help="module constants to set in both processes first")
    args = ap.parse_args(argv)
    from trace_settings import SettingError, apply

    try:
        apply(args.set)
    except SettingError as exc:
        ap.error(f"argument --set: {exc}")
    load0 = os.getloadavg()
    out = trace(args.servos, args.cycles, args.set)
    out["pty_delivery_us"] = {"select": pty_delivery(), "spinning": pty_delivery(spin=True)}
    out["settings"] = args.set
    out["load"] = [round(load0[0], 2), round(os.getloadavg()[0], 2)]
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    raise SystemExit(main())
