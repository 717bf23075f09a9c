"""Hands without buses: the joint tables the supervisors expect, for tests, benchmarks, docs.

:func:`offline_hand` builds a real :class:`~handctl.hands.base.Hand` whose
one actuator group is only a joint table: every I/O method raises
:class:`OfflineError`. It is what a supervisor needs (joints, limits,
policies, model, ``check``) and proves by construction that the supervisor
never touches a bus. The joint tables follow the names fixed for the hand
modules; their limits are the seeds' ranges where a seed gives one and
stated assumptions otherwise. The joint tables, policies and default models
are the shipped profiles' (``configs/<hand>.toml``, read by the hand modules),
so a supervisor tested offline sees exactly the joints a built hand has.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator, Mapping
from typing import Any

from handctl.actuator import Joint, SafeState, Sample, Setpoint
from handctl.errors import HandctlError
from handctl.hands.base import HANDS, Hand, HandProfile, load_profile, profile_path


class OfflineError(HandctlError):
    """An offline hand was asked to do I/O."""


class OfflineGroup:
    """An actuator group that is only a joint table (see the module docstring)."""

    def __init__(self, name: str, joints: tuple[Joint, ...]) -> None:
        self.name = name
        self.joints = joints

    def _no(self, what: str) -> OfflineError:
        return OfflineError(f"offline hand: {what} needs a bus")

    def verify(self) -> list[str]:
        raise self._no("verify")

    def read(self, deadline: float) -> Sample:
        raise self._no("read")

    def enable(self) -> None:
        raise self._no("enable")

    def command(self, setpoints: Mapping[str, Setpoint]) -> None:
        raise self._no("command")

    def hold(self) -> None:
        raise self._no("hold")

    def safe_stop(self) -> None:
        raise self._no("safe_stop")

    def recover(self, joint: str) -> str:
        raise self._no("recover")

    def arm_watchdog(self, timeout_s: float) -> float | None:
        raise self._no("arm_watchdog")

    def close(self) -> None:
        """Nothing to release."""


class _ProfileTables(Mapping[str, tuple[str, tuple[Joint, ...]]]):
    """hand -> (bus, joints), read from the shipped profile (``configs/<hand>.toml``)."""

    def __getitem__(self, name: str) -> tuple[str, tuple[Joint, ...]]:
        if name not in HANDS:
            raise KeyError(name)
        ((bus, joints),) = shipped_profile(name).tables.items()
        return bus, joints

    def __iter__(self) -> Iterator[str]:
        return iter(HANDS)

    def __len__(self) -> int:
        return len(HANDS)


@functools.cache
def shipped_profile(name: str) -> HandProfile:
    """The validated shipped profile of hand ``name`` (read once)."""
    return load_profile(profile_path(name))


#: hand -> (bus, joints): the joint tables of the shipped profiles (configs/<hand>.toml),
#: exactly what the hand module builds (handctl.hands.<hand>.build)
JOINT_TABLES: Mapping[str, tuple[str, tuple[Joint, ...]]] = _ProfileTables()


def offline_hand(name: str, model: Any = None, *, safe_state: SafeState | None = None,
                 loop_rate_hz: float | None = None) -> Hand:
    """A :class:`Hand` of profile ``name`` with no bus (see the module docstring).

    ``model`` defaults to the profile's mechanism model, ``safe_state`` and
    ``loop_rate_hz`` to the profile's.
    """
    if name not in JOINT_TABLES:
        raise KeyError(f"no joint table for hand {name!r}; known: {', '.join(JOINT_TABLES)}")
    profile = shipped_profile(name)
    bus, joints = JOINT_TABLES[name]
    hand = Hand({bus: OfflineGroup(bus, joints)},
                loop_rate_hz=profile.loop_rate_hz if loop_rate_hz is None else loop_rate_hz,
                safe_state=profile.safe_state if safe_state is None else safe_state,
                model=profile.model if model is None else model, profile=profile)
    hand.name = name
    return hand
