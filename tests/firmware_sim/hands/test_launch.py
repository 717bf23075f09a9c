"""``python -m firmware_sim hand``: READY names every bus of the profile; bad specs are one line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from protocols.endpoint import Endpoint

CONFIGS = Path(__file__).resolve().parents[3] / "configs"


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "firmware_sim", "hand", *args],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize(("hand", "buses"), [
    ("ruth", {"dxl": "serial"}), ("srrs", {"dxl": "serial"}),
    ("heidari", {"maestro": "serial"}), ("tum", {"can": "slcan", "loadcell": "tcp"}),
])
def test_ready_names_each_bus_of_the_profile_in_the_endpoint_syntax(hand: str,
                                                                   buses: dict[str, str]) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "firmware_sim", "hand", "--profile",
                             str(CONFIGS / f"{hand}.toml")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("READY "), proc.stderr.read() if proc.stderr else line
        endpoints = json.loads(line[len("READY "):])
        assert set(endpoints) == {*buses, "backdoor"}
        for name, scheme in buses.items():
            assert Endpoint.parse(endpoints[name]).scheme == scheme
        assert Endpoint.parse(endpoints["backdoor"]).scheme == "unix"
    finally:
        proc.terminate()
        assert proc.wait(timeout=10) == 0


@pytest.mark.parametrize(("args", "named"), [
    (["--object", "blob:r=3mm"], "unknown shape 'blob'"),
    (["--object", "sphere:r=-3mm"], "'r=-3mm': length must be a positive"),
    (["--object", "box:40x40mm"], "a box needs three edges"),
    (["--faults", "overload=thumb"], "fault overload='thumb': not a joint of this hand"),
    (["--faults", "dxl.melt=1"], "unknown fault 'dxl.melt'"),
    (["--realism", "backlash,wobble"], "unknown realism setting 'wobble' for the ruth world"),
])
def test_a_bad_spec_is_one_line_naming_the_bad_part(args: list[str], named: str) -> None:
    result = _run("--profile", str(CONFIGS / "ruth.toml"), *args)
    assert result.returncode == 2 and not result.stdout
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], result.stderr
    assert "Traceback" not in result.stderr


def test_hand_specific_refusals_and_a_bad_profile(tmp_path: Path) -> None:
    result = _run("--profile", str(CONFIGS / "heidari.toml"), "--object", "box:40x40x40mm")
    assert result.returncode == 2 and "planar" in result.stderr
    result = _run("--profile", str(CONFIGS / "tum.toml"), "--realism", "backlash")
    assert result.returncode == 2 and "for the tum world; allowed: none" in result.stderr
    bad = tmp_path / "hand.toml"
    bad.write_text('name = "robot"\n[bus.x]\nkind = "can"\nendpoint = "virtual:x"\n')
    result = _run("--profile", str(bad))
    assert result.returncode == 2 and "name: 'robot'; simulated hands: ruth" in result.stderr
    result = _run()
    assert result.returncode == 2 and "--profile" in result.stderr
