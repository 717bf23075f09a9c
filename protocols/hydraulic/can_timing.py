"""CAN 2.0 frame length and bus-load arithmetic (no I/O).

Both sides use this: the host's benchmark to check that a drive layout fits the
bit rate, and the simulated slcan adapter to make each frame take its bit time.

Worst-case frame length with bit stuffing (Davis, Burns, Bril, Lukkien,
"Controller Area Network (CAN) schedulability analysis: refuted, revisited and
revised", Real-Time Systems 35, 2007, eq. 2), including the 3-bit interframe
space:

    standard (11-bit id):  C = 8·n + 47 + floor((34 + 8·n − 1) / 4)
    extended (29-bit id):  C = 8·n + 67 + floor((54 + 8·n − 1) / 4)

``exact_frame_bits`` instead builds the real bit sequence (SOF .. CRC-15),
counts the stuff bits that sequence needs, and adds the fixed tail (CRC
delimiter, ACK slot + delimiter, 7-bit EOF, 3-bit intermission).
"""

from __future__ import annotations

#: Fixed-form tail after the stuffed part: CRC delimiter, ACK slot, ACK
#: delimiter, end of frame (7), intermission (3).
_TAIL_BITS = 1 + 1 + 1 + 7 + 3
_CRC15_POLY = 0x4599


def worst_case_frame_bits(data_bytes: int, *, extended: bool = False) -> int:
    """Worst-case bits on the wire for one data frame of ``data_bytes`` (0..8), with IFS."""
    if not 0 <= data_bytes <= 8:
        raise ValueError(f"CAN 2.0 data length must be 0..8 bytes, got {data_bytes}")
    if extended:
        return 8 * data_bytes + 67 + (54 + 8 * data_bytes - 1) // 4
    return 8 * data_bytes + 47 + (34 + 8 * data_bytes - 1) // 4


def _crc15_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 7
        for _ in range(8):
            crc = ((crc << 1) ^ _CRC15_POLY) if crc & 0x4000 else crc << 1
        table.append(crc & 0x7FFF)
    return tuple(table)


#: CRC-15/CAN of one byte fed MSB first into a zero register (a byte-wise CRC)
_CRC15_TABLE = _crc15_table()


def _stuff_bit(state: int, bit: int) -> tuple[int, int]:
    """One bit through the stuffing rule: (stuff bits added, new state).

    State = 2·(run length 1..5 of equal bits so far, a stuff bit counting as the first
    of its run) + last bit value; 0 = nothing sent yet. After five equal bits a stuff
    bit of the other value follows and starts a run of one.
    """
    last, run = state & 1, state >> 1
    run = run + 1 if run and bit == last else 1
    if run == 5:
        return 1, 2 * 1 + (1 - bit)
    return 0, 2 * run + bit


def _stuff_bits(state: int, bits: int, width: int) -> tuple[int, int]:
    """(stuff bits, state after) for the ``width`` bits of ``bits``, MSB first."""
    added = 0
    for i in range(width - 1, -1, -1):
        n, state = _stuff_bit(state, (bits >> i) & 1)
        added += n
    return added, state


def _stuff_table() -> tuple[tuple[tuple[int, int], ...], ...]:
    """[state][byte] -> (stuff bits within the byte, state after it), byte MSB first."""
    # run 0..5 x last bit
    return tuple(tuple(_stuff_bits(state, byte, 8) for byte in range(256))
                 for state in range(12))


#: The stuffing rule a byte at a time (8 times fewer Python steps than bit by bit).
_STUFF_TABLE = _stuff_table()


def _lead_table() -> tuple[tuple[tuple[int, int], ...], ...]:
    """[k][bits] -> (stuff bits, state) after the first k (0..7) bits of a frame."""
    return tuple(tuple(_stuff_bits(0, bits, k) for bits in range(1 << k)) for k in range(8))


#: The frame's leading width % 8 bits through the stuffing rule, from the start.
_LEAD_TABLE = _lead_table()


def _crc15(value: int, width: int) -> int:
    """CRC-15/CAN of the ``width`` bits of ``value``, most significant bit first.

    Byte-wise from the top of the next whole byte: the zero bits in front change
    nothing (a zero register fed zeros stays zero).
    """
    crc = 0
    table = _CRC15_TABLE
    for shift in range((width + 7) // 8 * 8 - 8, -1, -8):
        crc = ((crc << 8) & 0x7FFF) ^ table[((crc >> 7) ^ (value >> shift)) & 0xFF]
    return crc


def exact_frame_bits(
    arbitration_id: int, data: bytes, *, extended: bool = False, remote: bool = False
) -> int:
    """Bits this exact data (or remote) frame occupies on the bus, stuff bits and IFS included.

    The stuffed part (SOF .. CRC-15) is built as one integer; the simulated slcan
    adapter calls this for every frame, so it works on runs rather than bit by bit.
    """
    if len(data) > 8:
        raise ValueError(f"CAN 2.0 data length must be 0..8 bytes, got {len(data)}")
    dlc = len(data)
    rtr = 1 if remote else 0
    if extended:
        if not 0 <= arbitration_id < 1 << 29:
            raise ValueError(f"extended id out of range: {arbitration_id:#x}")
        # SOF, id 28..18, SRR = 1, IDE = 1, id 17..0, RTR, r1, r0, DLC
        value = ((((arbitration_id >> 18) << 2 | 0b11) << 18 | (arbitration_id & 0x3FFFF))
                 << 3 | rtr << 2) << 4 | dlc
        width = 1 + 11 + 2 + 18 + 3 + 4
    else:
        if not 0 <= arbitration_id < 1 << 11:
            raise ValueError(f"standard id out of range: {arbitration_id:#x}")
        value = (arbitration_id << 3 | rtr << 2) << 4 | dlc  # SOF, id, RTR, IDE, r0, DLC
        width = 1 + 11 + 3 + 4
    if not remote and dlc:
        value = value << (8 * dlc) | int.from_bytes(data, "big")
        width += 8 * dlc
    value = value << 15 | _crc15(value, width)
    width += 15
    # A stuff bit follows every run of five equal bits (and starts the next run): the
    # leading width % 8 bits one by one, then whole bytes through the table.
    lead = width % 8
    stuffed, state = _LEAD_TABLE[lead][value >> (width - lead)]
    table = _STUFF_TABLE
    for shift in range(width - lead - 8, -1, -8):
        n, state = table[state][(value >> shift) & 0xFF]
        stuffed += n
    return width + stuffed + _TAIL_BITS


def frame_time_s(bits: int, bitrate_bps: int) -> float:
    """Seconds ``bits`` take on a bus of ``bitrate_bps``."""
    if bitrate_bps <= 0:
        raise ValueError(f"bit rate must be positive, got {bitrate_bps}")
    return bits / bitrate_bps
