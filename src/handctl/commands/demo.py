"""``handctl demo [--profile ruth|srrs|heidari|tum]``: a whole hand, grasp → manipulate → release.

Starts the profile's simulated hand (``python -m firmware_sim hand``) and the
control daemon against the endpoints it prints, both as child processes
(:mod:`handctl.demo.session`); runs the hand's user program through the API
(:mod:`handctl.demo.sequences`); stops both; reads the recording; prints a
summary (planned vs achieved object pose from the simulator's ground truth,
loop rate and deadline misses, faults and how they were handled) and writes
``summary.json``, ``demo.png`` and the daemon's MCAP file into the output
directory (default ``./demo-out/<profile>-<time>/``). See docs/demo.md.

Exit status: 0 when every phase succeeded and the achieved pose is within the
stated tolerance; 1 when not (the reason is printed), or when a child failed;
2 for usage errors; 130 on Ctrl-C. Both children are stopped in every case.
The Dynamixel bus walk-through that used to be here is ``handctl dxl demo``.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path
from types import FrameType
from typing import Any

from handctl.cli_support import (
    ArgumentParser,
    add_json_flag,
    int_range,
    output_dir,
    print_json,
    run,
)
from handctl.daemon.realtime import DEFAULT_PRIORITY as DEFAULT_RT_PRIORITY

PROFILES = ("ruth", "srrs", "heidari", "tum")


def build_parser(prog: str) -> ArgumentParser:
    p = ArgumentParser(prog=prog, description="Run a whole simulated hand: the firmware "
                       "simulator and the control daemon as child processes, grasp -> "
                       "manipulate -> release through the API, then a summary, a plot "
                       "and the MCAP recording.")
    p.add_argument("--profile", choices=PROFILES, default="ruth",
                   help="which hand (default ruth)")
    p.add_argument("--out", type=output_dir, default=None, metavar="DIR",
                   help="output directory (default ./demo-out/<profile>-<time>/)")
    p.add_argument("--object", default=None, metavar="SPEC",
                   help="the simulated object (sphere:r=30mm, cylinder:r=20mm,h=80mm, "
                        "box:40x40x40mm; default: the hand's own)")
    p.add_argument("--faults", default=None, metavar="SPEC",
                   help="faults injected in the simulated hand (docs/simulated_hands.md)")
    p.add_argument("--rt-priority", type=int_range(0, 99), default=DEFAULT_RT_PRIORITY,
                   metavar="N", help="SCHED_FIFO priority of the daemon's loop and bus "
                   "threads, the simulator's one below it; 0 = the normal scheduler "
                   f"(default {DEFAULT_RT_PRIORITY}; without the privilege both warn and "
                   "run normally, the summary says which)")
    add_json_flag(p)
    return p


class _Terminated(Exception):
    """SIGTERM to the demo: unwind like Ctrl-C so both children are stopped."""


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    raise _Terminated()


def _say(quiet: bool, text: str) -> None:
    if not quiet:
        print(f"[demo] {text}", file=sys.stderr, flush=True)


def main(argv: list[str], prog: str = "handctl demo") -> int:
    args = build_parser(prog).parse_args(argv)
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return run(prog, lambda: _body(args))
    except _Terminated:
        print(f"{prog}: terminated; both children stopped", file=sys.stderr)
        return 143
    finally:
        signal.signal(signal.SIGTERM, previous)


def _body(args: Any) -> int:
    from handctl.demo.observe import EventWatcher, TruthSampler
    from handctl.demo.plot import joint_series, plot_demo
    from handctl.demo.sequences import DemoContext, run_program
    from handctl.demo.session import DaemonProcess, SimulatedHandProcess
    from handctl.demo.summary import build_summary, render_text
    from handctl.errors import HandctlError
    from handctl.fileio import atomic_write_text

    t_start = time.monotonic()
    profile = args.profile
    out = args.out or output_dir(str(Path("demo-out") /
                                     f"{profile}-{time.strftime('%Y%m%dT%H%M%S')}"))
    out = out.resolve()  # the summary says where the files are: absolute paths
    quiet = bool(args.json)

    def say(text: str) -> None:
        _say(quiet, f"{time.monotonic() - t_start:5.1f} s  {text}")

    # the API socket lives in a private temporary directory: a Unix socket path is
    # limited to 107 bytes, which an output directory may exceed
    sock_dir = Path(tempfile.mkdtemp(prefix="handctl-demo-"))
    status: dict[str, Any] = {}
    events: list[dict[str, Any]] = []
    recording = None
    with contextlib.ExitStack() as stack:
        stack.callback(shutil.rmtree, sock_dir, ignore_errors=True)
        say(f"starting simulator: python -m firmware_sim hand --profile configs/{profile}.toml")
        sim = SimulatedHandProcess(profile, object_spec=args.object, faults=args.faults,
                                   rt_priority=max(args.rt_priority - 1, 0))
        stack.callback(sim.stop)
        sim.launch()
        say(f"starting daemon: handctl daemon --endpoints {sim.endpoints.json()}")
        # activated through the API below (not --activate), so that a device refusing
        # activation is recovered as a user's program would, not a failed start
        daemon = DaemonProcess(profile, sim.endpoints, sock_dir / "handctl.sock", out,
                               ["--rt-priority", str(args.rt_priority)], activate=False)
        stack.callback(daemon.stop)
        daemon.launch()
        recording = daemon.recording
        client = daemon.client(timeout_s=10.0)
        watcher = EventWatcher(daemon.socket)
        stack.callback(watcher.close)
        if sim.endpoints.backdoor is None:
            raise HandctlError("the simulator announced no backdoor: no ground truth")
        truth = TruthSampler(sim.endpoints.backdoor)
        stack.callback(truth.close)
        ctx = DemoContext(profile, client, watcher, truth, say)
        try:
            ctx.activate()
            result = run_program(ctx)
        except HandctlError as exc:
            daemon.check()  # a dead child is the reason, with its stderr
            sim.check()
            result = ctx.result
            result.failure = str(exc)
        daemon.check()
        sim.check()
        status = client.call("status", {"sections": ["loop", "supervisor", "lifecycle",
                                                     "hand"]})
        units = {j["name"]: j["unit"] for j in (status.get("hand") or {}).get("joints", [])}
        truth_samples = truth.snapshot()
        say("writing outputs (stopping the daemon: safe state, recording closed)")
        watcher.close()
        events = watcher.snapshot()
        daemon_rc = daemon.stop()
        if daemon_rc not in (0, None):
            result.notes.append(f"the daemon exited with status {daemon_rc}: "
                                f"{daemon.child.stderr_text(3)}")
    files: dict[str, str | None] = {"recording (MCAP)": str(recording) if recording else None}
    plot_path = out / "demo.png"
    if recording is not None and recording.exists():
        series = joint_series(recording)
        plot_demo(plot_path, profile, series, truth_samples, result, ctx.t0, units)
        files["plot"] = str(plot_path)
    summary_path = out / "summary.json"
    files["summary"] = str(summary_path)
    summary = build_summary(profile, result, status, events,
                            wall_s=time.monotonic() - t_start, out_dir=out, files=files)
    atomic_write_text(summary_path, json.dumps(summary, indent=2, default=str) + "\n")
    if args.json:
        print_json(summary)
    else:
        print(render_text(summary))
    if not summary["ok"]:
        reason = " ".join(summary["reason"].split())
        if len(reason) > 400:  # the supervisor's reasons can be long; all of it is in the file
            reason = f"{reason[:400]}... (whole reason in {summary_path})"
        print(f"handctl demo: {profile}: {reason}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main(sys.argv[1:]))
