"""All four hand profiles in one shape: each loads, and each kind of mistake is a
ConfigError naming the file, the key, the value and what is allowed."""

from __future__ import annotations

from pathlib import Path

import pytest

from handctl.errors import ConfigError
from handctl.hands import heidari, ruth, srrs, tum
from handctl.hands.base import HANDS, check_profile_text, hand_module, load_profile

from .conftest import CONFIGS, edited

MODULES = {"ruth": ruth, "srrs": srrs, "heidari": heidari, "tum": tum}


@pytest.mark.parametrize("hand", list(HANDS))
def test_every_shipped_profile_loads_in_the_common_shape(hand) -> None:
    profile = load_profile(hand)  # by name: configs/<hand>.toml, its module by `name`
    assert type(profile) is type(MODULES[hand].load_profile(CONFIGS / f"{hand}.toml"))
    assert hand_module(hand) is MODULES[hand]
    assert profile.name == hand and profile.file.seed
    assert profile.safe_state in ("hold", "torque_off") and profile.loop_rate_hz > 0
    assert profile.model is not None
    joints = profile.joints
    assert joints and all(j.bus in profile.file.bus for j in joints)
    assert profile.endpoints == {n: b.endpoint for n, b in profile.file.bus.items()}


# (hand, old text, new text, key, fragments the message must hold)
MISTAKES = [
    # unknown keys: named, with the keys allowed there
    ("ruth", "home_deg = 0.0", "home_deg = 0.0\nhome_rad = 0.0", "joint.tendon.home_rad",
     ["unknown key 'home_rad'", "allowed: bus, id, model"]),
    ("srrs", "seed = \"002\"", "seed = \"002\"\ncolour = \"red\"", "colour",
     ["unknown key 'colour'", "loop_rate_hz"]),
    ("heidari", "baud = 115200", "baud = 115200\nparity = \"E\"", "bus.maestro.parity",
     ["unknown key 'parity'", "serial_timeout_s"]),
    ("tum", "rate_hz = 100.0   ", "rate_hz = 100.0\nfd = true\n#", "bus.can.fd",
     ["unknown key 'fd'", "bitrate_bps"]),
    # wrong types: the value and what is allowed
    ("ruth", "id = 3", "id = \"three\"", "joint.tendon.id",
     ["Expected `int`, got `str`", "'three'", "an integer"]),
    ("srrs", "safe_state = \"hold\"", "safe_state = \"limp\"", "safe_state",
     ["'limp'", "'hold' | 'torque_off'"]),
    ("heidari", "kind = \"maestro\"", "kind = \"pololu\"", "bus.maestro.kind",
     ["'pololu'"]),
    ("tum", "max_force_n = 30.0", "max_force_n = \"30 N\"", "joint.f1_basic_1.max_force_n",
     ["'30 N'", "a number"]),
    ("heidari", "link_lengths_mm = [42.0, 42.0]", "link_lengths_mm = [42.0, \"x\"]",
     "finger.thumb.link_lengths_mm[1]", ["(value 'x'; allowed: a number)"]),
    ("ruth", "theta2_limits_deg = [-90.0, 180.0]", "theta2_limits_deg = [-90.0]",
     "palm.theta2_limits_deg", ["length 2", "[-90.0]"]),
    # inconsistent values: the value and the rule it breaks
    ("ruth", "lower_deg = 5.0 ", "lower_deg = -1.0 ", "joint.palm_left.lower_deg",
     ["-1..265", "open range (0, 270)"]),
    ("ruth", "closed_deg = 360.0", "closed_deg = 400.0", "tendon.closed_deg",
     ["400", "0..360"]),
    ("ruth", "id = 2", "id = 1", "joint.palm_right.id", ["already joint 'palm_left'"]),
    ("ruth", "model = \"MX-64\"", "model = \"MX-28\"", "joint.palm_left.model",
     ["'MX-28'", "MX-64 (protocol 2)"]),
    ("ruth", "lower_deg = 5.0 ", "lower_deg = -100.0 ", "joint.palm_left.upper_deg",
     ["position mode reaches 0..360"]),
    ("ruth", "endpoint = \"serial:/dev/ttyUSB0\"", "endpoint = \"tcp://127.0.0.1:5020\"",
     "bus.dxl.endpoint", ["tcp endpoint", "serial:"]),
    ("srrs", "closed_deg = 39.0", "closed_deg = 45.0", "grasp.closed_deg",
     ["45", "-40..40"]),
    ("srrs", "max_current_a = 1.0", "max_current_a = 5.0", "joint.finger1.max_current_a",
     ["5.0 A", "XM430-W350 takes (3.21 A)"]),
    ("srrs", "r1_axis_turn = -1", "r1_axis_turn = 1", "design.r1_axis_turn",
     ["allowed: -1"]),
    ("srrs", "theta1_limits_deg = [-40.0, 40.0]", "theta1_limits_deg = [-40.0, 30.0]",
     "design.theta1_limits_deg", ["symmetric"]),
    ("heidari", "channel = 1", "channel = 0", "joint.index.channel",
     ["already joint 'thumb'"]),
    ("heidari", "channel = 1", "channel = 6", "joint.index.channel",
     ["6", "6-channel Maestro (0..5)"]),
    ("heidari", "open_angle_deg = -45.0", "open_angle_deg = -80.0",
     "finger.index.open_angle_deg", ["-80", "calibrated"]),
    ("heidari", "model = \"MG995\"", "model = \"SG90\"", "joint.thumb.model",
     ["'SG90'", "MG995"]),
    ("heidari", "serial_timeout_s = 0.0", "serial_timeout_s = 0.015",
     "bus.maestro.serial_timeout_s", ["0.015", "10 ms steps"]),
    ("tum", "upper_mm = 14.0", "upper_mm = 16.0", "joint.f1_basic_1.upper_mm",
     ["16", "hardware.finger_stroke_m"]),
    ("tum", "node = 12", "node = 1", "joint.f4_middle.node", ["already joint f1_basic_1"]),
    ("tum", "neutral_piston_mm = [1.8, 1.8, 0.0]", "neutral_piston_mm = [1.8, 1.8, 7.0]",
     "joint.f1_middle.upper_mm", ["middle flexed", "15.45 mm"]),
    ("tum", "endpoint = \"tcp://192.168.0.50:502\"", "endpoint = \"socketcan:can1\"",
     "bus.loadcell.endpoint", ["socketcan endpoint", "tcp: | rtu:"]),
]


@pytest.mark.parametrize(("hand", "old", "new", "key", "fragments"), MISTAKES,
                         ids=[f"{m[0]}-{m[3]}" for m in MISTAKES])
def test_each_kind_of_mistake_names_file_key_value_and_rule(tmp_path, hand, old, new, key,
                                                            fragments) -> None:
    path = edited(tmp_path, hand, (old, new))
    with pytest.raises(ConfigError) as info:
        MODULES[hand].load_profile(path)
    err = info.value
    assert err.path == str(path) and err.key == key, str(err)
    for fragment in fragments:
        assert fragment in err.why, str(err)
    assert str(path) in str(err) and key in str(err)


@pytest.mark.parametrize("hand", list(HANDS))
def test_a_missing_and_an_unknown_joint_are_named(tmp_path, hand) -> None:
    module = MODULES[hand]
    first = module.JOINTS[0] if hand != "tum" else "f1_basic_1"
    text = (CONFIGS / f"{hand}.toml").read_text()
    path = tmp_path / f"{hand}.toml"
    path.write_text(text.replace(f"[joint.{first}]", "[joint.wrist]", 1)
                    .replace(f"[joint.{first}.", "[joint.wrist."))
    with pytest.raises(ConfigError) as info:
        module.load_profile(path)
    assert info.value.key == "joint.wrist" and first in info.value.why
    assert "unknown joint 'wrist'" in info.value.why


def test_a_missing_mechanism_table_is_named(tmp_path) -> None:
    text = (CONFIGS / "ruth.toml").read_text()
    path = tmp_path / "ruth.toml"
    path.write_text(text[:text.index("\n[contact]")])
    with pytest.raises(ConfigError, match=r"contact: missing \[contact\] table"):
        ruth.load_profile(path)


def test_the_older_heidari_layout_says_where_its_tables_went(tmp_path) -> None:
    path = tmp_path / "heidari.toml"
    path.write_text('profile = "heidari"\n[maestro]\nport = "/dev/ttyACM0"\n')
    with pytest.raises(ConfigError) as info:
        heidari.load_profile(path)
    assert info.value.key == "profile" and "older profile layout" in info.value.why


def test_check_profile_text_validates_by_the_hand_it_names(tmp_path) -> None:
    text = (CONFIGS / "srrs.toml").read_text()
    assert check_profile_text(tmp_path / "x.toml", text).name == "srrs"
    with pytest.raises(ConfigError, match="not valid TOML"):
        check_profile_text(tmp_path / "x.toml", text + "\n[oops\n")
    with pytest.raises(ConfigError, match="unknown hand 'six'"):
        check_profile_text(tmp_path / "x.toml", 'name = "six"\n')


def test_shipped_profiles_state_the_worlds_values() -> None:
    """The controller's beliefs that the simulator's "real hand" also states (the world's
    file is read here as data, as the simulator reads the profile)."""
    import tomllib

    world = Path(__file__).resolve().parents[3] / "firmware_sim" / "world"
    w_ruth = tomllib.loads((world / "ruth.toml").read_text())
    p = ruth.load_profile(CONFIGS / "ruth.toml").sections
    assert p.joint["palm_left"].zero_deg == w_ruth["servo"]["theta1_shaft_zero_deg"]
    assert p.joint["palm_right"].zero_deg == w_ruth["servo"]["theta2_shaft_zero_deg"]
    assert p.joint["tendon"].zero_deg == w_ruth["servo"]["tendon_shaft_open_deg"]
    assert [p.joint[j].sign for j in ruth.JOINTS] == [
        w_ruth["servo"][k] for k in ("theta1_direction", "theta2_direction",
                                     "tendon_direction")]
    assert p.palm is not None
    assert list(p.palm.theta1_limits_deg) == w_ruth["palm"]["theta1_limits_deg"]
    assert (p.palm.crank_mm, p.palm.distal_link_mm, p.palm.motor_distance_mm) == (
        w_ruth["palm"]["crank_mm"], w_ruth["palm"]["distal_link_mm"],
        w_ruth["palm"]["motor_distance_mm"])
    w_srrs = tomllib.loads((world / "srrs.toml").read_text())
    q = srrs.load_profile(CONFIGS / "srrs.toml").sections
    assert q.design is not None and q.grasp is not None
    assert list(q.design.beta_init_deg) == w_srrs["design"]["beta_init_deg"]
    assert list(q.design.theta1_limits_deg) == w_srrs["design"]["theta1_limits_deg"]
    assert q.grasp.open_deg == w_srrs["design"]["open_theta1_deg"]
    assert all(q.joint[j].zero_deg == w_srrs["drive"]["shaft_home_deg"] for j in srrs.JOINTS)
    w_tum = tomllib.loads((world / "tum.toml").read_text())
    t = tum.load_profile(CONFIGS / "tum.toml").sections
    assert t.finger is not None and t.hand is not None
    assert list(t.finger.neutral_piston_mm) == w_tum["finger"]["neutral_piston_mm"]
    assert list(t.finger.link_lengths_mm) == w_tum["finger"]["link_lengths_mm"]
    assert t.hand.palm_radius_mm == w_tum["hand"]["palm_radius_mm"]
    w_grip = tomllib.loads((world / "tendon_gripper.toml").read_text())
    h = heidari.load_profile(CONFIGS / "heidari.toml").sections
    assert h.finger is not None and h.gripper is not None
    assert h.finger.thumb.open_angle_deg == w_grip["thumb"]["open_shaft_deg"]
    assert h.finger.index.link_lengths_mm == w_grip["index"]["link_lengths_mm"]
    assert h.gripper.pulley_radius_mm == w_grip["pulley_radius_mm"]
