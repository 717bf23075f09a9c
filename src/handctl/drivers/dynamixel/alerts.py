"""What a servo's alert bit means for its values: torque still on, or shut down.

A status reply with the alert bit set says that Hardware Error Status (70) is not
zero. Whether the firmware also turned torque off depends on the servo's Shutdown
(63) mask (e-manual): causes outside it leave torque on and the values valid (a hand
that grasps by current clears Overload from Shutdown, reference/dynamixel.md §4).
:class:`AlertVerdicts` reads the cause once per alert (it latches until a reboot)
and remembers the verdict per servo until a reply without the alert.
"""

from __future__ import annotations

from protocols.dynamixel.status import HARDWARE_ERROR_NAMES, describe_bits

from .bus import DynamixelBus


class AlertVerdicts:
    """Per servo: (torque still on, text) while its replies carry the alert bit."""

    def __init__(self, bus: DynamixelBus) -> None:
        self.bus = bus
        #: Shutdown (63) per servo, read at enable (absent: unknown, every alert shuts down)
        self.shutdown: dict[int, int] = {}
        self._known: dict[int, tuple[bool, str]] = {}

    def clear(self) -> None:
        """Forget every verdict (after enable: the servos were set up again)."""
        self._known.clear()

    def forget(self, servo_id: int) -> None:
        """The servo answered without the alert, or was rebooted."""
        self._known.pop(servo_id, None)

    def state(self, servo_id: int) -> tuple[bool, str]:
        """(torque still on, text) for a servo whose reply carried the alert bit."""
        known = self._known.get(servo_id)
        if known is not None:
            return known
        bits = self.bus.hardware_error(servo_id)
        table = self.bus.tables.get(servo_id)
        if bits is None and self.bus.protocol == 2 and table is not None and \
                "Hardware Error Status" in table:
            # The cause exists but its read got no valid reply (a lost reply on a loaded
            # bus): that is no answer, so no verdict is remembered, and torque off is not
            # assumed from it (that would NaN a servo that still holds, and a hand
            # supervisor would reboot it, dropping what it holds). This status reply's
            # values are real; the cause is asked again with the next alert.
            return (True, "hardware alert, its cause not read (no reply to Hardware Error "
                          "Status): asked again")
        causes = ", ".join(describe_bits(bits, HARDWARE_ERROR_NAMES)) if bits else "unknown"
        mask = self.shutdown.get(servo_id)
        if bits and mask is not None and not bits & mask:
            state = (True, f"hardware alert ({causes}), not in Shutdown 0x{mask:02X}: "
                           "torque stays on")
        else:
            state = (False, f"hardware alert ({causes}): torque off until recover()")
        self._known[servo_id] = state
        return state
