"""Host driver for Dynamixel servos (Protocol 1.0 and 2.0).

``bus.py`` (:class:`DynamixelBus`: single-servo access, maintenance) builds on
``group.py`` (sync/bulk reads and writes) and ``base.py`` (tables, discovery,
limit and status checks); ``link.py`` does the I/O (deadlines, retries) around
the sans-I/O conversation of :mod:`protocols.dynamixel.conversation`;
``fast.py`` the whole-hand group path, ``actuators.py`` (with ``joints.py``)
the actuator contract, ``recovery.py`` the recovery policy, ``discovery.py`` the baud/protocol
search, ``errors.py`` the typed failures.
"""

from typing import TYPE_CHECKING, Any

from .base import PingResult, ServoData
from .bus import DynamixelBus
from .errors import (
    CorruptPacketError,
    DynamixelError,
    DynamixelTimeout,
    HardwareError,
    ReplyCutError,
    StatusError,
    UnsupportedError,
)
from .link import BusStats
from .recovery import RecoveryReport

if TYPE_CHECKING:
    from .actuators import DynamixelActuators
    from .fast import GroupReader, GroupWriter
    from .joints import DynamixelJoint

# The whole-hand path and the actuator contract need numpy; they are imported on
# first use, so ``handctl dxl scan`` and friends start without it.
_LAZY = {"DynamixelActuators": ".actuators", "DynamixelJoint": ".joints",
         "GroupReader": ".fast", "GroupWriter": ".fast"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "BusStats",
    "CorruptPacketError",
    "DynamixelActuators",
    "DynamixelBus",
    "DynamixelError",
    "DynamixelJoint",
    "DynamixelTimeout",
    "GroupReader",
    "GroupWriter",
    "HardwareError",
    "PingResult",
    "RecoveryReport",
    "ReplyCutError",
    "ServoData",
    "StatusError",
    "UnsupportedError",
]
