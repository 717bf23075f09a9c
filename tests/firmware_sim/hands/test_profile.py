"""The simulator's reading of the hand profiles: only wiring and set-up, errors by file and key."""

from __future__ import annotations

from pathlib import Path

import pytest

from firmware_sim.hands.profile import ProfileError, read_profile

CONFIGS = Path(__file__).resolve().parents[3] / "configs"


def test_every_profile_reads_into_the_one_shape() -> None:
    ruth = read_profile(CONFIGS / "ruth.toml")
    assert ruth.name == "ruth" and ruth.loop_rate_hz == 200.0 and ruth.safe_state == "hold"
    assert ruth.buses["dxl"].kind == "dynamixel"
    assert ruth.buses["dxl"].settings == {"baud": 1_000_000, "protocol": 2,
                                          "return_delay_us": 0.0}
    assert {j.name: (j.unit, j.model, j.mode) for j in ruth.joints.values()} == {
        "palm_left": (1, "MX-64", "position"), "palm_right": (2, "MX-64", "position"),
        "tendon": (3, "MX-64", "current_position")}
    srrs = read_profile(CONFIGS / "srrs.toml")
    assert [j.unit for j in srrs.joints_on("dxl")] == [1, 2, 3]
    heidari = read_profile(CONFIGS / "heidari.toml")
    maestro = heidari.bus_of_kind("maestro")
    assert {n: j.unit for n, j in heidari.joints.items()} == {"thumb": 0, "index": 1}
    assert maestro.settings["channels"] == 6 and maestro.settings["device_number"] == 12
    tum = read_profile(CONFIGS / "tum.toml")
    assert tum.bus_of_kind("can").settings["rate_hz"] == 100.0
    assert tum.bus_of_kind("modbus").name in tum.buses
    assert sorted(j.unit for j in tum.joints_on(tum.bus_of_kind("can").name)) == list(
        range(1, 13))


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "hand.toml"
    path.write_text(text)
    return path


BASE = """
name = "ruth"
[bus.dxl]
kind = "dynamixel"
endpoint = "serial:/dev/ttyUSB0"
[joint.palm_left]
bus = "dxl"
id = 1
model = "MX-64"
"""


@pytest.mark.parametrize(("change", "key", "why"), [
    (("kind = \"dynamixel\"", "kind = \"rs485\""), "bus.dxl.kind", "allowed: dynamixel"),
    (("bus = \"dxl\"", "bus = \"can\""), "joint.palm_left.bus", "allowed: dxl"),
    (("id = 1", "id = -1"), "joint.palm_left.id", "integer in [0, 252]"),
    (("id = 1", "id = \"one\""), "joint.palm_left.id", "integer"),
    (("name = \"ruth\"\n", "loop_rate_hz = 0\nname = \"ruth\"\n"), "loop_rate_hz",
     "number in [1, 2000]"),
    (("model = \"MX-64\"\n", "model = \"MX-64\"\nmode = \"torque\"\n"), "joint.palm_left.mode",
     "allowed: position"),
])
def test_a_bad_value_names_the_file_the_key_and_what_is_allowed(tmp_path: Path, change,
                                                                key: str, why: str) -> None:
    path = _write(tmp_path, BASE.replace(*change))
    with pytest.raises(ProfileError) as info:
        read_profile(path)
    assert info.value.key == key and why in info.value.why
    assert str(path) in str(info.value)


def test_unreadable_and_broken_files_and_shared_units_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ProfileError, match="cannot read"):
        read_profile(tmp_path / "missing.toml")
    with pytest.raises(ProfileError, match="not valid TOML"):
        read_profile(_write(tmp_path, "name = "))
    twice = BASE + '[joint.palm_right]\nbus = "dxl"\nid = 1\nmodel = "MX-64"\n'
    with pytest.raises(ProfileError, match="share a unit"):
        read_profile(_write(tmp_path, twice))
    with pytest.raises(ProfileError, match=r"joint\.tendon: missing"):
        read_profile(_write(tmp_path, BASE)).joint("tendon")
