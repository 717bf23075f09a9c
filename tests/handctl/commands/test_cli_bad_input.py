"""Every bad input of issue 9 item 11, and the audit's sweep beyond it, through ``handctl``.

Each case runs the real entry point (``handctl.cli.main`` or ``python -m firmware_sim``'s
``main``, in-process; a few through the installed ``handctl`` script and the launcher in
a subprocess), every command of ``handctl --help`` (daemon, ctl and supervisor included)
and the whole-hand simulator, and asserts: the exit status the case
states (2 = usage, 1 = a genuine device or runtime failure, 0 = the value is valid and
the command did its work), exactly one line on stderr naming the bad argument, no
traceback, and nothing written (the working directory, holding every file the case
names, is byte for byte the same afterwards).

The sweep (``SWEEP``) gives every numeric option of every command and subcommand of
``handctl --help`` the values 0, -1, nan, inf and a non-number, and every path option a
missing file, a directory, an unwritable place and a non-UTF-8 file. The option table
says what each option accepts; the expected status of each value follows from that and
from what the command does with a value it accepts: device commands run against
simulators on ptys (Dynamixel, Maestro) or a missing CAN adapter (exit 1: the device,
not the value, is missing); analyses run if they take under a few seconds, otherwise
the value is only parsed (``PARSE_ONLY`` says why). ``test_every_option_is_swept``
keeps the table complete: a new option without a row fails it.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import logging
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from cli_cases import (
    COMMANDS,
    NUMERIC_VALUES,
    PATH_VALUES,
    SWEEP,
    Case,
    explicit_cases,
    option_parsers,
    sweep_cases,
)

from firmware_sim.__main__ import main as sim_main
from firmware_sim.clock import SteppedClock
from firmware_sim.devices.dynamixel import SimulatedDynamixelBus
from firmware_sim.devices.maestro import ChannelSettings, SimulatedMaestro
from handctl.cli import main as handctl_main

REPO = Path(__file__).resolve().parents[3]


@dataclass
class Outcome:
    status: int | None
    out: str
    err: str
    traceback: str | None


def run_handctl(argv: list[str]) -> Outcome:
    """``handctl ARGV`` in-process (``SIM ARGV``: ``python -m firmware_sim ARGV``): exit
    status, stdout, stderr, and any exception that escaped (what a user would see as a
    traceback)."""
    out, err = io.StringIO(), io.StringIO()
    status: int | None
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level  # `handctl daemon` configures logging
    switch = sys.getswitchinterval()  # the daemon and the simulators shorten it
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = sim_main(argv[1:]) if argv[:1] == ["SIM"] else handctl_main(argv)
    except SystemExit as exc:
        status = exc.code if isinstance(exc.code, int) else 2
    except BaseException as exc:  # a traceback is what the test looks for
        return Outcome(None, out.getvalue(), err.getvalue(), f"{type(exc).__name__}: {exc}")
    finally:
        root.handlers[:] = handlers
        root.setLevel(level)
        sys.setswitchinterval(switch)
    return Outcome(status, out.getvalue(), err.getvalue(), None)


def snapshot(root: Path) -> dict[str, str]:
    """Every file and directory under ``root`` with a hash of its bytes."""
    found = {}
    for path in sorted(root.rglob("*")):
        rel = str(path.relative_to(root))
        found[rel] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else "dir"
    return found


# -- the world the cases run in -----------------------------------------------------------
@pytest.fixture(scope="module")
def maestro() -> Iterator[str]:
    """A simulated Maestro (6-channel Micro, wide limits) on a pty: its serial port."""
    settings = ChannelSettings().with_limits_us(500, 2500)
    with SimulatedMaestro(wire_timing=False, clock=SteppedClock(),
                          channel_settings=settings) as sim:
        yield sim.path


@pytest.fixture(scope="module")
def dynamixel() -> Iterator[str]:
    """Two simulated XM430-W350 (IDs 1, 2) at the factory 57600 bps on a pty."""
    with SimulatedDynamixelBus(ids=[1, 2], baud=57600, wire_timing=False) as sim:
        yield sim.path


@pytest.fixture
def world(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, maestro: str,
          dynamixel: str) -> dict[str, str]:
    """A working directory with the files the cases name; ``{NAME}`` placeholders."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a-directory").mkdir()
    (tmp_path / "blocker").write_text("a regular file, so blocker/... cannot be created\n")
    (tmp_path / "latin1.toml").write_bytes("profile = \"h\u00e9idari\"\n".encode("latin-1"))
    (tmp_path / "latin1.csv").write_bytes("t_s,x\n0,\u00e9\n".encode("latin-1"))
    (tmp_path / "empty.csv").write_bytes(b"")
    shutil.copy(REPO / "configs" / "tum.toml", tmp_path / "tum.toml")
    shutil.copy(REPO / "configs" / "heidari.toml", tmp_path / "heidari.toml")
    shutil.copy(REPO / "configs" / "ruth.toml", tmp_path / "ruth.toml")
    return {"MAESTRO": maestro, "DXL": dynamixel, "TTY": str(tmp_path / "no-such-tty"),
            "MISSING": str(tmp_path / "no-such-file.toml"),
            "DIR": str(tmp_path / "a-directory"),
            # root passes every access() check: /proc is a place nobody can create files in
            "UNWRITABLE": "/proc/handctl-cannot-write-here",
            "NOT_UTF8": str(tmp_path / "latin1.toml"), "TMP": str(tmp_path)}


def _fill(argv: tuple[str, ...], names: dict[str, str]) -> list[str]:
    return [a.format(**names) for a in argv]


def check(case: Case, world: dict[str, str]) -> None:
    """Run one case and assert everything the module docstring promises."""
    argv = _fill(case.argv, world)
    if case.parse_only:
        # A value the option accepts, for a command that would run for many seconds: the
        # parser must take it (the command's own tests run it).
        parse, rest = option_parsers()[case.command], argv[len(case.command.split()):]
        parse.parse_args(rest)
        return
    root = Path(world["TMP"])
    before = snapshot(root)
    outcome = run_handctl(argv)
    assert outcome.traceback is None, f"{argv}: traceback {outcome.traceback}"
    lines = outcome.err.strip().splitlines()
    allowed = case.status if isinstance(case.status, tuple) else (case.status,)
    assert outcome.status in allowed, f"{argv}: exit {outcome.status}, stderr {lines}"
    if outcome.status != 0:
        assert len(lines) == 1, f"{argv}: stderr has {len(lines)} lines: {lines}"
        assert case.names.format(**world) in lines[0], f"{argv}: {lines[0]!r} does not " \
                                                       f"name {case.names!r}"
    assert "Traceback" not in outcome.err
    if not case.writes:
        assert snapshot(root) == before, f"{argv}: files changed"


@pytest.mark.parametrize("case", explicit_cases(), ids=lambda c: c.id)
def test_the_issue_s_bad_inputs(case: Case, world: dict[str, str]) -> None:
    check(case, world)


@pytest.mark.parametrize("case", sweep_cases(), ids=lambda c: c.id)
def test_every_numeric_and_path_option_with_bad_values(case: Case, world: dict[str, str]
                                                      ) -> None:
    check(case, world)


def test_every_option_is_swept() -> None:
    """Every option (and positional argument) of every command's parser has a row in
    SWEEP, so a new option cannot escape the audit."""
    missing = []
    for command, parser in option_parsers().items():
        table = SWEEP.get(command, {})
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            name = action.option_strings[0] if action.option_strings else action.dest
            if name not in table:
                missing.append(f"{command} {name}")
    assert not missing, f"options without a row in cli_cases.SWEEP: {missing}"
    assert set(option_parsers()) == set(COMMANDS)


def test_the_sweep_is_the_audit_s_scale() -> None:
    """About 190 inputs in the audit; the sweep here is larger (every subcommand repeats
    its shared bus options)."""
    cases = sweep_cases()
    assert len(cases) >= 190
    assert {v for c in cases for v in c.values} >= set(NUMERIC_VALUES) | set(PATH_VALUES)


@pytest.mark.parametrize("argv", [["dxl", "scan", "--port", "/dev/null-x", "--baud", "0"],
                                  ["servo", "sweep", "--port", "/dev/null-x", "0", "--from",
                                   "1000", "--to", "2000", "--step", "nan"],
                                  ["calibrate", "oil", "--node", "1", "--bar-positions", "-3"],
                                  ["daemon", "--profile", str(REPO / "configs" / "ruth.toml"),
                                   "--rate", "1e308"],
                                  ["ctl", "move_to", "--socket", "/nonexistent/d.sock",
                                   "{bad json"],
                                  ["bogus-command"], []])
def test_the_installed_script_behaves_the_same(argv: list[str], tmp_path: Path) -> None:
    """The console script (a fresh interpreter, the real sys.argv) gives the same one line
    and exit 2 as the in-process entry point."""
    script = Path(sys.executable).with_name("handctl")
    proc = subprocess.run([str(script), *argv], capture_output=True, text=True, cwd=tmp_path,
                          timeout=120, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert list(tmp_path.iterdir()) == []


def test_the_simulator_launcher_behaves_the_same(tmp_path: Path) -> None:
    """``python -m firmware_sim hand`` in a fresh interpreter: a bad spec is one line, exit 2,
    and no port is opened (nothing printed on stdout, no READY)."""
    proc = subprocess.run([sys.executable, "-m", "firmware_sim", "hand", "--profile",
                           str(REPO / "configs" / "ruth.toml"), "--faults", "overload=thumb"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "'thumb'" in lines[0], proc.stderr
    assert proc.stdout == "" and "Traceback" not in proc.stderr
