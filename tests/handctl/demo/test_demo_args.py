"""``handctl demo`` usage errors: one line on stderr naming the bad argument, exit 2,
nothing started."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def _demo(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "handctl.cli", "demo", *args],
                          capture_output=True, text=True, timeout=60)


def test_an_unknown_profile_is_one_line_and_exit_2() -> None:
    proc = _demo("--profile", "gripper9")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "--profile" in lines[0] and "gripper9" in lines[0] and "ruth" in lines[0]
    assert "Traceback" not in proc.stderr and proc.stdout == ""


def test_an_output_directory_that_cannot_be_made_is_exit_2(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    proc = _demo("--out", str(blocker / "sub"))
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "--out" in proc.stderr


def test_the_dynamixel_walk_through_is_dxl_demo() -> None:
    proc = subprocess.run([sys.executable, "-m", "handctl.cli", "dxl", "demo", "--help"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "--cycles" in proc.stdout
