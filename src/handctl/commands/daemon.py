"""``handctl daemon``: run the control daemon for one hand.

Example::

    handctl daemon --profile configs/ruth.toml --endpoints "$(READY line)" --activate

Brings the hand up (buses opened, devices verified, state read: ``inactive``),
serves the JSON-RPC API on a Unix socket (``handctl ctl``), records telemetry
to rotating MCAP files, and, started by systemd with ``Type=notify``, reports
ready and feeds the watchdog from its loop. When it is up it prints one line
``READY {"socket": ..., "state": ..., "recording": ...}`` on stdout (as the
simulators do), so a parent process knows when to connect. SIGTERM or Ctrl-C:
safe state, buses closed, recording finished, exit 0. See docs/daemon.md.
"""

from __future__ import annotations

import argparse
import gc
import json
import signal
import stat
import sys
from pathlib import Path
from typing import Any

from handctl.cli_support import (
    ArgumentParser,
    UsageError,
    float_range,
    input_file,
    int_range,
    output_dir,
    run,
)

#: Bounds of the numeric options (a bound is needed for every time: ``select(..., 1e308)``
#: raises, and a loop at 10⁶ Hz or a watchdog of a year is a typo, not a setting).
RATE_HZ = float_range(0.1, 2000, unit="Hz")
FLUSH_S = float_range(0.01, 1, unit="s")
ROTATE_S = float_range(1, 7 * 86400, unit="s")
WATCHDOG_S = float_range(0, 60, include_low=False, unit="s")
ZENOH_HZ = float_range(0, 2000, include_low=False, unit="Hz")
#: 1 MB .. 1 TB per recording; 1 KB .. 1 GB per client
ROTATE_MB = int_range(1, 1_000_000)
BUFFER_KB = int_range(1, 1_000_000)
KEEP = int_range(1, 1_000_000)
#: sun_path holds 108 bytes with its terminating NUL (Linux)
SOCKET_PATH_MAX = 107
#: keys of a simulator's READY line that are not buses of the profile
NOT_BUSES = frozenset({"backdoor"})


def _endpoints(text: str) -> dict[str, str]:
    """``--endpoints``: a JSON object bus -> endpoint (a simulator's READY line is accepted
    whole, ``READY {...}``)."""
    body = text.strip()
    if body.startswith("READY "):
        body = body[len("READY "):]
    try:
        value = json.loads(body)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON ({exc.msg} at character {exc.pos})"
                                         ) from None
    if not isinstance(value, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in value.items()):
        raise argparse.ArgumentTypeError('expected a JSON object of strings, e.g. '
                                         '{"dynamixel": "serial:/dev/pts/5?baud=1000000"}')
    return value


def _socket_path(text: str) -> Path:
    """``--socket``: a Unix socket path the daemon can create (its directory is created if
    missing, as with the default)."""
    import os

    path = Path(text)
    if len(os.fsencode(path)) > SOCKET_PATH_MAX:
        raise argparse.ArgumentTypeError(f"{text!r} is {len(os.fsencode(path))} bytes; a Unix "
                                         f"socket path holds at most {SOCKET_PATH_MAX}")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a directory, expected a socket path")
    if (path.exists() or path.is_symlink()) and not stat.S_ISSOCK(path.lstat().st_mode):
        # the server would refuse it too, but only after the buses were opened
        raise argparse.ArgumentTypeError(f"{text!r} exists and is not a socket")
    output_dir(str(path.parent))
    return path


def _check_endpoints(endpoints: dict[str, str], profile: Path) -> None:
    """Every ``--endpoints`` key is a bus of the profile and every value an endpoint (a
    typo in either would silently open the profile's own device instead)."""
    from handctl.config import load_toml
    from protocols.endpoint import Endpoint, EndpointError

    buses = load_toml(profile).get("bus")
    names = sorted(buses) if isinstance(buses, dict) else []
    for key, value in endpoints.items():
        if key in NOT_BUSES:
            continue
        if names and key not in names:
            raise UsageError(f"argument --endpoints: {profile} has no bus {key!r}; its buses: "
                             f"{', '.join(names)}")
        try:
            Endpoint.parse(value)
        except EndpointError as exc:
            raise UsageError(f"argument --endpoints: bus {key!r}: {exc.why}") from None


def _hand_key(text: str) -> str:
    from handctl.fleet.keys import check_name

    try:
        return check_name(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser(prog: str) -> ArgumentParser:
    from handctl.daemon.client import default_socket
    from handctl.daemon.realtime import DEFAULT_PRIORITY as DEFAULT_RT_PRIORITY

    p = ArgumentParser(prog=prog, description="Run the control daemon for one hand "
                       "(lifecycle, fixed-rate loop, JSON-RPC API, MCAP telemetry).")
    p.add_argument("--profile", required=True, type=input_file,
                   help="hand profile (configs/ruth.toml, ...)")
    p.add_argument("--endpoints", type=_endpoints, default={},
                   help="JSON object bus -> endpoint replacing the profile's (e.g. a "
                        "simulator's READY line)")
    p.add_argument("--socket", type=_socket_path, default=None,
                   help=f"API socket (default {default_socket()})")
    p.add_argument("--activate", action="store_true",
                   help="activate once configured (default: stay inactive until the "
                        "`activate` request)")
    rec = p.add_mutually_exclusive_group()
    rec.add_argument("--record", type=output_dir, default=None, metavar="DIR",
                     help="directory for the MCAP recordings (default: "
                          "$STATE_DIRECTORY or ~/.local/state/handctl/recordings)")
    rec.add_argument("--no-record", action="store_true", help="do not record")
    p.add_argument("--flush", type=FLUSH_S, default=0.5, metavar="S",
                   help="flush the recording every S seconds, 0.01..1: a crash may lose up "
                        "to that (default 0.5)")
    p.add_argument("--rotate-mb", type=ROTATE_MB, default=256,
                   help="start a new recording after this many MB (default 256)")
    p.add_argument("--rotate-s", type=ROTATE_S, default=3600.0,
                   help="start a new recording after this many seconds (default 3600)")
    p.add_argument("--keep", type=KEEP, default=None,
                   help="keep only this many recordings of the hand (default all)")
    p.add_argument("--live", type=int_range(1, 65535), default=None, metavar="PORT",
                   help="serve a live Foxglove WebSocket on 127.0.0.1:PORT")
    p.add_argument("--client-buffer-kb", type=BUFFER_KB, default=256, metavar="KB",
                   help="bytes waiting for one API client above which its subscription "
                        "ticks are coalesced and its requests not read (default 256)")
    p.add_argument("--rate", type=RATE_HZ, default=None, metavar="HZ",
                   help="loop rate, 0.1..2000 Hz (default: the profile's)")
    p.add_argument("--rt-priority", type=int_range(0, 99), default=DEFAULT_RT_PRIORITY,
                   metavar="N", help="SCHED_FIFO priority of the loop and bus threads, 0 "
                   f"= the normal scheduler (default {DEFAULT_RT_PRIORITY}; without the "
                   "privilege the daemon warns and runs them normally)")
    p.add_argument("--device-watchdog", type=WATCHDOG_S, default=0.25, metavar="S",
                   help="device-side deadman armed at activation (default 0.25 s)")
    p.add_argument("--stale-fault", type=WATCHDOG_S, default=0.5, metavar="S",
                   help="active: feedback stale this long -> fault (default 0.5 s)")
    p.add_argument("--supervisor", default=None, metavar="MODULE:CALLABLE",
                   help="supervisor factory taking the Hand (default: the hand's "
                        "registered supervisor)")
    z = p.add_argument_group("zenoh fleet bridge (docs/fleet.md)")
    z.add_argument("--zenoh", type=input_file, default=None, metavar="CONFIG",
                   help="also serve the API and publish state on zenoh with this config "
                        "(configs/zenoh/hand.json5)")
    z.add_argument("--zenoh-name", type=_hand_key, default=None, metavar="NAME",
                   help="the hand's key hands/NAME (default: the profile's hand name)")
    z.add_argument("--zenoh-state-hz", type=ZENOH_HZ, default=None, metavar="HZ",
                   help="state samples per second on zenoh (default min(50, loop rate))")
    p.add_argument("--log-format", choices=("json", "text"), default=None,
                   help="log lines on stderr (default: json unless stderr is a terminal)")
    p.add_argument("--log-level", choices=("debug", "info", "warning", "error"),
                   default="info")
    return p


def _record_dir(args: argparse.Namespace) -> Path | None:
    import os

    if args.no_record:
        return None
    if args.record is not None:
        return Path(args.record)
    state = os.environ.get("STATE_DIRECTORY")
    if state:
        return Path(state.split(":")[0]) / "recordings"
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "handctl" / "recordings"


#: The daemon's GIL switch interval, s. Measured with tools/bench_hands.py (ruth,
#: 20 s runs alternating, quiet machine, 2026-12-22): 0.5 ms gave 0.05-0.10 %
#: missed cycles and lateness p99 0.24-0.37 ms over four runs; 0.1 ms gave 0-0.05 %
#: and 0.20-0.22 ms, 50 us 0 % and 0.15 ms; daemon CPU per cycle the same within
#: the runs' spread (1.10-1.21 ms). 0.1 ms: the gain without switching a busy
#: worker thread every 50 us.
SWITCH_INTERVAL_S = 0.0001

def main(argv: list[str], prog: str = "handctl daemon", *, module: Any = None) -> int:
    """``module``: a hand module outside the registry (the HIL test rig uses this)."""
    args = build_parser(prog).parse_args(argv)

    def body() -> int:
        from handctl.daemon import logs
        from handctl.daemon.client import default_socket
        from handctl.daemon.service import Daemon, DaemonConfig
        from handctl.daemon.telemetry import TelemetrySettings

        _check_endpoints(args.endpoints, args.profile)
        if (args.zenoh_name or args.zenoh_state_hz) and not args.zenoh:
            raise UsageError("--zenoh-name / --zenoh-state-hz need --zenoh CONFIG")
        zenoh = None
        if args.zenoh:
            from handctl.fleet.bridge import ZenohSpec

            zenoh = ZenohSpec.load(args.zenoh, args.zenoh_name, args.zenoh_state_hz)
        logs.setup(args.log_format, args.log_level)
        # The loop and bus threads need the GIL within a fraction of the period: a
        # thread that wants it waits one switch interval before the holder is asked
        # to drop it, and a cycle takes it ~4 times (loop -> bus thread -> reply ->
        # loop). With the default 5 ms one busy thread (a grasp check, telemetry)
        # could hold it for a whole 200 Hz cycle; at 0.5 ms ruth's missed cycles were
        # reads of 3.5-4.2 ms starting ~0.55 ms late. See SWITCH_INTERVAL_S.
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        record = TelemetrySettings(_record_dir(args), flush_s=args.flush,
                                   rotate_bytes=args.rotate_mb * 1024 * 1024,
                                   rotate_s=args.rotate_s, keep=args.keep,
                                   live_port=args.live)
        config = DaemonConfig(profile=args.profile, socket=args.socket or default_socket(),
                              endpoints=args.endpoints, record=record,
                              activate=args.activate, rate_hz=args.rate,
                              rt_priority=args.rt_priority,
                              device_watchdog_s=args.device_watchdog,
                              stale_fault_s=args.stale_fault, supervisor=args.supervisor,
                              client_buffer_bytes=args.client_buffer_kb * 1024,
                              zenoh=zenoh)
        daemon = Daemon(config, module=module)

        def on_signal(signum: int, frame: object) -> None:
            daemon.request_stop(f"signal {signal.Signals(signum).name}")

        signal.signal(signal.SIGTERM, on_signal)
        signal.signal(signal.SIGINT, on_signal)
        ready = daemon.start()
        # Everything built so far (modules, profile, maps, the supervisor) lives as long
        # as the process: move it out of the collector's reach. A full collection walked
        # all of it and stopped every thread for 12-15 ms (gen 2, once per ~8 s run) —
        # three cycles at 200 Hz; after the freeze the collector sees only what the loop
        # allocates. No gc.collect() first: the loop is already running, and a collection
        # of start-up's ~64k objects stalled it for 20-95 ms (the little start-up garbage
        # frozen with the rest is the cheaper loss). Only here, in the daemon's own
        # process (an in-process test daemon must not freeze its test runner's objects).
        gc.freeze()
        print("READY " + json.dumps(ready), flush=True)
        daemon.wait()
        return 0

    return run(prog, body)

