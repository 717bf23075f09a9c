"""The cases of test_cli_bad_input.py: the issue's list and the table of every option.

``{NAME}`` in an argv is filled in by the test's ``world`` fixture: ``{DXL}`` / ``{MAESTRO}``
simulated devices on ptys, ``{TTY}`` a serial port that does not exist, ``{MISSING}``,
``{DIR}``, ``{UNWRITABLE}``, ``{NOT_UTF8}``, ``{TMP}`` the working directory.
"""

from __future__ import annotations

import argparse
import importlib
from dataclasses import dataclass
from functools import cache
from typing import Any

#: The values every numeric option is given, and the path kinds every path option.
NUMERIC_VALUES = ("0", "-1", "nan", "inf", "x")
PATH_VALUES = ("{MISSING}", "{DIR}", "{UNWRITABLE}", "{NOT_UTF8}")


@dataclass(frozen=True)
class Case:
    """One command line and what must happen."""

    id: str
    command: str  # "dxl scan", "analyze ruth-map"...
    argv: tuple[str, ...]
    status: int | tuple[int, ...]  # 2 usage, 1 device/runtime, 0 ok
    names: str = ""  # what the one stderr line must contain
    why: str = ""  # for status 1 or 0: why that is right
    parse_only: bool = False
    writes: bool = False  # a valid run that writes its output file
    values: tuple[str, ...] = ()


@dataclass(frozen=True)
class Command:
    """A command's base argv (every positional given), how its valid values run."""

    base: tuple[str, ...]
    positionals: dict[str, int]  # dest -> index in base
    valid: int | tuple[int, ...] | None  # status of a run with a valid value; None: parse only
    valid_why: str


_BUS_STATUS_WHY = "the value is valid and the simulated servos answer"
_DXL_BUS = ("--port", "{DXL}")
COMMANDS: dict[str, Command] = {
    "dxl scan": Command(("dxl", "scan", *_DXL_BUS, "--max-id", "3"), {}, 0, _BUS_STATUS_WHY),
    "dxl ping": Command(("dxl", "ping", *_DXL_BUS, "1"), {"id": 4}, 0, _BUS_STATUS_WHY),
    "dxl read": Command(("dxl", "read", *_DXL_BUS, "1", "Goal Position"), {"id": 4, "item": 5},
                        0, _BUS_STATUS_WHY),
    "dxl write": Command(("dxl", "write", *_DXL_BUS, "1", "Goal Position", "3.0"),
                         {"id": 4, "item": 5, "value": 6}, 0, _BUS_STATUS_WHY),
    "dxl monitor": Command(("dxl", "monitor", *_DXL_BUS, "--ids", "1,2", "--count", "1",
                            "--rate", "100"), {}, 0, _BUS_STATUS_WHY),
    "dxl reboot": Command(("dxl", "reboot", *_DXL_BUS, "1"), {"id": 4}, 0, _BUS_STATUS_WHY),
    "dxl recover": Command(("dxl", "recover", *_DXL_BUS, "1"), {"id": 4}, 0, _BUS_STATUS_WHY),
    "dxl items": Command(("dxl", "items", "--model", "XM430-W350"), {}, 0, "a local table"),
    "dxl demo": Command(("dxl", "demo"), {}, None,
                        "runs the whole simulated demo (about 20 s); its own test does"),
    "servo set": Command(("servo", "set", "--port", "{MAESTRO}", "0", "1500"),
                         {"channel": 4, "value": 5}, 0, "the simulated Maestro takes it"),
    "servo get": Command(("servo", "get", "--port", "{MAESTRO}", "0"), {"channels_read": 4},
                         0, "the simulated Maestro answers"),
    "servo off": Command(("servo", "off", "--port", "{MAESTRO}", "0"), {"channels_read": 4},
                         0, "the simulated Maestro answers"),
    "servo errors": Command(("servo", "errors", "--port", "{MAESTRO}"), {}, 0,
                            "the simulated Maestro answers"),
    "servo sweep": Command(("servo", "sweep", "--port", "{MAESTRO}", "0", "--from", "1400",
                            "--to", "1600", "--step", "100", "--dwell-s", "0"), {"channel": 4},
                           0, "the simulated Maestro sweeps"),
    "servo calibrate": Command(("servo", "calibrate", "--port", "{MAESTRO}", "0", "--points",
                                "1000:-45,1500:0,2000:45", "--out", "{TMP}/cal.toml",
                                "--dwell-s", "0"), {"channel": 4}, 0,
                               "the simulated Maestro moves; the calibration is written"),
    "calibrate oil": Command(("calibrate", "oil", "--node", "1", "--profile", "{TMP}/tum.toml",
                              "--can", "slcan:{TTY}", "--loadcell", "tcp://127.0.0.1:9"), {}, 1,
                             "the value is valid; no CAN adapter is plugged in (a device "
                             "failure, nothing written)"),
    "supervisor graph": Command(("supervisor", "graph", "--profile", "ruth"), {}, 0, "no bus"),
    "supervisor methods": Command(("supervisor", "methods", "--profile", "ruth"), {}, 0,
                                  "no bus"),
    "daemon": Command(("daemon", "--profile", "{TMP}/ruth.toml", "--endpoints",
                       '{{"dxl": "serial:{TTY}"}}', "--socket", "{TMP}/d.sock", "--record",
                       "{TMP}/rec"), {}, 1,
                      "the value is valid; the profile's servo port does not exist (a device "
                      "failure before the socket or the recording is made)"),
    "ctl": Command(("ctl", "status", "--socket", "{TMP}/none.sock"), {"method": 1}, 1,
                   "the value is valid; no daemon listens there"),
    "sim hand": Command(("SIM", "hand", "--profile", "{TMP}/ruth.toml", "--faults",
                         "overload=nosuch"), {}, 2,
                        "every valid run serves until stopped: the base has a bad --faults so "
                        "that only the swept option is judged first (path options)"),
    "analyze grasp-tester": Command(("analyze", "grasp-tester"), {}, None,
                                    "the tester runs for ~20 s (tests/handctl/grasp run it)"),
    "analyze srrs-workspace": Command(("analyze", "srrs-workspace", "--skip-beta", "--tilts",
                                       "1", "--yaws", "1", "--torque-ratios", "0.5",
                                       "--fig4-readings", "moment"), {}, 0, "a small grid"),
    "analyze ruth-map": Command(("analyze", "ruth-map", "--grid", "4", "--skip-bounds"), {}, 0,
                                "a coarse map"),
    "analyze grasp-forces": Command(("analyze", "grasp-forces"), {}, None,
                                    "the analysis runs for ~12 s (test_analyze_grasp_forces)"),
    "analyze grasp-range": Command(("analyze", "grasp-range"), {}, None,
                                   "the analysis runs for ~10 s (tests/handctl/hands)"),
}

# Option kinds (what the option accepts; see expected()):
BUS = {"--port": "port", "--baud": "pos", "--protocol": ("ichoice", (1, 2)), "--echo": "flag",
       "--host-latency-ms": ("range", 0, 60000), "--return-delay-us": ("range", 0, 1e6),
       "--retries": "nonneg", "--status-return-level": ("ichoice", (0, 1, 2))}
MAESTRO = {"--port": "port", "--baud": "pos", "--device-number": ("int", 0, 127),
           "--protocol": "choice", "--crc": "flag", "--channels": ("ichoice", (6, 12, 18, 24)),
           "--timeout-s": "pos", "--calibration": "in", "--section": "text"}
SPEED = {"--speed": ("int", 0, 10000), "--accel": ("int", 0, 255)}
SWEEP: dict[str, dict[str, Any]] = {
    "dxl scan": {**BUS, "--ids": "ids", "--max-id": ("int", 0, 252), "--all-bauds": "flag",
                 "--both-protocols": "flag", "--json": "flag"},
    "dxl ping": {**BUS, "id": ("int", 0, 252)},
    "dxl read": {**BUS, "id": ("int", 0, 252), "item": "item", "--raw": "flag",
                 "--json": "flag"},
    "dxl write": {**BUS, "id": ("int", 0, 252), "item": "item", "value": "finite",
                  "--raw": "flag"},
    "dxl monitor": {**BUS, "--ids": "ids", "--rate": "pos", "--count": "nonneg",
                    "--json": "flag"},
    "dxl reboot": {**BUS, "id": ("int", 0, 252)},
    "dxl recover": {**BUS, "id": ("int", 0, 252)},
    "dxl items": {"--model": "text", "--protocol": ("ichoice", (1, 2))},
    "dxl demo": {"--model": "choice", "--ids": "ids", "--baud": "pos",
                 "--protocol": ("ichoice", (1, 2)), "--cycles": "pos"},
    "servo set": {**MAESTRO, **SPEED, "channel": "channel", "value": "finite", "--deg": "flag",
                  "--wait": "flag", "--wait-timeout-s": "pos"},
    "servo get": {**MAESTRO, "channels_read": "channel", "--json": "flag"},
    "servo off": {**MAESTRO, "channels_read": "channel"},
    "servo errors": {**MAESTRO, "--json": "flag"},
    "servo sweep": {**MAESTRO, **SPEED, "channel": "channel", "--from": "finite",
                    "--to": "finite", "--step": "pos", "--dwell-s": "nonneg",
                    "--cycles": "pos", "--deg": "flag"},
    "servo calibrate": {**MAESTRO, "channel": "channel", "--points": "points",
                        "--angles": "list", "--out": "out_edit", "--name": "text",
                        "--min-us": "pos", "--max-us": "pos", "--dwell-s": "nonneg",
                        "--start-us": "pos"},
    "calibrate oil": {"--can": "can", "--node": ("int", 1, 127), "--loadcell": "can",
                      "--sim": "flag", "--profile": "in", "--drive": "text", "--out": "out_dir",
                      "--quick": "flag", "--cycles": "pos", "--bar-positions": "pos",
                      "--max-force-n": "pos", "--max-error": "fraction", "--sim-faults": "text",
                      "--refit": "in", "--no-write": "flag", "--no-tare": "flag",
                      "--json": "flag"},
    "daemon": {"--profile": "in", "--endpoints": "text", "--socket": "socket",
               "--activate": "flag", "--record": "out_dir", "--no-record": "flag",
               "--flush": ("range", 0.01, 1), "--rotate-mb": ("int", 1, 1_000_000),
               "--rotate-s": ("range", 1, 604800), "--keep": ("int", 1, 1_000_000),
               "--live": ("int", 1, 65535), "--client-buffer-kb": ("int", 1, 1_000_000),
               "--rate": ("range", 0.1, 2000), "--rt-priority": ("int", 0, 99),
               "--device-watchdog": "pos",
               "--stale-fault": "pos", "--supervisor": "text", "--log-format": "choice",
               "--log-level": "choice", "--zenoh": "in", "--zenoh-name": "text",
               "--zenoh-state-hz": "pos"},
    "ctl": {"method": "text", "params": "text", "--socket": "sock_in", "--timeout": "pos",
            "--count": "pos", "--compact": "flag", "--zenoh": "in"},
    "sim hand": {"--profile": "in", "--object": "text", "--faults": "text", "--realism": "text",
                 "--no-wire-timing": "flag"},
    "supervisor graph": {"--profile": "choice", "--format": "choice"},
    "supervisor methods": {"--profile": "choice", "--json": "flag"},
    "analyze grasp-tester": {"--json": "flag", "--stability": "choice", "--mu": "pos",
                             "--edges": ("int", 3, 256), "--settings": "in",
                             "--palm-check": "choice", "--third-link": "choice",
                             "--equator-tolerance": "nonneg", "--readings": "flag"},
    "analyze srrs-workspace": {"--json": "flag", "--plot": "out_file", "--skip-beta": "flag",
                               "--force-reading": "choice", "--torque-ratio": "pos",
                               "--torque-ratios": "poslist", "--fig4-readings": "text_list",
                               "--beta-l1-ratio": "fraction", "--max-tilt-deg": "pos",
                               "--tilts": "pos", "--max-yaw-deg": "nonneg", "--yaws": "pos",
                               "--mass-kg": "pos", "--mu": "nonneg"},
    "analyze ruth-map": {"--json": "flag", "--plot": "out_file", "--grid": ("int", 2, 2000),
                         "--max-step-deg": "pos", "--crank-mm": "pos", "--refine": "flag",
                         "--skip-bounds": "flag"},
    "analyze grasp-forces": {"--radius-mm": "pos", "--mass-kg": "pos", "--mu": "pos",
                             "--stability": "nonneg", "--separation-mm": "nonneg",
                             "--angle": "finite", "--json": "flag"},
    "analyze grasp-range": {"--profile": "in", "--scenario": "choice", "--radii": "poslist",
                            "--palm-widths-mm": "nonneglist",
                            "--baseline-stiffness-ratios": "poslist", "--sweep": "flag",
                            "--sweep-scenario": "choice", "--sweep-palm-width-mm": "nonneg",
                            "--k-beta": "poslist", "--k-alpha": "pos", "--phi1-deg": "finite",
                            "--phi-step-deg": "pos", "--phi-max-deg": "nonneg",
                            "--side": "choice", "--json": "flag", "--plot": "out_file",
                            "--palm-plot": "out_file"},
}
#: kinds that are neither numbers nor paths: flags, string choices (argparse refuses any
#: other string), free text (a TOML key, a servo name, a fault spec: explicit cases below)
NOT_SWEPT = {"flag", "choice", "text", "text_list"}

# Valid values whose run is not the command's plain valid outcome: (command, option,
# value) -> (status, why). A value the option accepts may still be a runtime failure.
SPECIAL: dict[tuple[str, str, str], tuple[int | tuple[int, ...], str]] = {}
for _cmd in ("dxl scan", "dxl ping", "dxl read", "dxl write", "dxl monitor", "dxl reboot",
             "dxl recover"):
    for _opt in ("--host-latency-ms", "--return-delay-us"):
        SPECIAL[(_cmd, _opt, "0")] = ((0, 1), "valid; with no allowance for the host's latency "
                                      "a loaded machine may time out (one line, exit 1)")
    SPECIAL[(_cmd, "--retries", "0")] = ((0, 1), "valid; without a retry one late reply on a "
                                         "loaded machine is a timeout (one line, exit 1)")
    SPECIAL[(_cmd, "--status-return-level", "0")] = (
        2 if _cmd in ("dxl read", "dxl monitor", "dxl recover") else 0,
        "valid; at Status Return Level 0 the servos answer PING only: a read is refused "
        "before it is sent (usage), a write or REBOOT is sent without awaiting a status")
    for _v in ("0",):
        SPECIAL[(_cmd, "id", _v)] = (1, "valid ID; no servo 0 on this bus: a timeout")
SPECIAL[("dxl scan", "--max-id", "0")] = ((0, 1), "valid; every servo answers a broadcast PING, "
                                           "--max-id only shortens the wait: IDs 1, 2 are found "
                                           "if they answer within it ('no servo answered' else)")
SPECIAL[("dxl scan", "--ids", "0")] = (1, "valid; no servo at ID 0: 'no servo answered'")
SPECIAL[("dxl monitor", "--ids", "0")] = (1, "valid ID; no servo 0 on this bus: a timeout")
SPECIAL[("dxl monitor", "--count", "0")] = (-1, "valid: 0 = until Ctrl-C (parse only)")
SPECIAL[("dxl write", "value", "-1")] = (1, "valid number; the servo's own Min/Max Position "
                                             "Limit (0..4095) refuse it with a Data Limit Error "
                                             "(nothing moves): the device's answer, one line")
for _cmd in ("servo set", "servo get", "servo off", "servo errors", "servo sweep",
             "servo calibrate"):
    SPECIAL[(_cmd, "--device-number", "0")] = (1, "valid; the Maestro is device 12 and ignores "
                                                  "packets for device 0: no answer")
SPECIAL[("servo set", "value", "0")] = (0, "0 µs = stop the pulses")
SPECIAL[("servo set", "value", "-1")] = (2, "not a Maestro target: refused before sending")
for _opt in ("--from", "--to"):
    SPECIAL[("servo sweep", _opt, "0")] = (0, "valid: 0 µs is 'off', and the Maestro clamps the "
                                              "targets to its channel limits as the real one does")
    SPECIAL[("servo sweep", _opt, "-1")] = (2, "not a Maestro target: refused before moving")
SPECIAL[("servo calibrate", "--angles", "0")] = (2, "one angle: jogging asks on stdin, which is "
                                                    "closed: 'no answer', nothing written")
SPECIAL[("servo calibrate", "--angles", "-1")] = (2, "as 0")
SPECIAL[("analyze srrs-workspace", "--mu", "0")] = (0, "frictionless: valid, nothing is stable")


# Refusals that name the bad value rather than the option: (command, option, value) -> text.
_NAMES = {("servo set", "value", "-1"): "pulse -1.0 µs", ("servo sweep", "--from", "-1"):
          "pulse -1.0 µs", ("servo sweep", "--to", "-1"): "pulse -1.0 µs",
          # ctl --zenoh takes hands/<name> METHOD: a readable config with the base's bare
          # METHOD is refused for the words, naming --zenoh
          ("ctl", "--zenoh", "{NOT_UTF8}"): "--zenoh",
          **{(c, "--status-return-level", "0"): "Status Return Level 0"
             for c in ("dxl read", "dxl monitor", "dxl recover")}}


@cache
def option_parsers() -> dict[str, argparse.ArgumentParser]:
    """Every command's argparse parser, by command path."""
    from handctl.commands import analyze, calibrate, ctl, daemon, dxl, dxl_demo, servo, supervisor

    out: dict[str, argparse.ArgumentParser] = {}

    def subparsers(prefix: str, parser: argparse.ArgumentParser) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    if not (prefix == "dxl" and name == "demo"):
                        out[f"{prefix} {name}"] = sub
    subparsers("dxl", dxl._parser("handctl dxl"))
    out["dxl demo"] = dxl_demo._parser("handctl dxl demo")
    subparsers("servo", servo.build_parser("handctl servo"))
    subparsers("calibrate", calibrate._parser("handctl calibrate"))
    subparsers("supervisor", supervisor.build_parser("handctl supervisor"))
    out["daemon"] = daemon.build_parser("handctl daemon")
    out["ctl"] = ctl.build_parser("handctl ctl")
    from firmware_sim.launch import hand

    sim = argparse.ArgumentParser(prog="python -m firmware_sim hand")
    hand.add_arguments(sim)
    out["sim hand"] = sim
    for name, (module, _) in analyze.ANALYSES.items():
        m = importlib.import_module(module)
        build = getattr(m, "build_parser", None) or m._parser
        out[f"analyze {name}"] = build(f"handctl analyze {name}")
    return out


def expected(command: str, option: str, kind: Any, value: str) -> tuple[int | tuple[int, ...],
                                                                        str]:
    """(status, why) of ``command`` with ``option`` given ``value`` (None status: valid)."""
    special = SPECIAL.get((command, option, value))
    if special is not None:
        return special
    ok = _accepted(kind, value)
    if ok is None:
        return 2, "refused at parse time"
    cmd = COMMANDS[command]
    return (-1 if cmd.valid is None else cmd.valid), f"valid: {cmd.valid_why}"


def _accepted(kind: Any, value: str) -> bool | None:
    """True if the option type accepts the value (None: it refuses it)."""
    try:
        number = float(value)
    except ValueError:
        return None
    if number != number or abs(number) == float("inf"):
        return None  # no option takes nan or inf
    if kind in ("pos", "poslist", "fraction"):
        return True if number > 0 and (kind != "fraction" or number < 1) else None
    if kind in ("nonneg", "nonneglist"):
        return True if number >= 0 else None
    if kind in ("finite", "list"):
        return True
    if kind in ("ids", "channel"):
        return True if number == 0 else None
    if isinstance(kind, tuple) and kind[0] in ("int", "range"):
        return True if kind[1] <= number <= kind[2] else None
    if isinstance(kind, tuple) and kind[0] == "ichoice":
        return True if int(number) in kind[1] and value.lstrip("-").isdigit() else None
    return None  # points, item, can: none of the five values is one


def _path_expected(command: str, kind: str, value: str
                   ) -> tuple[int | tuple[int, ...], str, str, bool]:
    """(status, names, why, writes) of a path option given a path value."""
    if kind == "port":
        return 1, "cannot open serial port", "a path that is not a serial device: the " \
                                             "device cannot be opened", False
    if kind == "can":
        return 2, "expected", "not INTERFACE:CHANNEL / tcp://HOST:PORT: refused", False
    if kind == "socket":
        if value == "{MISSING}":
            return 1, "cannot open serial port", "a socket in a directory that can be created: " \
                                                 "valid; the servo port is missing (nothing " \
                                                 "created)", False
        return 2, "", "a directory, an unwritable place or a file that is not a socket: " \
                      "refused", False
    if kind == "sock_in":
        return 1, "cannot connect to the daemon", "no daemon listens there", False
    if kind == "in" and command == "sim hand":
        return 2, value, "a profile that is missing, a directory or not UTF-8: refused, " \
                         "the path named", False
    if kind == "in":
        return 2, "{NOT_UTF8}" if value == "{NOT_UTF8}" else "", \
            "an input that is missing, a directory or not UTF-8: refused", False
    if kind == "out_dir":
        if value in ("{MISSING}", "{DIR}"):
            return 1, "cannot open", "a directory that can be created or exists: valid; no CAN " \
                                     "adapter (and the missing one is not created)", False
        return 2, "", "not a directory one can create: refused", False
    if kind == "out_edit":
        return 2, "{NOT_UTF8}" if value == "{NOT_UTF8}" else "", \
            "a calibration file in a missing directory, a directory, a place nobody can write, " \
            "or a non-UTF-8 file: refused, the file unchanged", False
    # out_file: a PNG the analysis writes
    if value == "{NOT_UTF8}":
        status = COMMANDS[command].valid
        return (-1 if status is None else status), "", "an existing file: replaced by the " \
                                                       "plot", True
    return 2, "", "a file in a missing directory, a directory or an unwritable place: refused", \
        False


def _shown(kind: str, value: str) -> str:
    """The path given on the command line for a path kind: "missing" for an output is a
    file in a directory that does not exist (or, for a directory, a new one)."""
    if value != "{MISSING}":
        return value
    return {"out_file": "{TMP}/no-such-dir/plot.png", "out_edit": "{TMP}/no-such-dir/cal.toml",
            "out_dir": "{TMP}/new-dir", "socket": "{TMP}/new-dir/d.sock"}.get(kind, value)


PATH_KINDS = ("port", "can", "in", "out_dir", "out_edit", "out_file", "socket", "sock_in")


def sweep_cases() -> list[Case]:
    """Every numeric option with 0, -1, nan, inf, x; every path option with the four paths."""
    cases = []
    for command, options in SWEEP.items():
        cmd = COMMANDS[command]
        for option, kind in options.items():
            if kind in NOT_SWEPT or kind == "item":
                continue
            is_path = kind in PATH_KINDS
            for value in PATH_VALUES if is_path else NUMERIC_VALUES:
                if is_path:
                    status, names, why, writes = _path_expected(command, kind, value)
                    names = names or option
                else:
                    status, why = expected(command, option, kind, value)
                    names = option if option.startswith("-") else "argument " + (
                        "channel" if option == "channels_read" else option)
                    writes = command == "servo calibrate" and status == 0
                if status != 2 and status != -1:
                    names = names if is_path else ""  # a device failure names the device
                names = _NAMES.get((command, option, value), names)
                argv = list(cmd.base)
                shown = _shown(kind, value) if is_path else value
                if option in cmd.positionals:
                    argv[cmd.positionals[option]] = shown
                else:
                    argv += [option, shown]
                cases.append(Case(f"{command} {option}={value}", command, tuple(argv),
                                  0 if status == -1 else status, names, why, status == -1,
                                  writes, (value,)))
    return cases


def _case(id_: str, argv: str, status: int | tuple[int, ...], names: str, why: str = "",
          writes: bool = False) -> Case:
    words = tuple(argv.split("|")) if argv else ()
    command = " ".join(words[:2])
    return Case(id_, command, words, status, names, why, writes=writes)


def explicit_cases() -> list[Case]:
    """Issue 9 item 11's list, then what the audit's sweep and the fuzz run added."""
    d, m = "dxl|{sub}|--port|{DXL}", "servo|{sub}|--port|{MAESTRO}"
    oil = "calibrate|oil|--node|1|--profile|{TMP}/tum.toml|--can|slcan:{TTY}|--loadcell|" \
          "tcp://127.0.0.1:9"
    sweep = m.format(sub="sweep", MAESTRO="{MAESTRO}") + "|0|--from|1400|--to|1600|--dwell-s|0"
    cal = m.format(sub="calibrate", MAESTRO="{MAESTRO}") + "|0|--dwell-s|0"
    return [
        # -- the list of item 11 -------------------------------------------------------------
        _case("non-UTF-8 hand profile (calibrate oil)",
              "calibrate|oil|--node|1|--profile|{NOT_UTF8}|--refit|{TMP}/empty.csv", 2,
              "{NOT_UTF8}"),
        _case("non-UTF-8 hand profile (analyze grasp-range)",
              "analyze|grasp-range|--profile|{NOT_UTF8}", 2, "{NOT_UTF8}"),
        _case("non-UTF-8 calibration (servo get)",
              m.format(sub="get", MAESTRO="{MAESTRO}") + "|--calibration|{NOT_UTF8}|0", 2,
              "{NOT_UTF8}"),
        _case("non-UTF-8 calibration file to update (servo calibrate --out)",
              cal + "|--points|1000:0,2000:90|--out|{NOT_UTF8}", 2, "{NOT_UTF8}"),
        _case("non-UTF-8 tester settings (analyze grasp-tester)",
              "analyze|grasp-tester|--settings|{NOT_UTF8}", 2, "{NOT_UTF8}"),
        _case("non-UTF-8 record (calibrate oil --refit)", oil + "|--refit|{TMP}/latin1.csv", 2,
              "latin1.csv"),
        _case("dxl --baud 0", d.format(sub="scan", DXL="{DXL}") + "|--baud|0", 2, "--baud"),
        _case("servo --baud 0", m.format(sub="get", MAESTRO="{MAESTRO}") + "|0|--baud|0", 2,
              "--baud"),
        _case("dxl demo --baud 0", "dxl|demo|--baud|0", 2, "--baud"),
        _case("dxl monitor --rate 0", d.format(sub="monitor", DXL="{DXL}") + "|--ids|1|--rate|0",
              2, "--rate"),
        _case("dxl monitor --rate -1",
              d.format(sub="monitor", DXL="{DXL}") + "|--ids|1|--rate|-1", 2, "--rate"),
        _case("dxl write ... inf", d.format(sub="write", DXL="{DXL}") + "|1|Goal Position|inf",
              2, "argument value"),
        _case("servo sweep --step nan", sweep + "|--step|nan", 2, "--step"),
        _case("servo sweep --dwell-s -1", sweep + "|--dwell-s|-1", 2, "--dwell-s"),
        _case("servo calibrate --angles=x,y", cal + "|--angles=x,y|--out|{TMP}/c.toml", 2,
              "--angles"),
        _case("unwritable servo calibrate --out",
              cal + "|--points|1000:0,2000:90|--out|{UNWRITABLE}/c.toml", 2, "--out"),
        _case("unwritable calibrate oil --out", oil + "|--out|{TMP}/blocker/out", 2, "--out"),
        _case("unwritable analyze --plot", "analyze|ruth-map|--plot|{UNWRITABLE}.png", 2,
              "--plot"),
        _case("calibrate oil --bar-positions 0", oil + "|--bar-positions|0", 2,
              "--bar-positions"),
        _case("calibrate oil --bar-positions -3", oil + "|--bar-positions|-3", 2,
              "--bar-positions"),
        _case("calibrate oil --refit empty.csv",
              "calibrate|oil|--node|1|--profile|{TMP}/tum.toml|--refit|{TMP}/empty.csv", 2,
              "empty.csv"),
        _case("dxl demo --cycles 0", "dxl|demo|--cycles|0", 2, "--cycles"),
        _case("dxl demo --cycles -1", "dxl|demo|--cycles|-1", 2, "--cycles"),
        _case("servo sweep --cycles 0", sweep + "|--cycles|0", 2, "--cycles"),
        _case("calibrate oil --cycles -1", oil + "|--cycles|-1", 2, "--cycles"),
        _case("dxl scan --max-id -1", d.format(sub="scan", DXL="{DXL}") + "|--max-id|-1", 2,
              "--max-id"),
        _case("dxl write --raw 2.7",
              d.format(sub="write", DXL="{DXL}") + "|1|Goal Position|2.7|--raw", 2,
              "argument value"),
        # -- beyond the list: the sweep's and the fuzz run's findings -------------------------
        _case("servo sweep --step 1e-9 (2e11 targets)", sweep + "|--step|1e-9", 2, "--step"),
        _case("servo sweep --dwell-s 1e308", sweep + "|--dwell-s|1e308", 2, "--dwell-s"),
        _case("servo get --timeout-s 1e308",
              m.format(sub="get", MAESTRO="{MAESTRO}") + "|0|--timeout-s|1e308", 2,
              "--timeout-s"),
        _case("dxl monitor --rate 1e-300 (a sleep of 1e300 s)",
              d.format(sub="monitor", DXL="{DXL}") + "|--ids|1|--rate|1e-300", 2, "--rate"),
        _case("dxl write 1e308 (no register holds it)",
              d.format(sub="write", DXL="{DXL}") + "|1|Goal Position|1e308", 2, "Goal Position"),
        _case("dxl scan --ids 1-99999999999", d.format(sub="scan", DXL="{DXL}") +
              "|--ids|1-99999999999", 2, "--ids"),
        _case("the endpoint's baud is used", "dxl|ping|--port|serial:{DXL}?baud=57600|1", 0, "",
              "the endpoint says 57600: no --baud needed"),
        _case("--baud contradicting the endpoint",
              "dxl|ping|--port|serial:{DXL}?baud=1000000|--baud|57600|1", 2, "--baud"),
        _case("--all-bauds with an endpoint that fixes the baud",
              "dxl|scan|--port|serial:{DXL}?baud=57600|--all-bauds", 2, "--all-bauds"),
        _case("dxl --port of another scheme", "dxl|ping|--port|usb:/dev/ttyUSB0|1", 2, "--port"),
        _case("servo --port of another scheme",
              "servo|get|--port|tcp://127.0.0.1:502|0", 2, "--port"),
        _case("servo --baud contradicting the endpoint",
              "servo|get|--port|serial:{MAESTRO}?baud=9600|--baud|115200|0", 2, "--baud"),
        _case("calibrate oil --can of an unknown interface", oil + "|--can|kvaser:0", 2, "--can"),
        _case("calibrate oil --loadcell not Modbus TCP", oil + "|--loadcell|udp://1.2.3.4:5", 2,
              "--loadcell"),
        _case("calibrate oil --can bit rate contradicting the profile",
              oil + "|--can|slcan:{TTY}?bitrate=500000", 2, "--can"),
        _case("a refused command line creates no --out directory",
              oil + "|--out|{TMP}/new-dir|--cycles|0", 2, "--cycles"),
        _case("calibrate oil --drive that is not in the profile", oil + "|--drive|nosuch", 2,
              "nosuch"),
        _case("dxl read of an unknown item",
              d.format(sub="read", DXL="{DXL}") + "|1|Goal Possition", 2, "Goal Possition"),
        _case("dxl items --model XM999", "dxl|items|--model|XM999", 2, "XM999"),
        _case("supervisor graph --profile bogus", "supervisor|graph|--profile|bogus", 2,
              "--profile"),
        _case("no command", "", 2, "no command given"),
        _case("unknown command", "bogus", 2, "unknown command 'bogus'"),
        _case("analyze without an analysis", "analyze", 2, "no analysis given"),
        _case("unknown analysis", "analyze|bogus", 2, "unknown analysis 'bogus'"),
        _case("servo set on a channel no Maestro has", m.format(sub="set", MAESTRO="{MAESTRO}")
              + "|99|1500", 2, "argument channel"),
        # -- the newer commands: daemon, ctl, supervisor, the whole-hand simulator ------------
        *newer_cases(),
    ]


def newer_cases() -> list[Case]:
    """``handctl daemon``, ``handctl ctl``, ``handctl supervisor``, ``python -m firmware_sim
    hand``: bad input one line, exit 2; a missing device or daemon one line, exit 1."""
    dmn = "daemon|--profile|{TMP}/ruth.toml|--socket|{TMP}/d.sock|--no-record"
    dxl_missing = '|--endpoints|{{"dxl": "serial:{TTY}"}}'
    ctl = "ctl|status|--socket|{TMP}/none.sock"
    sim = "SIM|hand|--profile|{TMP}/ruth.toml"
    return [
        _case("daemon without --profile", "daemon", 2, "--profile"),
        _case("daemon --endpoints not JSON", dmn + "|--endpoints|{{bad", 2, "--endpoints"),
        _case("daemon --endpoints not an object", dmn + "|--endpoints|[1]", 2, "--endpoints"),
        _case("daemon --endpoints naming a bus the profile lacks",
              dmn + '|--endpoints|{{"dxll": "serial:{TTY}"}}', 2, "no bus 'dxll'"),
        _case("daemon --endpoints with a bad endpoint",
              dmn + '|--endpoints|{{"dxl": "usb:{TTY}"}}', 2, "--endpoints"),
        _case("daemon accepts a simulator's whole READY line (backdoor ignored)",
              dmn + '|--endpoints|READY {{"dxl": "serial:{TTY}", "backdoor": "unix:/x"}}', 1,
              "cannot open serial port", "valid; the port is missing: a device failure"),
        _case("daemon with a missing servo port", dmn + dxl_missing, 1, "cannot open serial port",
              "a device failure; nothing is created (no socket)"),
        _case("daemon --profile not UTF-8", "daemon|--profile|{NOT_UTF8}|--no-record", 2,
              "{NOT_UTF8}"),
        _case("daemon --profile of no known hand", "daemon|--profile|{TMP}/latin1.csv", 2,
              "latin1.csv"),
        _case("daemon --rate 0", dmn + "|--rate|0", 2, "--rate"),
        _case("daemon --rate 1e308", dmn + "|--rate|1e308", 2, "--rate"),
        _case("daemon --flush 2 (a crash would lose 2 s)", dmn + "|--flush|2", 2, "--flush"),
        _case("daemon --flush 1e-300", dmn + "|--flush|1e-300", 2, "--flush"),
        _case("daemon --device-watchdog 1e308", dmn + "|--device-watchdog|1e308", 2,
              "--device-watchdog"),
        _case("daemon --stale-fault -1", dmn + "|--stale-fault|-1", 2, "--stale-fault"),
        _case("daemon --rotate-s 1e308", dmn + "|--rotate-s|1e308", 2, "--rotate-s"),
        _case("daemon --live 70000", dmn + "|--live|70000", 2, "--live"),
        _case("daemon --socket longer than a Unix socket path",
              "daemon|--profile|{TMP}/ruth.toml|--socket|{TMP}/" + "s" * 120, 2, "--socket"),
        _case("daemon --socket on a regular file (never replaced)",
              "daemon|--profile|{TMP}/ruth.toml|--socket|{TMP}/empty.csv", 2, "not a socket"),
        _case("daemon --record unwritable", "daemon|--profile|{TMP}/ruth.toml|--record|"
              "{UNWRITABLE}/rec", 2, "--record"),
        _case("daemon --record and --no-record", dmn + "|--record|{TMP}/rec", 2, "--record"),
        _case("daemon --supervisor not MODULE:CALLABLE", dmn + dxl_missing +
              "|--supervisor|nocolon", 2, "MODULE:CALLABLE"),
        _case("daemon --supervisor that cannot be imported", dmn + dxl_missing +
              "|--supervisor|nosuchmodule:build", 2, "nosuchmodule"),
        _case("daemon --log-level loud", dmn + "|--log-level|loud", 2, "--log-level"),
        _case("ctl without a method", "ctl", 2, "method"),
        _case("ctl PARAMS not JSON", ctl + "|{{not json", 2, "PARAMS"),
        _case("ctl PARAMS neither an object nor KEY=VALUE", ctl + "|[1, 2]", 2, "KEY=VALUE"),
        _case("ctl a word that is not KEY=VALUE", ctl + "|pose", 2, "'pose'"),
        _case("ctl --timeout 0", ctl + "|--timeout|0", 2, "--timeout"),
        _case("ctl --timeout 1e308 (settimeout overflows)", ctl + "|--timeout|1e308", 2,
              "--timeout"),
        _case("ctl --count 0", "ctl|subscribe|--count|0", 2, "--count"),
        _case("ctl without a daemon", ctl, 1, "cannot connect to the daemon",
              "no daemon: a runtime failure"),
        _case("ctl to a file that is not a socket", "ctl|status|--socket|{TMP}/empty.csv", 1,
              "cannot connect to the daemon", "no daemon there"),
        _case("supervisor without an action", "supervisor", 2, "ACTION"),
        _case("supervisor bogus action", "supervisor|bogus", 2, "'bogus'"),
        _case("supervisor graph --format png", "supervisor|graph|--profile|ruth|--format|png",
              2, "--format"),
        _case("supervisor methods of an unknown hand", "supervisor|methods|--profile|robot", 2,
              "--profile"),
        _case("firmware_sim without a simulator", "SIM", 2, "NAME"),
        _case("firmware_sim bogus simulator", "SIM|bogus", 2, "'bogus'"),
        _case("firmware_sim hand without --profile", "SIM|hand", 2, "--profile"),
        _case("firmware_sim hand --faults unknown key", sim + "|--faults|melt=1", 2, "'melt'"),
        _case("firmware_sim hand --faults not a joint", sim + "|--faults|overload=thumb", 2,
              "'thumb'"),
        _case("firmware_sim hand --faults probability 2", sim + "|--faults|dxl.drop=2", 2,
              "dxl.drop"),
        _case("firmware_sim hand --object teapot", sim + "|--object|teapot", 2, "'teapot'"),
        _case("firmware_sim hand --object negative radius", sim + "|--object|sphere:r=-3mm", 2,
              "r=-3mm"),
        _case("firmware_sim hand --realism wobble", sim + "|--realism|wobble", 2, "'wobble'"),
        _case("firmware_sim hand --profile not UTF-8", "SIM|hand|--profile|{NOT_UTF8}", 2,
              "{NOT_UTF8}"),
        _case("firmware_sim hand --profile missing", "SIM|hand|--profile|{MISSING}", 2,
              "{MISSING}"),
        _case("firmware_sim hand --profile of no simulated hand",
              "SIM|hand|--profile|{TMP}/latin1.csv", 2, "latin1.csv"),
    ]
