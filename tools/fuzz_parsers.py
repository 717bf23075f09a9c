"""Fuzz every parser and decoder of handctl; prints one JSON object with counts per parser.

    .venv/bin/python tools/fuzz_parsers.py [--inputs 1000000] [--parsers dxl_p2,endpoint]
                                           [--seed 9] [--jobs 2] [--list]

For each parser (``tools/fuzz_harness/registry.py``; ``--list`` names them) it feeds
``--inputs`` inputs, mutations of valid traffic plus random bytes or text, with the
adversarial byte-by-byte streams of issue 9 item 5 among them, and counts per parser:
inputs, uncaught exceptions (with the first example), bad CRC/checksum (or forbidden
value) accepted, valid packets lost, other broken promises, CRC collisions and packets
withheld at the end of an input (the format's, not bugs; see fuzz_harness/common.py),
hangs (an input taking longer than ``--hang-s``), and the worst time per input with
the input that caused it. Progress goes to stderr on a terminal.

Exit status: 0 nothing found, 1 a finding (a bug: fix it and add a regression test),
2 a usage error. Times depend on the machine's load; the JSON says how loaded it was.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import platform
import random
import resource
import signal
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fuzz_harness.common import Tally, exception_text
from fuzz_harness.registry import HARNESSES, close_rigs

from handctl.cli_support import ArgumentParser, positive_float, positive_int, progress

FINDINGS = ("uncaught_exceptions", "bad_checksum_accepted", "valid_packets_lost",
            "other_problems", "hangs")


class _Hang(BaseException):
    """Raised by the alarm inside a parser that takes too long (not an Exception, so no
    parser's ``except Exception`` can swallow it)."""


def _alarm(signum: int, frame: Any) -> None:
    raise _Hang()


def fuzz_one(name: str, inputs: int, seed: int, hang_s: float,
             memory_gb: float) -> dict[str, Any]:
    """Run ``inputs`` inputs of one parser; its tally as a dict."""
    if memory_gb > 0:  # a parser that allocates without bound fails here, not the machine
        limit = int(memory_gb * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    signal.signal(signal.SIGALRM, _alarm)
    # The parsers log what they refuse (a warning per bus error, a traceback per backdoor
    # op that raised): across 10⁶ inputs that is noise; the counts are the output.
    logging.disable(logging.CRITICAL)
    entry = HARNESSES[name]
    harness = entry.harness
    rng = random.Random(f"{seed}:{name}")
    tally = Tally(name)
    done = 0
    started = time.perf_counter()
    bar = progress(iter(int, 1), total=inputs, desc=name, unit=entry.unit)
    try:
        while done < inputs:
            case = harness.generate(rng)
            size = entry.size(case)
            signal.setitimer(signal.ITIMER_REAL, hang_s)
            t0 = time.perf_counter()
            try:
                report = harness.check(case)
            except _Hang:
                tally.hangs += 1
                tally.inputs += size
                done += size
                if hang_s > tally.worst_s:
                    tally.worst_s, tally.worst_input = hang_s, harness.show(case)
                close_rigs()  # a pty rig cut off mid-exchange starts afresh
                continue
            except MemoryError as exc:  # the check itself ran out (a runaway parser)
                from fuzz_harness.common import Report

                report = Report(exception=exception_text(exc))
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
            seconds = time.perf_counter() - t0
            tally.add(report, seconds, functools.partial(harness.show, case))
            tally.inputs += size - 1  # add() counted one
            done += size
            for _ in range(size):
                next(bar, None)
    finally:
        close_rigs()
    out = tally.as_dict()
    if entry.unit != "case":  # the worst time is that of a whole case of several inputs
        out["worst_ms_per_case"] = out.pop("worst_ms_per_input")
        out["worst_case"] = out.pop("worst_input")
    out["covers"] = harness.covers
    out["input_unit"] = entry.unit
    out["seconds"] = round(time.perf_counter() - started, 1)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="fuzz_parsers.py", description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--inputs", type=positive_int, default=1_000_000,
                        help="inputs per parser (default 1000000)")
    parser.add_argument("--parsers", default=",".join(HARNESSES),
                        help="comma-separated parser names (default: all; see --list)")
    parser.add_argument("--seed", type=int, default=9, help="random seed (default 9)")
    parser.add_argument("--jobs", type=positive_int, default=1,
                        help="parsers fuzzed in parallel processes (default 1)")
    parser.add_argument("--hang-s", type=positive_float, default=10.0,
                        help="an input taking longer than this counts as a hang (default 10 s)")
    parser.add_argument("--memory-gb", type=float, default=4.0,
                        help="address-space limit per process, GB (0: none; default 4)")
    parser.add_argument("--list", action="store_true", help="list the parsers and exit")
    args = parser.parse_args(argv)
    if args.list:
        for name, entry in HARNESSES.items():
            print(f"{name:<20} {entry.harness.covers}")
        return 0
    names = [n.strip() for n in args.parsers.split(",") if n.strip()]
    unknown = [n for n in names if n not in HARNESSES]
    if unknown or not names:
        parser.error(f"argument --parsers: unknown {', '.join(unknown) or 'empty list'}; "
                     f"choose from {', '.join(HARNESSES)}")
    started = time.perf_counter()
    load = os.getloadavg()
    results: dict[str, Any] = {}
    if args.jobs == 1:
        for name in names:
            results[name] = fuzz_one(name, args.inputs, args.seed, args.hang_s, args.memory_gb)
            print(f"{name}: done in {results[name]['seconds']} s", file=sys.stderr)
    else:
        with ProcessPoolExecutor(args.jobs) as pool:
            futures = {n: pool.submit(fuzz_one, n, args.inputs, args.seed, args.hang_s,
                                      args.memory_gb) for n in names}
            for name, future in futures.items():
                results[name] = future.result()
                print(f"{name}: done in {results[name]['seconds']} s", file=sys.stderr)
    findings = {key: sum(r[key] for r in results.values()) for key in FINDINGS}
    print(json.dumps({
        "tool": "tools/fuzz_parsers.py", "seed": args.seed, "inputs_per_parser": args.inputs,
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "load_average_at_start": [round(x, 2) for x in load],
                    "load_average_at_end": [round(x, 2) for x in os.getloadavg()]},
        "seconds": round(time.perf_counter() - started, 1),
        "findings": findings, "parsers": results}, indent=2))
    return 1 if any(findings.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
