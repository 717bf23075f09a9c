"""Per-thread CPU profiles of every Python process started with this directory on
``PYTHONPATH`` and ``HANDCTL_PROFILE_DIR`` set (the daemon and the simulator as
``tools/bench_hands.py --profile-dir`` starts them).

Each thread runs under its own :class:`cProfile.Profile` timed by
``time.thread_time`` (CPU seconds of that thread, not wall time: the machine is
shared, so wall time would mostly measure the other processes). At exit each
process writes ``<dir>/<role>-<pid>-<thread>.prof`` (pstats files) and
``<dir>/<role>-<pid>.json`` (every thread's CPU seconds from /proc).
``HANDCTL_PROFILE_ROLES`` (default ``daemon,simulator``) picks the processes,
``HANDCTL_PROFILE_TIMER`` (``cpu`` or ``wall``) the clock. Python imports this
module at start-up when it is on the path; without the variables it does nothing.
With ``HANDCTL_THREAD_NAMES=1`` it only names the threads in the OS (no profiler,
no overhead): ``tools/bench_hands.py --threads``; ``HANDCTL_BENCH_SET`` sets module
constants first (``tools/bench_dynamixel.py --only replies``).
"""

from __future__ import annotations

import os

_DIR = os.environ.get("HANDCTL_PROFILE_DIR")
_NAMES = os.environ.get("HANDCTL_THREAD_NAMES") == "1"
_SET = os.environ.get("HANDCTL_BENCH_SET")


def _apply_settings(spec: str) -> None:
    """``module.ATTR=literal,...``: set module constants before the program runs (a
    benchmark's variant of a child process, e.g.
    ``firmware_sim.devices.dynamixel.bus.INLINE_REPLIES=False``)."""
    import ast
    import importlib

    for item in filter(None, (part.strip() for part in spec.split(","))):
        target, _, literal = item.partition("=")
        module, _, attr = target.rpartition(".")
        mod = importlib.import_module(module)
        if not hasattr(mod, attr):
            # SystemExit, not an error: site.py would print an error and carry on, and a
            # benchmark would then compare a variant that is not one
            raise SystemExit(f"HANDCTL_BENCH_SET: {module} has no {attr}")
        setattr(mod, attr, ast.literal_eval(literal))


def _name_threads() -> None:
    """Give every Python thread its name in the OS too (``/proc/PID/task/TID/comm``,
    15 characters), so a benchmark can count CPU per thread from outside without a
    profiler (Python 3.11 leaves every thread named after the program)."""
    import ctypes
    import threading

    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:
        return
    pr_set_name = 15
    orig_run = threading.Thread.run

    def run(self: threading.Thread) -> None:
        libc.prctl(pr_set_name, self.name.encode()[:15], 0, 0, 0)
        orig_run(self)

    threading.Thread.run = run  # type: ignore[method-assign]


def _install(directory: str) -> None:
    import atexit
    import contextlib
    import cProfile
    import json
    import re
    import sys
    import threading
    import time

    argv = " ".join(sys.orig_argv) if hasattr(sys, "orig_argv") else " ".join(sys.argv)
    role = ("simulator" if "firmware_sim" in argv else
            "daemon" if "handctl.cli" in argv and " daemon " in f"{argv} " else "other")
    roles = os.environ.get("HANDCTL_PROFILE_ROLES", "daemon,simulator").split(",")
    if role not in roles:
        return
    # "cpu" (default): time.thread_time, honest on a shared machine but a Python-level
    # timer, slow enough to upset a 200 Hz loop; "wall": cProfile's own fast clock
    # (blocking calls then show their waits).
    cpu_timer = os.environ.get("HANDCTL_PROFILE_TIMER", "cpu") == "cpu"

    def new_profile() -> cProfile.Profile:
        return cProfile.Profile(time.thread_time) if cpu_timer else cProfile.Profile()
    profiles: list[tuple[str, cProfile.Profile]] = []
    natives: dict[str, int] = {}
    orig_run = threading.Thread.run

    def run(self: threading.Thread) -> None:
        prof = new_profile()
        profiles.append((self.name, prof))
        natives[self.name] = threading.get_native_id()
        prof.enable()
        try:
            orig_run(self)
        finally:
            prof.disable()

    threading.Thread.run = run  # type: ignore[method-assign]
    main = new_profile()
    profiles.append(("main", main))
    natives["main"] = threading.get_native_id()
    main.enable()

    def dump() -> None:
        main.disable()
        pid = os.getpid()
        for name, prof in list(profiles):
            safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name)[:60]
            # a profile of a thread still running may fail: skip it
            with contextlib.suppress(Exception):
                prof.dump_stats(os.path.join(directory, f"{role}-{pid}-{safe}.prof"))
        cpu: dict[str, float] = {}
        tick = os.sysconf("SC_CLK_TCK")
        for name, tid in natives.items():
            try:
                with open(f"/proc/{pid}/task/{tid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
                cpu[name] = (int(fields[11]) + int(fields[12])) / tick
            except OSError:
                pass  # the thread has ended
        with open(os.path.join(directory, f"{role}-{pid}.json"), "w") as f:
            json.dump({"argv": argv, "thread_cpu_s": cpu,
                       "process_cpu_s": time.process_time()}, f, indent=1)

    atexit.register(dump)


if _SET:
    _apply_settings(_SET)
if _NAMES:
    _name_threads()
if _DIR:
    _install(_DIR)
