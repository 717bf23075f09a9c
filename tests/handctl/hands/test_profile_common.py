"""The sections every hand profile shares: buses by kind, Dynamixel joints, the checks."""

from __future__ import annotations

import tomllib

import msgspec
import pytest

from handctl.errors import ConfigError
from handctl.hands.profile import (
    CommonProfile,
    DynamixelBusSection,
    check_common,
    decode_profile,
    feedback_age_s,
)
from handctl.hands.profile_joints import DynamixelJointSection, check_dynamixel_joints

GOOD = """
name = "ruth"
loop_rate_hz = 200.0
safe_state = "hold"

[bus.dxl]
kind = "dynamixel"
endpoint = "serial:/dev/ttyUSB0"
baud = 1000000

[bus.cell]
kind = "modbus"
endpoint = "tcp://127.0.0.1:5020"

[joint.palm_left]
bus = "dxl"
id = 1
model = "MX-64"
lower_deg = 10.0
upper_deg = 170.0

[joint.tendon]
bus = "dxl"
id = 3
model = "MX-64"
mode = "current_position"
lower_deg = 0.0
upper_deg = 300.0
max_current_a = 1.2
"""


class Profile(CommonProfile, forbid_unknown_fields=True):
    joint: dict[str, DynamixelJointSection] = msgspec.field(default_factory=dict)


def _load(text: str) -> Profile:
    profile = decode_profile("p.toml", tomllib.loads(text), Profile)
    check_common("p.toml", profile, "ruth")
    check_dynamixel_joints("p.toml", profile, profile.joint)
    return profile


def test_good_profile_loads_with_buses_by_kind() -> None:
    p = _load(GOOD)
    assert isinstance(p.bus["dxl"], DynamixelBusSection)
    assert p.bus["dxl"].baud == 1_000_000
    assert p.joint["tendon"].mode == "current_position"
    assert feedback_age_s(p) == pytest.approx(0.015)


@pytest.mark.parametrize(("change", "key", "fragment"), [
    (('kind = "dynamixel"', 'kind = "rs485"'), "bus.dxl", "rs485"),
    (("loop_rate_hz = 200.0", "loop_rate_hz = 0.0"), "loop_rate_hz", "outside 1..2000"),
    (('safe_state = "hold"', 'safe_state = "limp"'), "safe_state", "limp"),
    (('endpoint = "serial:/dev/ttyUSB0"', 'endpoint = "usb0"'), "bus.dxl.endpoint",
     "no scheme"),
    (("id = 3", "id = 1"), "joint.tendon.id", "already joint 'palm_left'"),
    (("upper_deg = 170.0", "upper_deg = inf"), "joint.palm_left.lower_deg", "finite"),
    (("max_current_a = 1.2", "max_current_a = -1.0"), "joint.tendon.max_current_a", "> 0"),
    (('bus = "dxl"\nid = 1', 'bus = "cell"\nid = 1'), "joint.palm_left.bus",
     "not a dynamixel bus"),
    (("baud = 1000000", "baud = 1000000\nspeed = 3"), "bus.dxl", "speed"),
])
def test_bad_values_name_the_key(change, key, fragment) -> None:
    with pytest.raises(ConfigError) as info:
        _load(GOOD.replace(*change, 1))
    assert info.value.key.startswith(key)
    assert fragment in str(info.value)
