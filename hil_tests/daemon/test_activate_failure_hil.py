"""``handctl daemon --activate`` on a hand that refuses activation exits 1 with one line.

A servo that starts shut down by a latched hardware error in its Shutdown mask (the
simulated RUTH hand with ``--faults overheat=tendon``; an Overload is outside the
hands' mask and leaves torque on) refuses torque until a reboot; the daemon must say so
in one line naming the servo and exit 1 (it used to end in a traceback of the API's
own error type). The hand is started as a child process through
``handctl.demo.session``, the way the demo starts it.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from handctl.demo.session import SimulatedHandProcess


@pytest.mark.backdoor("dynamixel")
def test_activation_refused_by_an_overloaded_servo_is_one_line_exit_1(tmp_path: Path) -> None:
    with SimulatedHandProcess.start("ruth", faults="overheat=tendon") as sim:
        proc = subprocess.run(
            [sys.executable, "-m", "handctl.cli", "daemon", "--profile", str(sim.profile),
             "--endpoints", sim.endpoints.json(), "--socket", str(tmp_path / "d.sock"),
             "--no-record", "--activate", "--log-format", "json"],
            capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("handctl daemon: --activate: activate failed")
    assert "servo 3" in last and "overheating" in last
    assert not proc.stdout.startswith("READY")
    assert not (tmp_path / "d.sock").exists()
