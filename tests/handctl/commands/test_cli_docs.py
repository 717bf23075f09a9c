"""docs/cli.md names every command and subcommand there is (its table cannot fall behind
the parsers) and states the exit statuses the CLI uses."""

from __future__ import annotations

from pathlib import Path

from cli_cases import COMMANDS

from firmware_sim.__main__ import SIMULATORS
from handctl.cli import COMMANDS as TOP

DOC = (Path(__file__).resolve().parents[3] / "docs" / "cli.md").read_text(encoding="utf-8")


def test_every_command_is_in_the_table() -> None:
    missing = [f"handctl {c}" for c in [*TOP, *COMMANDS]
               if not c.startswith("sim ") and f"`handctl {c}" not in DOC]
    missing += [f"python -m firmware_sim {s}" for s in SIMULATORS if f"`{s}" not in DOC]
    assert not missing, f"docs/cli.md does not list: {missing}"


def test_the_exit_statuses_are_documented() -> None:
    for row in ("| 0 | done |", "| 1 | a device or runtime failure", "| 2 | a usage error"):
        assert row in DOC
