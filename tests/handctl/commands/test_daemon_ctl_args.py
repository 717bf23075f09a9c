"""`handctl daemon` and `handctl ctl`: bad input is one line naming it, exit 2; no
daemon is exit 1; the default socket follows the documented rule."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from handctl.commands.ctl import parse_params
from handctl.daemon.client import default_socket

CONFIGS = Path(__file__).resolve().parents[3] / "configs"


def run(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    import os

    return subprocess.run([sys.executable, "-m", "handctl.cli", *args], capture_output=True,
                          text=True, timeout=60, env={**os.environ, **(env or {})})


@pytest.mark.parametrize(("args", "needle"), [
    (["daemon"], "--profile"),
    (["daemon", "--profile", "/nonexistent.toml"], "no such file"),
    (["daemon", "--profile", str(CONFIGS / "tum.toml"), "--endpoints", "{bad"], "--endpoints"),
    (["daemon", "--profile", str(CONFIGS / "tum.toml"), "--endpoints", "[1]"], "--endpoints"),
    (["daemon", "--profile", str(CONFIGS / "tum.toml"), "--rate", "0"], "--rate"),
    (["daemon", "--profile", str(CONFIGS / "tum.toml"), "--live", "70000"], "--live"),
    (["daemon", "--profile", str(CONFIGS / "tum.toml"), "--flush", "2"], "--flush"),
    (["ctl"], "method"),
    (["ctl", "move_to", "{not json"], "PARAMS"),
    (["ctl", "move_to", "[1, 2]"], "KEY=VALUE"),
    (["ctl", "status", "--timeout", "-1"], "--timeout"),
    (["ctl", "subscribe", "--count", "0"], "--count"),
])
def test_usage_errors_are_one_line_exit_2(args: list[str], needle: str) -> None:
    out = run(*args)
    assert out.returncode == 2, out
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], out.stderr
    assert "Traceback" not in out.stderr


def test_ctl_without_a_daemon_exits_1(tmp_path: Path) -> None:
    out = run("ctl", "status", "--socket", str(tmp_path / "none.sock"))
    assert out.returncode == 1
    assert out.stderr.startswith("handctl ctl: cannot connect to the daemon at")


@pytest.mark.parametrize(("spec", "needle"), [
    ("nocolon", "expected MODULE:CALLABLE"),
    ("os:no_such_function", "cannot load 'os:no_such_function'"),
    ("os:sep", "is not callable"),
])
def test_a_bad_supervisor_is_one_line_exit_2(tmp_path: Path, spec: str, needle: str) -> None:
    out = run("daemon", "--profile", str(CONFIGS / "tum.toml"), "--no-record",
              "--socket", str(tmp_path / "s.sock"), "--supervisor", spec)
    assert out.returncode == 2, out
    assert len(out.stderr.strip().splitlines()) == 1 and needle in out.stderr
    assert not (tmp_path / "s.sock").exists()


def test_params_forms() -> None:
    assert parse_params([]) == {}
    assert parse_params(['{"pose": {"j1": 2}}']) == {"pose": {"j1": 2}}
    assert parse_params(["pose={\"j1\": 2}", "reason=bench", "n=3"]) == {
        "pose": {"j1": 2}, "reason": "bench", "n": 3}


def test_default_socket_rule(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("HANDCTL_SOCKET", "RUNTIME_DIRECTORY", "XDG_RUNTIME_DIR"):
        monkeypatch.delenv(var, raising=False)
    assert default_socket().parent.name.startswith("handctl-")
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    assert default_socket() == tmp_path / "handctl" / "handctl.sock"
    monkeypatch.setenv("RUNTIME_DIRECTORY", f"{tmp_path}/run:{tmp_path}/other")
    assert default_socket() == tmp_path / "run" / "handctl.sock"
    monkeypatch.setenv("HANDCTL_SOCKET", str(tmp_path / "x.sock"))
    assert default_socket(client=True) == tmp_path / "x.sock"
