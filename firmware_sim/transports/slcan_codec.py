"""The LAWICEL (slcan) ASCII lines the simulated adapter speaks: its codes, and the
frame and bit-timing fields parsed and formatted (no I/O; used by
:mod:`firmware_sim.transports.slcan_pty`).

Sources: the LAWICEL CAN232/CANUSB manual (commands, ``F`` status flags, ``Sn``
codes, ``sxxyy`` BTR registers of an SJA1000 at 8 MHz) and what python-can's
``slcan`` interface sends (the module docstring of ``slcan_pty``).
"""

from __future__ import annotations

import re

import can

#: LAWICEL ``Sn`` codes -> bit rate.
SLCAN_BITRATES: dict[str, int] = {
    "S0": 10_000, "S1": 20_000, "S2": 50_000, "S3": 100_000, "S4": 125_000,
    "S5": 250_000, "S6": 500_000, "S7": 750_000, "S8": 1_000_000,
}
#: Status flag bits returned by ``F`` (LAWICEL manual).
FLAG_RX_FULL, FLAG_TX_FULL, FLAG_ERR_WARNING, FLAG_OVERRUN = 0x01, 0x02, 0x04, 0x08
FLAG_ERR_PASSIVE, FLAG_ARB_LOST, FLAG_BUS_ERROR = 0x20, 0x40, 0x80
HARDWARE_VERSION = "V1013"
FIRMWARE_VERSION = "vSIM1"
OK, ERR = b"\r", b"\a"  # the adapter's acknowledgement and error answers
_SJA1000_CLOCK_HZ = 8_000_000  # CAN clock = 16 MHz crystal / 2 (python-can f_clock)


def format_frame(msg: can.Message, timestamp_ms: int | None = None) -> str:
    """A received frame in LAWICEL ASCII (without the trailing ``\\r``)."""
    if msg.is_extended_id:
        head = f"{'R' if msg.is_remote_frame else 'T'}{msg.arbitration_id:08X}{msg.dlc:d}"
    else:
        head = f"{'r' if msg.is_remote_frame else 't'}{msg.arbitration_id:03X}{msg.dlc:d}"
    text = head if msg.is_remote_frame else head + bytes(msg.data).hex().upper()
    if timestamp_ms is not None:
        text += f"{timestamp_ms % 60000:04X}"
    return text


def is_hex(text: str) -> bool:
    """Only the digits 0-9 A-F a-f (``int(x, 16)`` also takes signs, spaces, underscores and
    non-ASCII digits, and ``bytes.fromhex`` skips spaces: a malformed line must not pass)."""
    return _HEX.fullmatch(text) is not None


_HEX = re.compile("[0-9A-Fa-f]*")  # exactly these 22 characters (no flags: no Unicode digits)


def parse_frame(command: str) -> can.Message | None:
    """Parse a ``t``/``T``/``r``/``R`` transmit command; None if malformed."""
    kind = command[:1]
    if kind not in ("t", "T", "r", "R"):
        return None
    extended = kind in ("T", "R")
    remote = kind in ("r", "R")
    id_len = 8 if extended else 3
    head = command[1:2 + id_len]  # the id and the DLC digit
    if len(head) != id_len + 1 or not is_hex(head) or not is_hex(command[2 + id_len:]):
        return None
    arbitration_id = int(head[:-1], 16)
    dlc = int(head[-1], 16)
    if dlc > 8:
        return None
    if arbitration_id >= (1 << 29 if extended else 1 << 11):
        return None
    payload = command[2 + id_len:]
    if remote:
        if payload:
            return None
        data = b""
    else:
        if len(payload) != 2 * dlc:
            return None
        data = bytes.fromhex(payload)
    return can.Message(arbitration_id=arbitration_id, is_extended_id=extended,
                       is_remote_frame=remote, dlc=dlc, data=data)


def btr_bitrate(btr: str) -> int | None:
    """Bit rate of SJA1000 BTR0/BTR1 (``xxyy`` hex) at the 8 MHz clock; None if malformed."""
    if len(btr) != 4 or not is_hex(btr):
        return None
    btr0, btr1 = int(btr[0:2], 16), int(btr[2:4], 16)
    brp = (btr0 & 0x3F) + 1
    tseg1 = (btr1 & 0x0F) + 1
    tseg2 = ((btr1 >> 4) & 0x07) + 1
    return round(_SJA1000_CLOCK_HZ / (brp * (1 + tseg1 + tseg2)))
