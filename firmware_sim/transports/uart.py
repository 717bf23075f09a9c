"""The UART facts a pty cannot give: the baud rate the client set, and what a line at
the wrong rate does to the bytes (:mod:`firmware_sim.transports.pty_serial`)."""

from __future__ import annotations

import termios

#: termios speed constants -> baud rate, for reading back what the client set.
_TERMIOS_BAUDS: dict[int, int] = {
    getattr(termios, f"B{rate}"): rate
    for rate in (
        1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000,
        576000, 921600, 1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000,
        4000000,
    )
    if hasattr(termios, f"B{rate}")
}


def termios_baud(fd: int) -> int | None:
    """The output baud rate configured on terminal ``fd``, if a standard one."""
    try:
        attrs = termios.tcgetattr(fd)
    except (termios.error, OSError):
        return None
    return _TERMIOS_BAUDS.get(attrs[5])  # ospeed


def garble(data: bytes) -> bytes:
    """What a UART at the wrong baud rate makes of ``data``: deterministic junk."""
    return bytes(((b * 73) ^ 0x5A) & 0xFF for b in data)
