"""Typed failures of a Dynamixel bus, each naming the servo and the cause.

They are the Dynamixel members of the one error family (:mod:`handctl.errors`):
``except DeviceTimeout`` catches a silent servo as it catches a silent drive
node. What an ERR byte or Hardware Error Status *means* is a protocol fact and
lives in :mod:`protocols.dynamixel.status`.

==========================  ==============================================
``DynamixelTimeout``        ``DeviceTimeout``: no (complete) reply in time
``ReplyCutError``           a ``DynamixelTimeout``: a reply stopped mid-packet
``CorruptPacketError``      ``CorruptDataError``: a reply failed its CRC
``StatusError``             ``DeviceStatusError``: the servo refused
``HardwareError``           ``HardwareFault(recoverable=True)``: shut down
                            until REBOOT
``UnsupportedError``        the protocol/model has no such instruction
==========================  ==============================================
"""

from __future__ import annotations

from typing import Any

from handctl.errors import (
    CorruptDataError,
    DeviceError,
    DeviceStatusError,
    DeviceTimeout,
    HardwareFault,
)
from protocols.dynamixel.status import HARDWARE_ERROR_NAMES, describe_bits

DEVICE = "Dynamixel bus"


class DynamixelError(DeviceError):
    """Base of every Dynamixel failure; ``servo_id`` is None for bus-wide ones.

    ``device`` names the bus (``"Dynamixel bus /dev/ttyUSB0"``), ``unit`` the
    servo (``"servo 3"``).
    """

    def __init__(self, servo_id: int | None, message: str, *, device: str = DEVICE) -> None:
        self.servo_id = servo_id
        #: for a failed group read: the replies that did arrive, by servo ID
        self.partial: dict[int, Any] = {}
        unit = f"servo {servo_id}" if servo_id is not None else None
        super().__init__(message, device=device, unit=unit,
                         message=f"{unit or device}: {message}")


class DynamixelTimeout(DynamixelError, DeviceTimeout):
    """No (complete) status packet arrived within the computed timeout.

    ``received_bytes`` > 0 means bytes did arrive but formed no reply of this
    servo (a byte lost on the line), not silence.
    """

    def __init__(self, servo_id: int | None, what: str, waited_s: float, port: str,
                 received_bytes: int = 0, *, device: str = DEVICE) -> None:
        self.waited_s = waited_s
        self.port = port
        #: bytes that did arrive but formed no complete reply of this servo (0 = silence)
        self.received_bytes = received_bytes
        if received_bytes:
            # Something answered: ID, baud and protocol are right; bytes went missing.
            cause = (f"reply to {what} incomplete after {waited_s * 1e3:.2f} ms on {port}: "
                     f"{received_bytes} bytes arrived but no complete status packet (bytes "
                     "lost on the line: noise, a loose cable or connector, or an overrun in "
                     "the adapter)")
        else:
            cause = (f"no reply to {what} within {waited_s * 1e3:.2f} ms on {port} (wrong ID, "
                     "baud rate or protocol, servo unpowered, or Status Return Level too low)")
        super().__init__(servo_id, cause, device=device)


class ReplyCutError(DynamixelTimeout):
    """A reply stopped mid-packet: after ``received_bytes`` bytes none came for longer
    than the inter-byte bound ``gap_s`` (a few character times plus an allowance for
    the adapter's bursts), so the wait ended early instead of at the reply window."""

    def __init__(self, servo_id: int | None, what: str, waited_s: float, port: str,
                 received_bytes: int, gap_s: float, window_s: float, *,
                 device: str = DEVICE) -> None:
        self.gap_s = gap_s
        #: the whole reply window that was not waited out, s
        self.window_s = window_s
        super().__init__(servo_id, what, waited_s, port, received_bytes, device=device)
        self.why = (f"reply to {what} cut off mid-packet on {port}: {received_bytes} bytes "
                    f"arrived, then none for {gap_s * 1e3:.2f} ms (the inter-byte bound; "
                    f"given up {waited_s * 1e3:.2f} ms after the request instead of at the "
                    f"end of the {window_s * 1e3:.2f} ms reply window): bytes lost on the "
                    "line (noise, a loose cable or connector, or an overrun in the adapter)")
        self.args = (f"{self.unit or device}: {self.why}",)


class CorruptPacketError(DynamixelError, CorruptDataError):
    """Bytes arrived but did not form a valid status packet (CRC/checksum, framing)."""


class StatusError(DynamixelError, DeviceStatusError):
    """The servo answered with an error number (Protocol 2.0) or error bits (1.0)."""

    def __init__(self, servo_id: int, code: int, names: list[str], protocol: int, *,
                 device: str = DEVICE) -> None:
        self.code = code
        self.names = names
        kind = "error number" if protocol == 2 else "error bits"
        super().__init__(servo_id, f"{kind} 0x{code:02X}: {'; '.join(names)}", device=device)


class HardwareError(DynamixelError, HardwareFault):
    """The servo's alert bit is set: it shut down (torque off) until REBOOT.

    ``bits`` is Hardware Error Status (70) when it could be read, else None.
    Recoverable: a REBOOT clears it (``DynamixelBus.recover``).
    """

    def __init__(self, servo_id: int, bits: int | None, *, device: str = DEVICE) -> None:
        self.bits = bits
        #: the conditions reported, e.g. ["overload"]
        self.causes = describe_bits(bits, HARDWARE_ERROR_NAMES) if bits else []
        if bits is None:
            detail = "Hardware Error Status could not be read"
        else:
            detail = ", ".join(self.causes) or "no bits set"
        super().__init__(servo_id, f"hardware alert ({detail}); torque is off until a "
                                   "REBOOT (recover() reboots it and restores its settings)",
                         device=device)
        self.recoverable = True

    @property
    def summary(self) -> str:
        """The alert without the advice (for tools that give their own)."""
        return f"hardware alert ({', '.join(self.causes) or 'cause unknown'})"


class UnsupportedError(DynamixelError):
    """The instruction does not exist in this protocol or on this model."""
