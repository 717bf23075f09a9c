"""``python -m firmware_sim NAME [OPTIONS]``: serve simulated devices until stopped.

The first line on stdout is ``READY {json}``: one JSON object naming every
endpoint served in the one endpoint syntax of :mod:`protocols.endpoint`
(``{"dynamixel": "serial:/dev/pts/5?baud=1000000", "backdoor":
"unix:/tmp/handctl-sim-x/backdoor.sock"}``). Clients connect to those exactly as
to hardware. The process serves until SIGINT or SIGTERM, then closes its ports.

Each simulator NAME is a module ``firmware_sim.launch.<name>`` providing
``add_arguments(parser)`` and ``start(args) -> Running`` where ``Running`` has
``endpoints: dict``, ``close()`` and ``backdoor`` (a
:class:`firmware_sim.backdoor.Backdoor` of its operations). The launcher
serves every simulator's backdoor the same way, on an owner-only Unix socket
announced as ``"backdoor"``.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import json
import os
import signal
import sys
import threading
from typing import Any, NoReturn, Protocol

from firmware_sim.backdoor import Backdoor, BackdoorServer

#: simulator -> (module, one-line help)
SIMULATORS: dict[str, tuple[str, str]] = {
    "dynamixel": ("firmware_sim.launch.dynamixel",
                  "Dynamixel servos (XM430-W350, MX-64) on one pseudo-terminal"),
    "maestro": ("firmware_sim.launch.maestro",
                "Pololu-Maestro-compatible PWM controller with MG995 servos (+ gripper)"),
    "hydraulic": ("firmware_sim.launch.hydraulic",
                  "TUM hydraulic drive nodes on slcan CAN + Modbus load cell"),
    "hand": ("firmware_sim.launch.hand",
             "a whole hand from its profile: every device on its transport, with its world"),
}


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line, exit 2, as every handctl command (docs/cli.md)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} (see --help)\n")


def _priority(text: str) -> int:
    """A SCHED_FIFO priority 1-99, or 0 for the normal scheduler."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 99:
        raise argparse.ArgumentTypeError(f"{text!r} is not 0 (off) or a priority 1-99")
    return value


class Running(Protocol):
    """What a simulator's ``start`` returns."""

    endpoints: dict[str, Any]

    def close(self) -> None: ...


def main(argv: list[str] | None = None) -> int:
    """Parse the command line, start the simulator, announce READY, serve."""
    parser = _Parser(prog="python -m firmware_sim",
                     description="Firmware simulator for handctl devices.")
    sub = parser.add_subparsers(dest="name", metavar="NAME", required=True, parser_class=_Parser)
    modules = {}
    wanted = (sys.argv[1:] if argv is None else argv)[:1]
    for name, (modname, text) in SIMULATORS.items():
        p = sub.add_parser(name, help=text, description=text)
        # Import only the chosen simulator's module (others may pull heavy deps).
        if wanted == [name]:
            modules[name] = importlib.import_module(modname)
            modules[name].add_arguments(p)
        p.add_argument("--rt-priority", type=_priority, default=0,
                       metavar="N", help="run every thread of the simulator under "
                       "SCHED_FIFO at N (0 = the normal scheduler, the default); it stands "
                       "in for the devices' own microcontrollers, which never wait for the "
                       "host's CPU")
    args = parser.parse_args(argv)
    module = modules[args.name]
    if args.rt_priority:
        # Before any thread starts: Linux threads inherit the creator's policy. The same
        # call as handctl.daemon.realtime (the import rule keeps the two packages apart).
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
        except (OSError, AttributeError) as exc:
            print(f"firmware_sim {args.name}: --rt-priority {args.rt_priority}: not "
                  f"available ({exc}); running under the normal scheduler", file=sys.stderr)
    # Device replies are computed in a port's reader thread and paced out by
    # its writer thread; with CPython's default 5 ms GIL switch interval the
    # writer could wait milliseconds for a servo whose reply is due in 500 µs.
    sys.setswitchinterval(0.0002)
    try:
        running: Running = module.start(args)
    except ValueError as exc:
        # Every spec and profile check raises a ValueError subclass (FaultSpecError,
        # ObjectSpecError, RealismError, ProfileError ...): the command line's to fix.
        print(f"firmware_sim {args.name}: cannot start: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # a port that cannot open: report it on READY's stderr
        print(f"firmware_sim {args.name}: cannot start: {exc}", file=sys.stderr)
        return 1
    stop = threading.Event()

    def _on_signal(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    server: BackdoorServer | None = None
    door = getattr(running, "backdoor", None)
    if isinstance(door, Backdoor):
        server = BackdoorServer(door)
        running.endpoints["backdoor"] = server.endpoint
    # What start() built lives as long as the process: keep it out of the collector's
    # full collections (they stop every thread, replies included; handctl daemon does
    # the same)
    gc.collect()
    gc.freeze()
    print("READY " + json.dumps(running.endpoints), flush=True)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        if server is not None:
            server.close()
        running.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
