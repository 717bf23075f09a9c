"""A hand profile's [supervisor] and [supervisor.faults] tables set the supervisor's
parameters; a bad key or value is refused naming the file and the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from handctl.errors import ConfigError
from handctl.hands.base import Hand, load_profile
from handctl.supervisor import build
from handctl.supervisor.offline import JOINT_TABLES, OfflineGroup
from handctl.supervisor.params import FaultParams
from handctl.supervisor.ruth_chart import RuthParams

CONFIGS = Path(__file__).resolve().parents[3] / "configs"


def _hand(tmp_path: Path, name: str, extra: str) -> Hand:
    path = tmp_path / f"{name}.toml"
    path.write_text((CONFIGS / f"{name}.toml").read_text() + "\n" + extra)
    profile = load_profile(path)
    bus, joints = JOINT_TABLES[name]
    hand = Hand({bus: OfflineGroup(bus, joints)}, loop_rate_hz=profile.loop_rate_hz,
                safe_state=profile.safe_state, model=profile.model, profile=profile)
    hand.name = name
    return hand


def test_the_tables_set_the_sequence_and_fault_parameters(tmp_path: Path) -> None:
    hand = _hand(tmp_path, "ruth", "[supervisor]\nsqueeze_rad = 0.3\ncontact_dwell_s = 0.2\n"
                                   "[supervisor.faults]\nstale_warn_s = 0.04\nmax_recoveries = 1\n")
    sup = build(hand)
    assert sup.params.squeeze_rad == 0.3 and sup.params.contact_dwell_s == 0.2
    assert sup.faults.stale_warn_s == 0.04 and sup.faults.max_recoveries == 1
    # everything not named keeps its default
    assert sup.params.grasp_current_a == RuthParams().grasp_current_a
    assert sup.faults.stale_hold_s == FaultParams().stale_hold_s
    # and status shows what is in force
    assert sup.status()["params"]["squeeze_rad"] == 0.3


def test_a_profile_without_the_tables_gives_the_defaults(tmp_path: Path) -> None:
    sup = build(_hand(tmp_path, "srrs", ""))
    assert sup.faults == FaultParams()


@pytest.mark.parametrize(("extra", "key", "why"), [
    ("[supervisor]\nsqueez_rad = 0.3\n", "squeez_rad", "unknown parameter"),
    ("[supervisor]\nsqueeze_rad = -1.0\n", "squeeze_rad", "finite number >= 0"),
    ("[supervisor.faults]\nstale_warn_s = \"soon\"\n", "stale_warn_s", "finite number"),
    ("[supervisor]\nfaults = 3\n", "supervisor.faults", "expected a table"),
])
def test_bad_keys_and_values_are_refused_by_name(tmp_path: Path, extra: str, key: str,
                                                 why: str) -> None:
    hand = _hand(tmp_path, "ruth", extra)
    with pytest.raises(ConfigError) as err:
        build(hand)
    text = str(err.value)
    assert key in text and why in text and "ruth.toml" in text, text
