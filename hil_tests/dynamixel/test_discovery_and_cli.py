"""Discovery over baud rates, idle waiting, and the command-line tools end to end."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Callable

import pytest

from handctl.drivers.dynamixel import DynamixelTimeout
from handctl.drivers.dynamixel.discovery import discover

from .conftest import DxlRig, sim_only


def test_discover_finds_servos_only_at_their_baud_rate(
        make_dxl: Callable[..., DxlRig], hil_target: object) -> None:
    sim_only(hil_target)
    target = make_dxl(baud=57600)
    port = target.driver.port.port_name
    target.driver.close()  # discovery opens the port itself, once per baud rate
    tried: list[tuple[int, int]] = []
    found = discover(port, bauds=[9600, 57600, 115200, 1_000_000],
                     protocols=(2,), host_latency_s=0.01, max_id=8,
                     progress=lambda b, p: tried.append((b, p)))
    assert tried == [(9600, 2), (57600, 2), (115200, 2), (1_000_000, 2)]
    assert {(f.servo.id, f.baud) for f in found} == {(i, 57600) for i in target.ids}


def test_waiting_for_a_reply_does_not_burn_cpu(dxl: DxlRig) -> None:
    bus = dxl.driver
    bus.host_latency_s = 0.3
    bus.retries = 0
    cpu0, wall0 = time.process_time(), time.monotonic()
    with pytest.raises(DynamixelTimeout):
        bus.ping(200)
    cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
    assert wall >= 0.3
    assert cpu < 0.2 * wall, f"{cpu * 1e3:.1f} ms CPU during {wall * 1e3:.0f} ms wait"


def _handctl(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "handctl.cli", *args], capture_output=True,
                          text=True, timeout=60)


def test_cli_scan_read_write(make_dxl: Callable[..., DxlRig], hil_target: object) -> None:
    sim_only(hil_target)
    target = make_dxl()
    port = target.driver.port.port_name
    target.driver.close()  # the CLI opens the port itself (exclusive lock)
    common = ["--port", port, "--baud", "1000000", "--host-latency-ms", "10"]
    scan_args = [*common, "--max-id", "10"]
    scan = _handctl("dxl", "scan", *scan_args)
    assert scan.returncode == 0, scan.stderr
    assert [line.split()[1] for line in scan.stdout.splitlines()] == ["1", "2", "3"]
    write = _handctl("dxl", "write", *common, "2", "Goal Position", "1.5")
    assert write.returncode == 0, write.stderr
    read = _handctl("dxl", "read", *common, "2", "Goal Position", "--raw")
    assert read.returncode == 0, read.stderr
    assert abs(int(read.stdout) - round(1.5 / (2 * 3.141592653589793) * 4096)) <= 1


def test_cli_reports_silence_clearly(make_dxl: Callable[..., DxlRig],
                                     hil_target: object) -> None:
    sim_only(hil_target)
    target = make_dxl(baud=57600)
    port = target.driver.port.port_name
    target.driver.close()
    result = _handctl("dxl", "ping", "--port", port, "--baud", "1000000",
                      "--host-latency-ms", "5", "--retries", "0", "1")
    assert result.returncode == 1  # a device failure (README exit statuses: 1)
    assert "servo 1: no reply to PING 1" in result.stderr
    assert "Traceback" not in result.stderr


def test_demo_runs_end_to_end() -> None:
    # the walk-through is `handctl dxl demo`; `handctl demo` is the whole-hand demo
    result = _handctl("dxl", "demo", "--cycles", "50")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "demo completed" in result.stdout
    assert "servo 7: no reply to PING 7" in result.stdout


def test_cli_json_for_scan_read_and_monitor(make_dxl: Callable[..., DxlRig],
                                            hil_target: object) -> None:
    sim_only(hil_target)
    target = make_dxl()
    port = target.driver.port.port_name
    target.driver.close()
    common = ["--port", port, "--baud", "1000000", "--host-latency-ms", "10"]
    scan = _handctl("dxl", "scan", *common, "--max-id", "10", "--json")
    assert scan.returncode == 0, scan.stderr
    found = json.loads(scan.stdout)
    assert [s["id"] for s in found["servos"]] == [1, 2, 3]
    assert {s["model"] for s in found["servos"]} == {"XM430-W350"}
    read = _handctl("dxl", "read", *common, "2", "Model Number", "--json")
    assert read.returncode == 0, read.stderr
    assert json.loads(read.stdout) == {"id": 2, "item": "Model Number", "raw": 1020,
                                       "value": 1020, "unit": ""}
    monitor = _handctl("dxl", "monitor", *common, "--ids", "1,3", "--count", "2", "--json")
    assert monitor.returncode == 0, monitor.stderr
    lines = [json.loads(line) for line in monitor.stdout.splitlines()]
    assert [line["id"] for line in lines] == [1, 3, 1, 3]
    assert all(isinstance(line["Present Position"], float) for line in lines)


def test_dxl_demo_is_the_walk_through() -> None:
    result = _handctl("dxl", "demo", "--cycles", "20")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "demo completed" in result.stdout
