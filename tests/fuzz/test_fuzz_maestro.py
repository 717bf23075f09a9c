"""Property tests of the Maestro command and reply parsers.

Beyond tests/protocols/servo_pwm/test_maestro_parser.py (round trips in any framing
and chunking, random streams never raise, resynchronisation after garbage): every
event's bytes are found in the stream in order, every received command re-encodes to
exactly its bytes, its CRC-7 (recomputed from the guide's definition) holds, and
valid packets after garbage, after packets cut short and after mutated packets come
out, except where the format itself swallows them (a stray 0xFF starts a Mini SSC
packet that takes the next two bytes: counted, not lost).
"""

from __future__ import annotations

import random

from fuzz_harness.maestro import (
    check_commands,
    check_replies,
    crc7_reference,
    generate_commands,
    generate_replies,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.servo_pwm.maestro import crc7

randoms = st.randoms(use_true_random=False)


@settings(max_examples=300, deadline=None)
@given(randoms)
def test_commands_intact_crc_checked_and_found_after_damage(rnd: random.Random) -> None:
    case = generate_commands(rnd)
    report = check_commands(case)
    assert report.ok, f"{report.summary()} in {case}"


@settings(max_examples=300, deadline=None)
@given(randoms)
def test_replies_in_order_and_never_raise(rnd: random.Random) -> None:
    case = generate_replies(rnd)
    report = check_replies(case)
    assert report.ok, f"{report.summary()} in {case}"


@given(st.binary(max_size=12))
def test_the_oracles_crc7_is_the_guides(data: bytes) -> None:
    """The oracle's CRC-7 is written from the guide's definition (x^7 + x^3 + 1, LSB
    first), not imported; it agrees with the codec's and with the guide's example."""
    assert crc7_reference(data) == crc7(data)
    assert crc7_reference(bytes((0x83, 0x01))) == 0x17
