"""Property tests of slcan (LAWICEL) line handling: the simulator's adapter (through its
pty, with a device listening on its virtual bus) and the host's reader (handctl's
CanBus on python-can's slcan interface, fed through a pty).

Beyond tests/firmware_sim/test_slcan_pty.py and tests/handctl/transports/test_can_bus.py
(named commands, one malformed line): the adapter accepts exactly the well-formed frame
lines (the oracle's own definition of the format) and puts nothing else on the bus;
the host delivers only well-formed frames, every intact one, and counts each malformed
frame line as a bus error.
"""

from __future__ import annotations

import random

import pytest
from fuzz_harness.registry import close_rigs
from fuzz_harness.slcan import check_adapter_lines, check_frame_line, generate_frame_line
from fuzz_harness.slcan_host import HostCase, check_host_case, generate_host_case, host_rig
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_sim.transports.slcan_codec import parse_frame

randoms = st.randoms(use_true_random=False)


@pytest.fixture(scope="module", autouse=True)
def _rigs():
    yield
    close_rigs()


@settings(max_examples=300, deadline=None)
@given(randoms.map(generate_frame_line) | st.text(alphabet="tTrR0123456789ABCDEFabcdef -+_x",
                                                  max_size=26))
def test_parse_frame_accepts_exactly_the_well_formed_lines(line: str) -> None:
    assert check_frame_line(line).ok, check_frame_line(line).summary()


@pytest.mark.parametrize("line", ["T-0F07C936FB9CcA8F7914", "t1232  01", "t 0110", "t0_110",
                                  "t\u0663010", "-4A184cd4D62D64DD317A", "s+1+1"])
def test_malformed_frame_lines_are_refused(line: str) -> None:
    """Found by the fuzz run: int(x, 16) takes signs, spaces, underscores and non-ASCII
    digits and bytes.fromhex skips spaces, so these passed; a negative id then raised
    inside the adapter's reader thread and the host got no reply at all."""
    assert parse_frame(line) is None


@settings(max_examples=40, deadline=None)
@given(st.lists(randoms.map(generate_frame_line) | st.sampled_from(
    ["O", "C", "S8", "S6", "F", "V", "Z1", "Z0", "L", "T-0F07C936FB9CcA8F7914"]), max_size=10))
def test_the_adapter_answers_every_line_and_forwards_only_well_formed_frames(lines) -> None:
    report = check_adapter_lines(("C", "S8", "O", *lines))
    assert report.ok, report.summary()


@settings(max_examples=60, deadline=None)
@given(randoms)
def test_the_host_delivers_only_well_formed_frames_and_counts_the_rest(rnd: random.Random
                                                                       ) -> None:
    case = generate_host_case(rnd)
    report = check_host_case(case)
    assert report.ok, f"{report.summary()} in {case}"


@pytest.mark.parametrize("cut", ["t1817A086", "t1817A08601CE04110", "t18", "t1817A08601CE0411zz",
                                 "t1817 A08601CE041105", "d1811AA", "x000001811AA"])
def test_a_cut_or_foreign_frame_line_is_a_counted_bus_error_not_a_frame(cut: str) -> None:
    """Found by the fuzz run: python-can's parser made a frame of DLC 7 with two data bytes
    of the cut line ``t1817A086``; the line must be a counted bus error instead."""
    bus = host_rig().bus
    before = bus.bus_errors
    good = "t1817A08601CE041105"
    report = check_host_case(HostCase(((cut + "\r", False), (good + "\r", True),
                                       ("\rT1FFFFFFF0\r", False)), (100,)))
    assert report.ok, report.summary()
    assert bus.bus_errors == before + 1 and "malformed" in bus.last_bus_error
