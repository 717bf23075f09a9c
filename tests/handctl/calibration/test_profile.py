"""The atomic coefficient writer into the TUM profile (validation: tests/handctl/hands)."""

from __future__ import annotations

import difflib
import shutil
from pathlib import Path

import pytest

from handctl.calibration.profile import CalibrationInfo, write_coefficients
from handctl.errors import ConfigError
from handctl.hands.tum import load_profile
from protocols.hydraulic.oil_model import OilCoefficients

PROFILE = Path(__file__).resolve().parents[3] / "configs" / "tum.toml"
NEW = OilCoefficients(k1_n_per_m=-3000.5, k2_n_per_bar=5.1, k3=1.55, k4_m_per_bar=-8.5e-5,
                      f_r0_n=0.9, c_n_per_bar=0.14, offset_n=-4.8)


def test_write_replaces_one_drive_and_keeps_the_rest(tmp_path):
    path = tmp_path / "tum.toml"
    shutil.copy(PROFILE, path)
    before = path.read_text()
    info = CalibrationInfo(source="calibrated", date="2026-12-12T07:00:00Z", force_rms_n=0.3,
                           force_range_n=25.0, record="rec.csv")
    new = write_coefficients(path, "f2_middle", NEW, info, hose_bar_s_per_m=180.0)
    assert new.coefficients_for("f2_middle") == NEW
    assert new.calibration["f2_middle"].source == "calibrated"
    assert new.hose_loss_for("f2_middle") == 180.0
    again = load_profile(path)
    assert again.coefficients_for("f1_basic_1") == load_profile(PROFILE).coefficients_for(
        "f1_basic_1")
    text = path.read_text()
    # comments survive; only the drive's calibration tables (in its joint table) changed
    assert "# Oil-model coefficients per drive" in text
    diff = [d for d in difflib.ndiff(before.splitlines(), text.splitlines())
            if d[:1] in "+-"]
    # 7 coefficients and the hose loss replaced, source changed, 4 calibration keys added
    assert 0 < len(diff) <= 2 * 8 + 2 + 4, diff
    start = text.index("[joint.f2_middle.coefficients]")
    end = text.index("[joint.f3_basic_1]")
    assert text[:start] == before[:start]  # everything before the drive's tables
    assert text[end:] == before[before.index("[joint.f3_basic_1]"):]  # and after them
    assert "[joint.f2_middle.calibration]\nsource = \"calibrated\"" in text


def test_unknown_drive_leaves_file_untouched(tmp_path):
    path = tmp_path / "tum.toml"
    shutil.copy(PROFILE, path)
    before = path.read_bytes()
    with pytest.raises(ConfigError, match="no such drive"):
        write_coefficients(path, "f9_middle", NEW, CalibrationInfo(source="calibrated"))
    assert path.read_bytes() == before
    assert list(tmp_path.iterdir()) == [path]
