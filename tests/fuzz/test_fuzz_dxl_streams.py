"""Property tests of the Dynamixel stream parsers (Protocol 2.0 and 1.0).

The oracle (``fuzz_harness.dxl_stream.check_stream``) locates every event in the
input, recomputes each packet's CRC or checksum on the bytes it came from, and
requires every valid packet put in untouched to come out at its place. Already
covered elsewhere and not repeated: round trips in random chunks, fast-reply
splitting, the reply short by 1-3 bytes and the bounded CRC work of item 5
(tests/protocols/dynamixel/test_parser.py).
"""

from __future__ import annotations

import random

from fuzz_harness.common import Piece
from fuzz_harness.dxl_stream import (
    StreamCase,
    check_stream,
    crafted_waiting_stream,
    p1_packet,
    p2_packet,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.dynamixel import packet1 as p1
from protocols.dynamixel import packet2 as p2

HEADERISH = st.sampled_from([0xFF, 0xFF, 0xFD, 0x00, 0xFE]) | st.integers(0, 255)
garbage = st.lists(HEADERISH, max_size=40).map(bytes)

p2_packets = st.one_of(
    st.builds(p2.StatusPacket, st.integers(0, p2.MAX_ID), st.integers(0, 255),
              st.lists(HEADERISH, max_size=24).map(bytes)),
    st.builds(p2.InstructionPacket, st.integers(0, p2.MAX_ID) | st.just(p2.BROADCAST_ID),
              st.sampled_from([i for i in p2.Instruction if i != p2.Instruction.STATUS]),
              st.lists(HEADERISH, max_size=24).map(bytes)),
)
p1_status = st.builds(p1.StatusPacket1, st.integers(0, p1.MAX_ID1), st.integers(0, 0x7F),
                      st.lists(HEADERISH, max_size=20).map(bytes))


@st.composite
def damaged(draw: st.DrawFn, packets: st.SearchStrategy) -> Piece:
    """A packet that lost bytes at its end or inside, or had bytes replaced."""
    raw = draw(packets).encode()
    kind = draw(st.sampled_from(["short", "hole", "flip"]))
    if kind == "short":
        return Piece(raw[:-draw(st.integers(1, min(4, len(raw) - 1)))])
    where = draw(st.integers(1, len(raw) - 1))
    if kind == "hole":
        return Piece(raw[:where] + raw[where + draw(st.integers(1, 3)):])
    buf = bytearray(raw)
    buf[where] = draw(HEADERISH)
    return Piece(bytes(buf))


@st.composite
def streams(draw: st.DrawFn, protocol: int) -> StreamCase:
    """Valid packets with garbage, cut packets and damaged packets among them."""
    packets = p2_packets if protocol == 2 else p1_status
    pieces = []
    for _ in range(draw(st.integers(1, 6))):
        kind = draw(st.sampled_from(["packet", "packet", "garbage", "damaged"]))
        if kind == "garbage":
            pieces.append(Piece(draw(garbage)))
        elif kind == "damaged":
            pieces.append(draw(damaged(packets)))
        else:
            packet = draw(packets)
            pieces.append(Piece(packet.encode(), packet))
    total = sum(len(p.data) for p in pieces)
    chunks = draw(st.one_of(st.just([total]), st.just([1] * total),
                            st.lists(st.integers(1, 30), max_size=30)))
    max_length = draw(st.sampled_from([4096, 1024, 128])) if protocol == 2 else 4096
    return StreamCase(protocol, tuple(pieces), tuple(chunks), "status", max_length)


@settings(max_examples=300, deadline=None)
@given(streams(2))
def test_p2_every_byte_accounted_every_crc_holds_no_valid_packet_lost(case: StreamCase) -> None:
    report = check_stream(case)
    assert report.ok, report.summary()
    assert report.withheld == 0  # 2.0 takes a later valid packet while it waits


@settings(max_examples=300, deadline=None)
@given(streams(1))
def test_p1_every_byte_accounted_every_checksum_holds_no_valid_packet_lost(
        case: StreamCase) -> None:
    report = check_stream(case)
    assert report.ok, report.summary()


@settings(max_examples=150, deadline=None)
@given(garbage, p2_packets, st.lists(p2_packets, max_size=2), st.integers(1, 40))
def test_p2_valid_packet_after_garbage_comes_out_at_once(before, packet, after, chunk) -> None:
    """Nothing after it is needed: a packet after garbage is not withheld (2.0)."""
    pieces = (Piece(before), Piece(packet.encode(), packet),
              *(Piece(p.encode(), p) for p in after))
    total = sum(len(p.data) for p in pieces)
    report = check_stream(StreamCase(2, pieces, tuple([chunk] * (total // chunk + 1))))
    assert report.ok and report.withheld == 0, report.summary()
    assert report.valid_packets == 1 + len(after)


@settings(max_examples=10, deadline=None)
@given(st.randoms(use_true_random=False), st.sampled_from([1, 2]), st.sampled_from([256, 1024]))
def test_crafted_long_lengths_fed_byte_by_byte_still_yield_the_next_packet(
        rnd: random.Random, protocol: int, size: int) -> None:
    """Issue 9 item 5's adversary (a LEN that makes the parser wait, a false header every
    few bytes whose LEN also reaches far), fed byte by byte, then a valid packet. Protocol
    1.0's parser has no later-packet rule (its 8-bit checksum would let too many false
    packets through): it may hold the packet back until the corrupt LEN's bytes have
    arrived (withheld, counted), but never drops it."""
    crafted = crafted_waiting_stream(rnd, protocol, size)
    packet = p2_packet(rnd) if protocol == 2 else p1_packet(rnd, "status")
    pieces = (Piece(crafted), Piece(packet.encode(), packet))
    total = sum(len(p.data) for p in pieces)
    report = check_stream(StreamCase(protocol, pieces, tuple([1] * total)))
    assert report.ok, report.summary()
    if protocol == 2:
        assert report.withheld == 0 and report.collisions == 0


def _fast_reply_bytes(entries: list[tuple[int, int, bytes]]) -> bytes:
    """A fast sync read reply built by hand (FastStatusPacket refuses IDs above 252)."""
    from fuzz_harness.dxl_stream import crc16_reference

    length = 1 + sum(len(d) + 4 for _, _, d in entries)
    out = bytearray(p2.HEADER + bytes((0xFE, length & 0xFF, length >> 8, 0x55)))
    for servo, error, data in entries:
        out += bytes((error, servo)) + data
        crc = crc16_reference(bytes(out))  # the running CRC over everything before it
        out += bytes((crc & 0xFF, crc >> 8))
    return bytes(out)


def test_a_fast_reply_naming_a_servo_id_above_252_is_discarded_not_emitted() -> None:
    """Found by the fuzz run (after ~10⁵ inputs, a CRC that matched by chance): the parser
    emitted a FastStatusPacket with an entry of ID 253, which no servo can have (its own
    encoder refuses it)."""
    from protocols.dynamixel.parser2 import Protocol2Parser
    from protocols.dynamixel.stream import Discarded, DiscardReason

    bad = _fast_reply_bytes([(1, 0, b"\x01\x02"), (253, 0, b"\x03\x04")])
    good = p2.StatusPacket(2, 0, b"\x05").encode()
    for lengths in (None, [2, 2]):
        parser = Protocol2Parser()
        if lengths:
            parser.expect_fast(lengths)
        events = parser.feed(bad + good)
        assert events == [Discarded(bad, DiscardReason.FAST_LAYOUT, 0xFE, 0x55),
                          p2.StatusPacket(2, 0, b"\x05")]
    report = check_stream(StreamCase(2, (Piece(bad), Piece(good, p2.StatusPacket(2, 0, b"\x05"))),
                                     (len(bad) + len(good),)))
    assert report.ok, report.summary()
