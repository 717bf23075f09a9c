"""Property tests of the host conversation, the whole-hand group layout, the device-side
parameter decoders, ID lists and control-table conversions (Dynamixel).

Already covered elsewhere and not repeated: the conversation's named cases
(tests/protocols/dynamixel/test_conversation.py), the group layout against the general
builder and the byte-loop CRC (test_group_layout.py), decoders on hand-picked malformed
parameters (test_protocol1.py, test_protocol2.py).
"""

from __future__ import annotations

import random

import pytest
from fuzz_harness.dxl_conversation import check_conversation, generate_conversation
from fuzz_harness.dxl_other import (
    DECODERS,
    ParamsCase,
    check_ids,
    check_layout,
    check_params,
    generate_ids,
    generate_layout,
    generate_params,
)
from fuzz_harness.dxl_table import TableCase, check_table, generate_table
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.dynamixel import protocol1, protocol2
from protocols.dynamixel.control_table import ControlTable
from protocols.dynamixel.errors import ControlTableError, ProtocolError
from protocols.dynamixel.ids import parse_ids

randoms = st.randoms(use_true_random=False)


@settings(max_examples=300, deadline=None)
@given(randoms)
def test_conversation_takes_only_asked_replies_that_were_on_the_wire(rnd: random.Random) -> None:
    case = generate_conversation(rnd)
    report = check_conversation(case)
    assert report.ok, f"{report.summary()} in {case}"


@settings(max_examples=200, deadline=None)
@given(randoms)
def test_group_layout_accepts_only_what_the_parser_accepts(rnd: random.Random) -> None:
    case = generate_layout(rnd)
    report = check_layout(case)
    assert report.ok, f"{report.summary()} in {case}"


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(DECODERS)), st.binary(max_size=30))
def test_parameter_decoders_raise_only_protocol_error_and_round_trip(name: str,
                                                                     params: bytes) -> None:
    report = check_params(ParamsCase(name, params))
    assert report.ok, report.summary()


@settings(max_examples=200, deadline=None)
@given(randoms)
def test_parameter_decoders_on_mutated_valid_parameters(rnd: random.Random) -> None:
    case = generate_params(rnd)
    assert check_params(case).ok, check_params(case).summary()


@pytest.mark.parametrize("decode", [protocol2.decode_sync_write, protocol1.decode_sync_write])
def test_sync_write_with_a_servo_twice_is_refused(decode) -> None:
    """Found by the fuzz run: the decoders kept the last block of a duplicated ID silently
    (SYNC_WRITE 0x80 2 | 09 eb 05 | 09 eb 05 | 11 ...); BULK_READ already refused it."""
    block = bytes((9, 0xEB, 0x05))
    head = bytes((0x80, 0x02, 0x02, 0x00)) if decode is protocol2.decode_sync_write \
        else bytes((0x80, 0x02))
    with pytest.raises(ProtocolError, match="more than once"):
        decode(head + block + block)


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet="0123456789,- x+_.", max_size=24) | randoms.map(generate_ids))
def test_id_lists_raise_only_value_error_and_print_back(text: str) -> None:
    assert check_ids(text).ok, check_ids(text).summary()


@pytest.mark.timeout(10)
@pytest.mark.parametrize("text", ["1-99999999999", "0-10000000000000000", "5,1-1e3"])
def test_a_huge_id_range_is_refused_without_building_it(text: str) -> None:
    """Found by the fuzz run: "1-99999999999" built the whole range before checking it
    (``handctl dxl scan --ids 1-99999999999`` ran out of memory)."""
    with pytest.raises(ValueError, match=r"servo ID|bad servo ID"):
        parse_ids(text)


@settings(max_examples=300, deadline=None)
@given(randoms)
def test_control_table_conversions_raise_only_control_table_error(rnd: random.Random) -> None:
    case = generate_table(rnd)
    assert check_table(case).ok, f"{check_table(case).summary()} in {case}"


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf"), 1e308])
def test_a_value_no_register_holds_is_a_control_table_error(value: float) -> None:
    """Found by the fuzz run: to_raw raised ValueError (NaN) or OverflowError (inf, 1e308)."""
    table = ControlTable.by_name("XM430-W350")
    with pytest.raises(ControlTableError, match="Goal Position"):
        table.to_raw("Goal Position", value)
    report = check_table(TableCase(0, "Goal Position", value, b"\x00\x00\x00\x00", 116))
    assert report.ok, report.summary()
