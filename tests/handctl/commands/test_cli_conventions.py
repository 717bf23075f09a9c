"""Issue 9 item 13: the conventions every command shares (docs/cli.md).

``handctl --version``; one exit-status scheme, stated in ``--help``; ``--json`` on every
command that reports data; progress bars on stderr only when it is a terminal (a real
pty here, not a flag).
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import os
import pty
import struct
import subprocess
import sys
import termios
from importlib.metadata import version
from pathlib import Path

import pytest
from cli_cases import option_parsers

from handctl.cli import COMMANDS, main

REPO = Path(__file__).resolve().parents[3]


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(argv)
    return status, out.getvalue(), err.getvalue()


def test_version_is_the_installed_distribution_s() -> None:
    status, out, err = _run(["--version"])
    assert status == 0 and err == ""
    assert out.strip() == f"handctl {version('handctl')}"
    proc = subprocess.run([str(Path(sys.executable).with_name("handctl")), "--version"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout == out


def test_help_lists_every_command_and_states_the_exit_statuses() -> None:
    status, out, _ = _run(["--help"])
    assert status == 0
    for name in COMMANDS:
        assert f"  {name} " in out
    assert "0 success, 1 device or runtime failure, 2 usage error" in out


@pytest.mark.parametrize("command", ["dxl scan", "dxl read", "dxl monitor", "servo get",
                                     "servo errors", "calibrate oil", "supervisor methods",
                                     "analyze grasp-forces", "analyze grasp-range",
                                     "analyze ruth-map", "analyze srrs-workspace",
                                     "analyze grasp-tester"])
def test_commands_that_report_data_take_json(command: str) -> None:
    options = {o for a in option_parsers()[command]._actions for o in a.option_strings}
    assert "--json" in options


def test_supervisor_methods_json_is_one_document() -> None:
    status, out, err = _run(["supervisor", "methods", "--profile", "ruth", "--json"])
    assert status == 0 and err == ""
    table = json.loads(out)
    assert isinstance(table, dict) and table


_BAR = ("from handctl.cli_support import progress; "
        "assert list(progress(range(5), total=5, desc='work')) == list(range(5))")


def _stderr_of_a_bar(stderr: int) -> None:
    """Run a five-step progress bar in a fresh interpreter with ``stderr`` as its stderr."""
    proc = subprocess.run([sys.executable, "-c", _BAR], stderr=stderr, timeout=60)
    assert proc.returncode == 0


def test_progress_is_silent_off_a_terminal(tmp_path: Path) -> None:
    with open(tmp_path / "err", "wb") as err:
        _stderr_of_a_bar(err.fileno())
    assert (tmp_path / "err").read_bytes() == b""


def test_progress_draws_on_a_terminal() -> None:
    master, slave = pty.openpty()
    # a new pty is 0 columns wide (tqdm then draws nothing); a terminal window is not
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    try:
        _stderr_of_a_bar(slave)
        os.set_blocking(master, False)
        drawn = b""
        with contextlib.suppress(BlockingIOError):
            while chunk := os.read(master, 4096):
                drawn += chunk
    finally:
        os.close(master)
        os.close(slave)
    assert b"work" in drawn and b"0/5" in drawn
