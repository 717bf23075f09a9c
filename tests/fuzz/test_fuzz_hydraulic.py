"""Property tests of the hydraulic drive-node frames, the load-cell register map and
the oil-model coefficient tables.

Beyond tests/protocols/hydraulic/ (round trips of valid frames, encoders raising only
FrameError, mapping shapes raising only RegisterMapError): any id and bytes decode or
raise FrameError, and what decodes encodes again to the same id and frame; the
shipped map with keys changed, removed or added, or its text mangled, loads or
raises RegisterMapError; register pairs and values round trip.
"""

from __future__ import annotations

import random
import tomllib

import pytest
from fuzz_harness.hydraulic import (
    FrameCase,
    MapCase,
    check_coefficients,
    check_frame,
    check_map,
    generate_coefficients,
    generate_frame,
    generate_map,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.hydraulic.loadcell_map import LOADCELL_MAP_PATH, LoadCellMap, RegisterMapError
from protocols.hydraulic.oil_model import CoefficientError, OilCoefficients

randoms = st.randoms(use_true_random=False)


@settings(max_examples=300, deadline=None)
@given(st.integers(-10, 1 << 30) | st.integers(0x180, 0x3FF), st.binary(max_size=9))
def test_any_frame_decodes_or_is_a_frame_error(arbitration_id: int, data: bytes) -> None:
    report = check_frame(FrameCase(arbitration_id, data))
    assert report.ok, report.summary()


@settings(max_examples=300, deadline=None)
@given(randoms)
def test_damaged_valid_frames_decode_or_are_frame_errors(rnd: random.Random) -> None:
    report = check_frame(generate_frame(rnd))
    assert report.ok, report.summary()


@settings(max_examples=300, deadline=None)
@given(randoms)
def test_register_map_mutations_load_or_are_register_map_errors(rnd: random.Random) -> None:
    case = generate_map(rnd)
    report = check_map(case)
    assert report.ok, f"{report.summary()} in {case.kind}"


@pytest.mark.parametrize("key", ["capacity_n", "sample_rate_hz"])
def test_a_huge_integer_setting_is_a_register_map_error(key: str) -> None:
    """Found by the fuzz run: float(10**400) raised OverflowError out of from_mapping."""
    data = tomllib.loads(LOADCELL_MAP_PATH.read_text(encoding="utf-8"))
    data["device"][key] = 10 ** 400
    with pytest.raises(RegisterMapError, match="must be > 0"):
        LoadCellMap.from_mapping(data)
    assert check_map(MapCase("mapping", data)).ok


def test_a_map_file_with_an_integer_of_5000_digits_is_a_register_map_error(tmp_path) -> None:
    """tomllib raises a plain ValueError (Python's 4300-digit limit), not TOMLDecodeError."""
    path = tmp_path / "map.toml"
    path.write_text(LOADCELL_MAP_PATH.read_text(encoding="utf-8").replace(
        "capacity_n = 100.0", "capacity_n = " + "9" * 5000))
    with pytest.raises(RegisterMapError, match=str(path)):
        LoadCellMap.load(path)


@settings(max_examples=300, deadline=None)
@given(randoms)
def test_coefficient_tables_load_or_are_coefficient_errors(rnd: random.Random) -> None:
    report = check_coefficients(generate_coefficients(rnd))
    assert report.ok, report.summary()


def test_a_coefficient_of_400_digits_is_a_coefficient_error() -> None:
    """Found by the fuzz run: float() of a TOML integer of 400 digits raised OverflowError
    out of OilCoefficients.from_mapping (a profile's coefficient table)."""
    data = {"k1_n_per_m": 10 ** 400, "k2_n_per_bar": 1.0, "k3": 1.0, "k4_m_per_bar": 0.0,
            "f_r0_n": 0.0, "c_n_per_bar": 0.0}
    with pytest.raises(CoefficientError, match=r"k1_n_per_m.*must be finite"):
        OilCoefficients.from_mapping(data)
