"""The example systemd unit: Type=notify with a watchdog, and valid for systemd."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

UNIT = Path(__file__).resolve().parents[3] / "configs" / "systemd" / "handctl-daemon.service"


def directives() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for line in UNIT.read_text().splitlines():
        line = line.strip()
        if line and not line.startswith(("#", "[")) and "=" in line:
            key, _, value = line.partition("=")
            out.setdefault(key, []).append(value)
    return out


def test_notify_watchdog_and_directories() -> None:
    d = directives()
    assert d["Type"] == ["notify"] and d["NotifyAccess"] == ["main"]
    assert d["WatchdogSec"] == ["2s"] and d["Restart"] == ["on-failure"]
    assert d["RuntimeDirectory"] == ["handctl"] and d["RuntimeDirectoryMode"] == ["0700"]
    assert d["KillSignal"] == ["SIGTERM"]
    assert "handctl daemon --profile" in d["ExecStart"][0]


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze here")
def test_systemd_accepts_the_unit(tmp_path: Path) -> None:
    handctl = Path(sys.executable).with_name("handctl")
    text = UNIT.read_text().replace("/opt/handctl/.venv/bin/handctl", str(handctl))
    unit = tmp_path / "handctl-daemon.service"
    unit.write_text(text)
    out = subprocess.run(["systemd-analyze", "verify", "--man=no", str(unit)],
                         capture_output=True, text=True, timeout=60)
    problems = [line for line in out.stderr.splitlines()
                if "handctl-daemon.service" in line]
    assert not problems, out.stderr
