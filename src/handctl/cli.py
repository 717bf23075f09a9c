"""``handctl``: the command-line entry point.

Each command lives in its own module under :mod:`handctl.commands` and is
imported only when used, so ``handctl dxl scan`` does not pay for scipy and a
broken optional piece never stops the others from running. A command module
provides ``main(argv: list[str], prog: str) -> int``.
"""

from __future__ import annotations

import importlib
import sys

#: command -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("handctl.commands.demo", "run the demo against the built-in simulator"),
    "dxl": ("handctl.commands.dxl", "Dynamixel bus: scan, ping, read, write, monitor"),
    "servo": ("handctl.commands.servo", "hobby servos on a Maestro: set, get, sweep, calibrate"),
    "analyze": ("handctl.commands.analyze", "reproduce the seeds' tables and figures"),
    "calibrate": ("handctl.commands.calibrate", "fit oil-model coefficients of a hydraulic drive"),
    "supervisor": ("handctl.commands.supervisor", "grasp-sequence state machines: graph, methods"),
    "daemon": ("handctl.commands.daemon", "run the control daemon for one hand (loop, API, MCAP)"),
    "ctl": ("handctl.commands.ctl", "send one request to the control daemon's API"),
}


def version() -> str:
    """``handctl VERSION`` from the installed distribution's metadata."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return f"handctl {dist_version('handctl')}"
    except PackageNotFoundError:  # running from a checkout without install
        return "handctl (not installed)"


def usage() -> str:
    """The top-level help text."""
    lines = ["usage: handctl COMMAND [ARGS...]", "", "commands:"]
    lines += [f"  {name:<10} {text}" for name, (_, text) in COMMANDS.items()]
    lines += ["", "Run `handctl COMMAND --help` for a command's options.",
              "Exit status: 0 success, 1 device or runtime failure, 2 usage error.",
              "`handctl --version` prints the version."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Dispatch to the command module named by the first argument."""
    args = sys.argv[1:] if argv is None else argv
    if args[:1] in (["-h"], ["--help"]):
        print(usage())
        return 0
    if args[:1] == ["--version"]:
        print(version())
        return 0
    if not args or args[0] not in COMMANDS:
        # one line, like every usage error (README "Conventions"); --help lists the commands
        what = f"unknown command {args[0]!r}" if args else "no command given"
        print(f"handctl: {what}; choose from {', '.join(COMMANDS)} (see --help)",
              file=sys.stderr)
        return 2
    name, rest = args[0], args[1:]
    module = importlib.import_module(COMMANDS[name][0])
    result: int = module.main(rest, prog=f"handctl {name}")
    return result


if __name__ == "__main__":
    sys.exit(main())
