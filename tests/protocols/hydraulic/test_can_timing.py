"""exact_frame_bits against a bit-by-bit reference: the frame built bit by bit, CRC-15 bit by
bit, stuffing bit by bit (the definition), over random and worst-case frames."""

from __future__ import annotations

import random

import pytest

from protocols.hydraulic.can_timing import exact_frame_bits, worst_case_frame_bits


def _bits(value: int, width: int) -> list[int]:
    return [(value >> (width - 1 - i)) & 1 for i in range(width)]


def _reference(arbitration_id: int, data: bytes, extended: bool, remote: bool) -> int:
    rtr = 1 if remote else 0
    if extended:
        head = [0, *_bits(arbitration_id >> 18, 11), 1, 1, *_bits(arbitration_id & 0x3FFFF, 18),
                rtr, 0, 0]
    else:
        head = [0, *_bits(arbitration_id, 11), rtr, 0, 0]
    body = head + _bits(len(data), 4)
    if not remote:
        for byte in data:
            body += _bits(byte, 8)
    crc = 0
    for bit in body:
        nxt = bit ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    body += _bits(crc, 15)
    stuffed, run_bit, run_len = 0, -1, 0
    for bit in body:
        run_bit, run_len = (bit, run_len + 1) if bit == run_bit else (bit, 1)
        if run_len == 5:
            stuffed += 1
            run_bit, run_len = 1 - bit, 1
    return len(body) + stuffed + 13


def test_exact_frame_bits_is_the_bit_by_bit_definition() -> None:
    rng = random.Random(4)
    for _ in range(3000):
        extended = rng.random() < 0.3
        remote = rng.random() < 0.1
        ident = rng.randrange(1 << (29 if extended else 11))
        data = bytes(rng.choice((0, 0xFF, rng.randrange(256))) for _ in range(rng.randrange(9)))
        got = exact_frame_bits(ident, data, extended=extended, remote=remote)
        assert got == _reference(ident, data, extended, remote), (ident, data, extended)
        assert got <= worst_case_frame_bits(len(data), extended=extended)
    for ident, data in ((0, bytes(8)), (0x7FF, b"\xff" * 8), (0x181, b"\x00\x0f" * 4)):
        assert exact_frame_bits(ident, data) == _reference(ident, data, False, False)
    with pytest.raises(ValueError):
        exact_frame_bits(1 << 11, b"")
