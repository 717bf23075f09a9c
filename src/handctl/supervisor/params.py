"""Parameters of the supervisor: fault handling shared by every hand, and overrides.

Every threshold and timeout is a field of a frozen dataclass with its unit in
the name and a documented default (``docs/supervisor.md`` lists them). Each
hand's sequence parameters live beside its sequence (``RuthParams`` in
:mod:`handctl.supervisor.ruth` ...); :class:`FaultParams` is common. A later
``[supervisor]`` (the hand's own) and ``[supervisor.faults]`` (these) tables of a
hand profile set them through :func:`profile_overrides` / :func:`with_overrides`,
which refuse unknown keys and bad values with a
:class:`~handctl.errors.ConfigError` naming the file and the key.

The defaults of :class:`FaultParams` follow the staged degradation of the
ORCA hand's joint loop (warn → freeze → drop → stop) at the 200 Hz rate of
the Dynamixel hands: a missed cycle is a warning, a few missed cycles freeze
the motion, a quarter second without data is the safe state, two seconds is
a latched stop.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

from handctl.errors import ConfigError

P = TypeVar("P")


@dataclass(frozen=True)
class FaultParams:
    """Staged degradation: when a condition becomes warn, hold, safe and stop.

    Ages are of each feedback joint's newest data (``obs.t_s − stamp_s``; for a
    joint without feedback, of the last read that reported no fault for it).
    """

    #: data older than this is a warning, s (4 periods at 200 Hz)
    stale_warn_s: float = 0.02
    #: ... freezes the motion (hold), s
    stale_hold_s: float = 0.05
    #: ... puts the hand in its safe state, s
    stale_safe_s: float = 0.25
    #: ... latches a stop (the bus is dead), s
    stale_stop_s: float = 2.0
    #: a cycle starting this late is a warning, s (one period at 200 Hz)
    late_warn_s: float = 0.005
    #: ... freezes the motion, s
    late_hold_s: float = 0.05
    #: ... is the safe state (the device watchdogs may already have tripped), s
    late_safe_s: float = 0.5
    #: skipped cycles that warn
    skipped_warn: int = 1
    #: skipped cycles that freeze the motion
    skipped_hold: int = 10
    #: a hold from a monitored condition resumes after it has been clear this long, s
    resume_after_s: float = 0.1
    #: a hold that has not cleared by then escalates to the safe state, s
    hold_escalate_s: float = 5.0
    #: wait in the safe state before rebooting an overloaded unit, s
    recover_delay_s: float = 0.2
    #: a reboot that brings no healthy data by then latches a stop, s
    recover_timeout_s: float = 2.0
    #: reboots allowed per grasp sequence; then the hand stays safe until a request
    max_recoveries: int = 3


def with_overrides(params: P, values: Mapping[str, Any], source: str = "supervisor") -> P:
    """A copy of the dataclass ``params`` with ``values`` applied.

    Refuses (:class:`ConfigError` naming ``source`` and the key) unknown keys,
    values of the wrong type and non-finite or negative numbers — every
    parameter here is a non-negative duration, speed, threshold or count.
    """
    if not dataclasses.is_dataclass(params) or isinstance(params, type):
        raise TypeError(f"expected a parameter dataclass instance, got {params!r}")
    fields = {f.name: f for f in dataclasses.fields(params)}
    changes: dict[str, Any] = {}
    for key, value in values.items():
        if key not in fields:
            raise ConfigError(source, key, f"unknown parameter; known: {', '.join(fields)}")
        current = getattr(params, key)
        if isinstance(current, bool):
            if not isinstance(value, bool):
                raise ConfigError(source, key, f"expected true or false, got {value!r}")
        elif isinstance(current, int):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ConfigError(source, key, f"expected an integer >= 0, got {value!r}")
        elif isinstance(current, float):
            if (isinstance(value, bool) or not isinstance(value, int | float)
                    or not math.isfinite(value) or value < 0):
                raise ConfigError(source, key, f"expected a finite number >= 0, got {value!r}")
            value = float(value)
        else:
            raise ConfigError(source, key, "this parameter is not settable from a profile")
        changes[key] = value
    return dataclasses.replace(params, **changes)


def profile_overrides(hand: Any, params: P, faults: FaultParams) -> tuple[P, FaultParams]:
    """``params`` and ``faults`` with the hand profile's ``[supervisor]`` and
    ``[supervisor.faults]`` tables applied (a hand without a profile, or a profile
    without them: unchanged). Errors name the file and the key."""
    profile = getattr(hand, "profile", None)
    section = getattr(getattr(profile, "file", None), "supervisor", None)
    if not section:
        return params, faults
    path = str(getattr(profile, "path", "profile"))
    own = {k: v for k, v in section.items() if k != "faults"}
    fault_values = section.get("faults", {})
    if not isinstance(fault_values, Mapping):
        raise ConfigError(path, "supervisor.faults", f"expected a table, got {fault_values!r}")
    return (with_overrides(params, own, f"{path} [supervisor]"),
            with_overrides(faults, fault_values, f"{path} [supervisor.faults]"))


def describe(params: object) -> dict[str, Any]:
    """The parameters as plain data (``status`` and the docs)."""
    if not dataclasses.is_dataclass(params) or isinstance(params, type):
        raise TypeError(f"expected a parameter dataclass instance, got {params!r}")
    return {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
