"""The hand's --faults spec: hand keys by joint or bus name, device keys by bus prefix."""

from __future__ import annotations

import pytest

from firmware_sim.faults import FaultSpecError, Probability
from firmware_sim.hands.faults import parse_hand_faults

KEYS = {"dxl": {"drop": Probability, "seed": int, "mute": list}}
JOINTS = ("palm_left", "palm_right", "tendon")


def test_device_keys_go_to_their_bus_and_hand_keys_name_joints_or_buses() -> None:
    parsed = parse_hand_faults("overload=tendon+palm_left,dxl.drop=0.01,dxl.seed=7,"
                               "unplugged=dxl,mute=dxl", KEYS, JOINTS)
    assert parsed.devices == {"dxl": {"drop": 0.01, "seed": 7}}
    assert parsed.hand == (("overload", "joint", "tendon"), ("overload", "joint", "palm_left"),
                           ("unplugged", "bus", "dxl"), ("mute", "bus", "dxl"))
    assert parse_hand_faults("", KEYS, JOINTS).hand == ()
    assert parse_hand_faults({"dxl.mute": [2]}, KEYS, JOINTS).devices == {"dxl": {"mute": [2]}}


@pytest.mark.parametrize(("spec", "named"), [
    ("overload=thumb", "'thumb': not a joint of this hand; allowed: palm_left"),
    ("unplugged=tendon", "'tendon': not a bus of this hand; allowed: dxl"),
    ("stuck=dxl", "'dxl': not a joint"),
    ("drop=0.1", "unknown fault 'drop'"),
    ("dxl.drop=2", "probability in [0, 1]"),
    ("maestro.mute", "unknown fault 'maestro.mute'"),
])
def test_a_bad_part_is_named(spec: str, named: str) -> None:
    with pytest.raises(FaultSpecError, match=named.replace("[", r"\[").replace("]", r"\]")):
        parse_hand_faults(spec, KEYS, JOINTS)
