"""The TUM hand profile (handctl.hands.tum_profile): validation of configs/tum.toml."""

from __future__ import annotations

from pathlib import Path

import pytest

from handctl.errors import ConfigError
from handctl.hands.tum import load_profile
from handctl.hands.tum_model import DRIVES

PROFILE = Path(__file__).resolve().parents[3] / "configs" / "tum.toml"


def _edited(tmp_path: Path, old: str, new: str, count: int = 1) -> Path:
    text = PROFILE.read_text()
    assert old in text
    path = tmp_path / "tum.toml"
    path.write_text(text.replace(old, new, count))
    return path


def test_shipped_profile_is_valid():
    prof = load_profile(PROFILE)
    assert len(prof.drive) == 12 and prof.drive_order == DRIVES
    assert sorted(e.node for e in prof.drive.values()) == list(range(1, 13))
    assert {e.finger for e in prof.drive.values()} == {"f1", "f2", "f3", "f4"}
    assert prof.drive_for_node(5) == "f2_basic_2"
    assert prof.limits.to_limits().max_force_n == 30.0
    assert prof.limits_for("f3_middle").stroke_m == pytest.approx((0.0, 0.014))
    assert prof.can_bus == "can" and prof.loadcell_bus == "loadcell"
    assert prof.loadcell.unit == 1 and prof.can.bitrate_bps == 1_000_000
    (bus, joints), = prof.tables.items()
    assert bus == "can" and [j.name for j in joints] == list(DRIVES)
    assert all(j.unit == "m" and j.effort_unit == "N" and j.bus == "can" for j in joints)


def test_the_drives_limits_may_differ_and_then_are_asked_for_one_by_one(tmp_path):
    path = _edited(tmp_path, "upper_mm = 14.0", "upper_mm = 12.5")  # f1_basic_1's
    prof = load_profile(path)
    assert prof.limits_for("f1_basic_1").stroke_m[1] == pytest.approx(0.0125)
    assert prof.limits_for("f1_basic_2").stroke_m[1] == pytest.approx(0.014)
    assert prof.tables["can"][0].upper == pytest.approx(0.0125)
    with pytest.raises(ConfigError, match="limits differ"):
        _ = prof.limits


def test_invalid_profile_names_key(tmp_path):
    path = _edited(tmp_path, "node = 5\n", "node = 4\n")
    with pytest.raises(ConfigError, match=r"joint\.f2_basic_2\.node.*already joint f2_basic_1"):
        load_profile(path)
    path = _edited(tmp_path, "k3 = ", "k3x = ")
    with pytest.raises(ConfigError, match="k3x"):
        load_profile(path)


def test_make_drives_builds_all_twelve_on_one_bus():
    from handctl.drivers.hydraulic import DriveNetwork
    from handctl.transports.can_bus import CanBus
    prof = load_profile(PROFILE)
    with DriveNetwork(CanBus("virtual:profile-make-drives")) as net:
        drives = prof.make_drives(net)
        assert list(drives) == list(DRIVES)
        d = drives["f3_middle"]
        assert d.node == 9 and d.hose_bar_s_per_m == prof.hose_loss_for("f3_middle")
        assert d.settings.sample_period_s == pytest.approx(1 / prof.can.rate_hz)
        assert d.settings.max_feedback_age_s == prof.max_feedback_age_s == 0.05


@pytest.mark.parametrize("old,new,key", [
    ("max_pressure_bar = 35.0", "max_pressure_bar = inf", "joint.f1_basic_1.max_pressure_bar"),
    ("max_pressure_bar = 35.0", "max_pressure_bar = 45.0", "joint.f1_basic_1.max_pressure_bar"),
    ("max_force_n = 30.0", "max_force_n = nan", "joint.f1_basic_1.max_force_n"),
    ("max_force_n = 30.0", "max_force_n = -1.0", "joint.f1_basic_1.max_force_n"),
    ("upper_mm = 14.0", "upper_mm = 20.0", "joint.f1_basic_1.upper_mm"),
    ("lower_mm = 0.0", "lower_mm = -inf", "joint.f1_basic_1.lower_mm"),
    ("max_velocity_mm_s = 40.0", "max_velocity_mm_s = 1000.0",
     "joint.f1_basic_1.max_velocity_mm_s"),
    ("pressure_cutoff_bar = 40.0", "pressure_cutoff_bar = 0.0", "hardware.pressure_cutoff_bar"),
])
def test_every_limit_is_finite_and_inside_the_physical_range(tmp_path, old, new, key):
    with pytest.raises(ConfigError) as info:
        load_profile(_edited(tmp_path, old, new))
    assert info.value.key == key
    assert new.split(" = ")[1] in str(info.value) or "must be" in str(info.value)


@pytest.mark.parametrize("old,new,key,why", [
    ("k3 = 1.5625", 'k3 = "fast"', "joint.f1_basic_1.coefficients.k3", "must be a number"),
    ("f_r0_n = 1.0", "f_r0_n = -1.0", "joint.f1_basic_1.coefficients.f_r0_n", ">= 0 N"),
    ("k3 = 1.5625", "k3x = 1.5625", "joint.f1_basic_1.coefficients.k3x", "unknown key"),
    ("bar_s_per_m = 224.0", 'bar_s_per_m = "x"', "joint.f1_basic_1.hose_loss.bar_s_per_m",
     "Expected `float`, got `str` (value 'x'; allowed: a number)"),
    ('source = "nominal"', 'source = "guessed"', "joint.f1_basic_1.calibration.source",
     "'calibrated' | 'nominal'"),
    ('cylinder = "basic_1"', 'cylinder = "thumb"', "joint.f1_basic_1.cylinder",
     "'basic_1' | 'basic_2' | 'middle'"),
    ('finger = "f1"', 'finger = "f2"', "joint.f1_basic_1.finger", "make f2_basic_1"),
    ('model = "tum-drive"', 'model = "festo"', "joint.f1_basic_1.model", "known drives"),
])
def test_errors_in_a_drive_table_name_the_drive(tmp_path, old, new, key, why):
    """Issue 9 item 12: msgspec alone said ``coefficients[...]``."""
    with pytest.raises(ConfigError) as info:
        load_profile(_edited(tmp_path, old, new))
    assert info.value.key == key and why in info.value.why
    assert "[...]" not in str(info.value)


def test_the_older_layout_is_refused_with_where_its_tables_went(tmp_path):
    path = tmp_path / "tum.toml"
    path.write_text('name = "tum"\n[can]\nchannel = "socketcan:can0"\n')
    with pytest.raises(ConfigError) as info:
        load_profile(path)
    assert info.value.key == "can" and "[bus.can]" in info.value.why


def test_a_missing_drive_and_an_unknown_one_are_named(tmp_path):
    text = PROFILE.read_text()
    start = text.index("[joint.f4_middle]")
    with pytest.raises(ConfigError) as info:
        path = tmp_path / "tum.toml"
        path.write_text(text[:start])
        load_profile(path)
    assert info.value.key == "joint.f4_middle" and "missing" in info.value.why
    with pytest.raises(ConfigError) as info:
        load_profile(_edited(tmp_path, "joint.f4_middle", "joint.f5_middle", 4))
    assert info.value.key == "joint.f5_middle" and "f1_basic_1" in info.value.why
