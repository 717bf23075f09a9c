"""tools/profiling (the children's hook of the benchmarks) and bench_hands' per-thread CPU."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

TOOLS = Path(__file__).resolve().parents[2] / "tools"
HOOK = TOOLS / "profiling"
ROOT = TOOLS.parent


def _child(code: str, **env: str) -> str:
    path = os.pathsep.join([str(HOOK), str(ROOT)])
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, env={**os.environ, "PYTHONPATH": path, **env})
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_bench_set_changes_a_module_constant_before_the_program_runs() -> None:
    code = "import firmware_sim.devices.dynamixel.bus as b; print(b.INLINE_REPLIES)"
    assert _child(code) == "True"
    flag = "firmware_sim.devices.dynamixel.bus.INLINE_REPLIES=False"
    assert _child(code, HANDCTL_BENCH_SET=flag) == "False"


def test_bench_set_refuses_an_attribute_the_module_does_not_have() -> None:
    path = os.pathsep.join([str(HOOK), str(ROOT)])
    out = subprocess.run([sys.executable, "-c", "pass"], capture_output=True, text=True,
                         timeout=60, env={**os.environ, "PYTHONPATH": path,
                                          "HANDCTL_BENCH_SET": "firmware_sim.clock.NO_SUCH=1"})
    assert out.returncode != 0 and "has no NO_SUCH" in out.stderr


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_thread_names_reach_the_os() -> None:
    code = ("import threading, time, pathlib, json\n"
            "seen = []\n"
            "def run():\n"
            "    seen.append(pathlib.Path('/proc/thread-self/comm').read_text().strip())\n"
            "t = threading.Thread(target=run, name='bus-dxl'); t.start(); t.join()\n"
            "print(json.dumps(seen))")
    assert json.loads(_child(code, HANDCTL_THREAD_NAMES="1")) == ["bus-dxl"]


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_per_thread_cpu_counts_a_busy_thread() -> None:
    from bench_hands import _per_cycle_us, thread_cpu_s

    before = thread_cpu_s(os.getpid())
    stop = threading.Event()

    def spin() -> None:
        x = 0
        while not stop.is_set():
            x += 1

    t = threading.Thread(target=spin)
    t.start()
    try:  # /proc counts in clock ticks (10 ms): spin until some are counted
        after = thread_cpu_s(os.getpid())
        for _ in range(100):
            if sum(after.values()) > sum(before.values()):
                break
            stop.wait(0.05)
            after = thread_cpu_s(os.getpid())  # while it runs (an ended thread leaves /proc)
    finally:
        stop.set()
        t.join()
    assert sum(after.values()) > sum(before.values())
    per = _per_cycle_us(before, after, 100)
    # every thread that ran is charged its CPU over the 100 cycles (µs each, 0.1 µs steps)
    delta_us = sum(v - before.get(k, 0.0) for k, v in after.items()) / 100 * 1e6
    assert per and abs(sum(per.values()) - delta_us) <= 0.05 * len(per) + 1e-6
    # sorted by cost, largest first
    assert list(per.values()) == sorted(per.values(), reverse=True)
