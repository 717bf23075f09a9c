"""The fleet's key expressions: one chunk per hand name, never a wildcard."""

from __future__ import annotations

import pytest

from handctl.fleet import keys


@pytest.mark.parametrize("name", ["ruth", "ruth1", "lab-3_left", "A" * 64])
def test_valid_names_make_the_documented_keys(name: str) -> None:
    assert keys.state(name) == f"hands/{name}/state"
    assert keys.events(name) == f"hands/{name}/events"
    assert keys.alive(name) == f"hands/{name}/alive"
    assert keys.rpc(name, "grasp") == f"hands/{name}/rpc/grasp"
    assert keys.hand_of(keys.state(name)) == name
    assert keys.method_of(keys.rpc(name, "move_to")) == "move_to"
    assert keys.parse_target(f"hands/{name}") == name == keys.parse_target(name)


@pytest.mark.parametrize("name", ["", "*", "**", "a/b", "ruth*", "$*", "a#b", "a?b",
                                  "-lead", "A" * 65, "sp ace"])
def test_names_that_would_widen_a_key_are_refused(name: str) -> None:
    with pytest.raises(ValueError, match="one zenoh key chunk"):
        keys.check_name(name)


@pytest.mark.parametrize("key", ["hands/ruth", "hands/ruth/rpc", "hands/ruth/rpc/",
                                 "robots/ruth/rpc/grasp", "hands/ruth/state/x"])
def test_method_of_refuses_what_is_not_an_rpc_key(key: str) -> None:
    with pytest.raises(ValueError):
        keys.method_of(key)


def test_a_target_must_be_one_hand() -> None:
    with pytest.raises(ValueError, match="hands/<name>"):
        keys.parse_target("hands/ruth/state")
    with pytest.raises(ValueError):
        keys.parse_target("hands/*")
