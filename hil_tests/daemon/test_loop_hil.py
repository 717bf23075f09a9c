"""The loop on the bus: its rate and statistics, skip-not-burst after a stall, and a
subscriber that never reads does not delay it.

Timing here is judged with generous bounds only: the machine running the suite is
shared (2 cores), so a figure is a benchmark's job (tools/bench_daemon.py); these tests
check the behaviour the figures rest on.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import time

from handctl.daemon.telemetry import messages


def loop_stats(c) -> dict:
    return c.call("status", {"sections": ["loop"]})["loop"]


def test_rate_and_per_stage_statistics(make_daemon_process) -> None:
    d = make_daemon_process()
    c = d.client()
    a = loop_stats(c)
    time.sleep(2.0)
    b = loop_stats(c)
    ran = b["cycles"] - a["cycles"]
    slots = ran + b["skipped"] - a["skipped"]
    # every slot of the 2 s either ran or was skipped (never run twice) ...
    assert 0.8 * 400 <= slots <= 1.1 * 400, (ran, slots)
    # ... and on a shared machine most of them ran
    assert ran >= 0.5 * 400
    for stage in ("read", "estimate", "step", "write"):
        ex = b["stages"][stage]["execution_s"]
        assert ex["n"] > 0 and 0 < ex["min"] <= ex["mean"] <= ex["max"]
        assert ex["stdev"] >= 0
    period = b["cycle"]["period_s"]
    assert period["min"] <= 0.005 * 1.05 and 0.004 <= period["mean"] <= 0.010
    lat = b["lateness_s"]
    assert 0 <= lat["p50"] <= lat["p99"] and lat["max"] <= lat["worst"] + 1e-12
    assert b["stages"]["read"]["execution_s"]["mean"] < 0.005


def test_a_stall_skips_cycles_and_never_bursts(make_daemon_process) -> None:
    d = make_daemon_process()
    c = d.client()
    time.sleep(0.5)
    before = loop_stats(c)
    os.kill(d.proc.pid, signal.SIGSTOP)  # the whole daemon stalls for 0.3 s
    time.sleep(0.3)
    os.kill(d.proc.pid, signal.SIGCONT)
    time.sleep(0.5)
    after = loop_stats(c)
    assert after["misses"] > before["misses"]
    assert after["skipped"] - before["skipped"] >= 0.3 / 0.005 - 10
    # the stall hit either the sleep (a late start) or a cycle's work (a long cycle)
    assert max(after["lateness_s"]["worst"], after["cycle"]["execution_s"]["max"]) >= 0.25
    path = d.recording
    assert d.stop() == 0
    states = list(messages(path, "/hand/state"))
    assert [s["cycle"] for s in states] == list(range(states[0]["cycle"],
                                                     states[0]["cycle"] + len(states)))
    slots = [s["slot"] for s in states if s["lifecycle"] == "active"]
    assert slots == sorted(set(slots))  # one cycle per slot at most
    # the stall: the biggest gap in slot numbers, and what ran right after it
    i = max(range(1, len(states)), key=lambda j: states[j]["t_s"] - states[j - 1]["t_s"])
    resumed = states[i]["t_s"]
    assert states[i]["skipped"] >= 50 or states[i - 1]["skipped"] >= 50
    burst = [s for s in states[i:] if s["t_s"] - resumed < 0.05]
    # a burst would run the ~60 missed cycles at once; skip-not-burst runs <= 11 in 50 ms
    assert len(burst) <= 0.05 / 0.005 + 1


def test_a_subscriber_that_never_reads_does_not_delay_the_loop(make_daemon_process) -> None:
    """A client subscribes to everything at the fastest rate and never reads. Its
    ticks are coalesced (no work is done for it), what waits for it is bounded, the
    loop keeps running and the other clients are served.

    The loop's miss fraction is not compared with a baseline here: on the shared
    machine running the suite it varies between 5 % and 30 % from one second to the
    next with no client at all; tools/bench_daemon.py measures it with and without.
    """
    d = make_daemon_process(args=["--client-buffer-kb", "16"])
    c = d.client()
    good = d.client()
    good.call("subscribe", {"rate_hz": 20, "topics": ["lifecycle", "supervisor"]})
    slow = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    slow.connect(str(d.socket))
    slow.sendall(b'{"jsonrpc":"2.0","id":1,"method":"subscribe","params":{"rate_hz":50}}\n')
    try:
        # fill its socket (the kernel's buffer, ~200 KB) and the server's 16 KB
        deadline = time.monotonic() + 15.0
        while c.call("status", {"sections": ["api"]})["api"]["coalesced"] < 10:
            assert time.monotonic() < deadline, "the slow client was never coalesced"
            time.sleep(0.2)
        a = loop_stats(c)
        api_a = c.call("status", {"sections": ["api"]})["api"]
        time.sleep(2.0)
        b = loop_stats(c)
        api_b = c.call("status", {"sections": ["api"]})["api"]
        # its ticks are skipped (about 50 a second) and what waits for it is bounded
        assert api_b["coalesced"] - api_a["coalesced"] >= 0.5 * 2.0 * 50
        assert api_b["max_buffered_bytes"] <= 16 * 1024 + 16 * 1024  # + one notification
        # the loop keeps going: every slot ran or was skipped, most ran
        ran = b["cycles"] - a["cycles"]
        slots = ran + b["skipped"] - a["skipped"]
        assert 0.8 * 400 <= slots <= 1.1 * 400 and ran >= 0.5 * 400, (ran, slots)
        # the others are served
        t0 = time.monotonic()
        c.call("status", {"sections": ["lifecycle"]})
        assert time.monotonic() - t0 < 0.5
        good.notifications.clear()
        deadline = time.monotonic() + 2.0
        while not good.notifications and time.monotonic() < deadline:
            with contextlib.suppress(TimeoutError):
                good.notifications.append(good.read_message(0.5))
        assert good.notifications
    finally:
        slow.close()


def _fifo_threads(pid: int) -> int:
    """Threads of process ``pid`` under SCHED_FIFO (field 41 of /proc/PID/task/TID/stat)."""
    n = 0
    for task in os.listdir(f"/proc/{pid}/task"):
        with contextlib.suppress(FileNotFoundError):
            with open(f"/proc/{pid}/task/{task}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            n += fields[38] == str(os.SCHED_FIFO)  # fields[0] is field 3 (state)
    return n


def test_loop_and_bus_threads_report_the_scheduling_they_run_under(make_daemon_process
                                                                   ) -> None:
    # handctl daemon asks for SCHED_FIFO 50 for its loop and bus threads (default
    # --rt-priority); whether it got it depends on the machine's privileges: status must
    # say which, and the process's threads must match what status says
    d = make_daemon_process()
    sched = d.client().call("status", {"sections": ["loop"]})["loop"]["scheduling"]
    assert set(sched) == {"control-loop", "bus-dxl"}, sched
    fifo = _fifo_threads(d.proc.pid)
    if all(v == "fifo 50" for v in sched.values()):
        assert fifo >= 2, (sched, fifo)  # both, plus any thread they started
    else:
        assert all(v.startswith("normal (SCHED_FIFO 50 refused") for v in sched.values())
        assert fifo == 0, (sched, fifo)
