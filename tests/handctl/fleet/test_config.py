"""The shipped zenoh configs and the rules every config used by handctl must follow."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from handctl.errors import ConfigError
from handctl.fleet import config

ZENOH = Path(__file__).resolve().parents[3] / "configs" / "zenoh"
SHIPPED = sorted(ZENOH.glob("*.json5"))


def test_every_shipped_config_loads_and_keeps_multicast_and_gossip_off() -> None:
    assert {p.name for p in SHIPPED} >= {"hand.json5", "planner.json5"}
    for path in SHIPPED:
        c = config.load(path)
        assert json.loads(c.get_json("scouting/multicast/enabled")) is False, path
        assert json.loads(c.get_json("scouting/gossip/enabled")) is False, path


def test_the_hand_and_planner_configs_stay_on_loopback() -> None:
    hand = config.load(ZENOH / "hand.json5")
    assert config.endpoints(hand) == ["tcp/127.0.0.1:7447"]
    assert config.endpoints(hand, "connect") == []
    planner = config.load(ZENOH / "planner.json5")
    assert config.endpoints(planner) == []  # listens nowhere
    assert all(e.startswith("tcp/127.0.0.1:") for e in config.endpoints(planner, "connect"))


def test_the_lab_example_is_tls_with_access_control_denying_by_default() -> None:
    lab = config.load(ZENOH / "lab-tls.example.json5")
    assert all(e.startswith("tls/") for e in config.endpoints(lab))
    acl = json.loads(lab.get_json("access_control"))
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    assert json.loads(lab.get_json("transport/link/tls/enable_mtls")) is True


def test_overrides_replace_the_endpoints(tmp_path: Path) -> None:
    c = config.load(ZENOH / "hand.json5", listen=["tcp/127.0.0.1:17001"],
                    connect=["tcp/127.0.0.1:17002"])
    assert config.endpoints(c) == ["tcp/127.0.0.1:17001"]
    assert config.endpoints(c, "connect") == ["tcp/127.0.0.1:17002"]


@pytest.mark.parametrize(("text", "key"), [
    ('{listen: {endpoints: []}}', "scouting.multicast.enabled"),  # zenoh's default: on
    ('{listen: {endpoints: []}, scouting: {multicast: {enabled: true}}}',
     "scouting.multicast.enabled"),
    ('{scouting: {multicast: {enabled: false}}}', "listen.endpoints"),  # every interface
])
def test_a_config_that_would_announce_or_expose_a_hand_is_refused(
        tmp_path: Path, text: str, key: str) -> None:
    path = tmp_path / "c.json5"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        config.load(path)
    assert err.value.key == key and str(path) in str(err.value)


def test_a_missing_or_malformed_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        config.load(tmp_path / "nope.json5")
    bad = tmp_path / "bad.json5"
    bad.write_text("{mode: 'peer', scouting: {multicast: {enabled: false}}, bogus: 1}")
    with pytest.raises(ConfigError, match="not a valid zenoh config"):
        config.load(bad)
