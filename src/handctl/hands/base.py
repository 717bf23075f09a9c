"""The one interface the supervisor and the daemon see of a hand: :class:`Hand`.

A hand is a set of actuator groups (one :class:`~handctl.actuator.Actuators`
per bus: a Dynamixel bus, a Maestro, a CAN bus of drive nodes), a joint table
merged from them, and a mechanism model of its own (the RUTH five-bar and
manipulation map, the 3-RRS inverse kinematics, the TUM finger linkage and
force distribution, the Heidari tendon model). Nothing above this class
special-cases a bus:

* :meth:`Hand.read` reads every group by the deadline and merges the samples
  into one :class:`HandState` in the hand's joint order; a group that fails
  (its bus gone, or any device error escaping its read) contributes NaN and a
  :class:`~handctl.actuator.Fault`, the others still read.
  ``HandState.feedback`` is False for a hand whose joints have no feedback
  at all (the Heidari gripper on its Maestro): its state says so, it does
  not pretend.
* :meth:`Hand.command` checks *every* setpoint against its joint's limits
  before *any* group sends (a command split over two buses is refused whole
  or sent whole), then hands each group its part.
* ``enable``/``hold``/``safe_stop``/``arm_watchdog``/``verify``/``close`` go
  to every group; ``recover(joint)`` to the joint's group.

Per-hand modules (``handctl.hands.ruth``, ``.srrs``, ``.tum``, ``.heidari``)
load their profile (:class:`HandProfile`: the validated file, the mechanism
model configured from it, the joint table it describes) and build a
:class:`Hand` subclass whose ``model`` carries the mechanism;
:data:`HANDS` finds them by profile name. In a hand's joint table a joint's
``bus`` is the profile's bus name (``"dxl"``, ``"maestro"``, ``"can"``), the
same name a simulator's READY line keys its endpoints by.
"""

from __future__ import annotations

import importlib
import time
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from handctl.actuator import (
    Actuators,
    Fault,
    FaultKind,
    FloatArray,
    Joint,
    SafeState,
    Sample,
    Setpoint,
    check_setpoints,
)
from handctl.errors import (
    ConfigError,
    CorruptDataError,
    DeviceError,
    DeviceStatusError,
    DeviceTimeout,
    HandctlError,
    HardwareFault,
    LimitError,
    StaleDataError,
    TransportError,
)
from handctl.hands.profile import CommonProfile, feedback_age_s

#: profile name -> module with ``load_profile(path)`` and ``build(profile, endpoints)``
HANDS: dict[str, str] = {
    "ruth": "handctl.hands.ruth",
    "srrs": "handctl.hands.srrs",
    "heidari": "handctl.hands.heidari",
    "tum": "handctl.hands.tum",
}

#: where the shipped profiles live (``configs/<name>.toml``)
CONFIGS = Path(__file__).resolve().parents[3] / "configs"


@dataclass(frozen=True)
class HandState:
    """One merged read of the whole hand (hand joint order)."""

    t_s: float
    sample: Sample
    #: False when no joint of this hand has position feedback (open-loop hand)
    feedback: bool
    #: hand-specific derived quantities (e.g. ``"palm_pose_mm"``, ``"finger_force_n"``)
    estimates: dict[str, Any] = field(default_factory=dict)

    @property
    def faults(self) -> tuple[Fault, ...]:
        """Every unit's problem in this read."""
        return self.sample.faults

    @property
    def joints(self) -> tuple[str, ...]:
        """Joint names, in array order."""
        return self.sample.joints


@dataclass(frozen=True)
class HandProfile:
    """A validated hand profile: the file, its mechanism model, its joint table.

    ``file`` is the decoded TOML (the hand's own schema, a :class:`CommonProfile`
    with its sections), ``model`` the mechanism model configured from it (what
    :class:`Hand.model` carries), ``tables`` bus name -> the joints on it in the
    hand's order (the :class:`Joint` values the built hand will have; pure:
    nothing was opened). Hand modules subclass it with their own accessors.
    """

    path: str
    file: CommonProfile
    model: Any
    tables: dict[str, tuple[Joint, ...]]

    @property
    def name(self) -> str:
        """The hand (``ruth``, ``srrs``, ``heidari``, ``tum``)."""
        return self.file.name

    @property
    def loop_rate_hz(self) -> float:
        """The daemon's control rate, Hz."""
        return self.file.loop_rate_hz

    @property
    def safe_state(self) -> SafeState:
        """``hold`` or ``torque_off``."""
        return self.file.safe_state

    @property
    def max_feedback_age_s(self) -> float:
        """Oldest feedback acted on, s (the profile's, or three loop periods)."""
        return feedback_age_s(self.file)

    @property
    def joints(self) -> tuple[Joint, ...]:
        """Every joint of the hand, in the hand's order."""
        return tuple(j for joints in self.tables.values() for j in joints)

    @property
    def endpoints(self) -> dict[str, str]:
        """The profile's endpoint of each bus (before any substitution)."""
        return {name: bus.endpoint for name, bus in self.file.bus.items()}


class HandModule(Protocol):
    """What a per-hand module provides."""

    def load_profile(self, path: str | Path) -> HandProfile: ...
    def profile_from_data(self, path: str | Path, data: dict[str, Any]) -> HandProfile: ...
    def build(self, profile: Any, endpoints: Mapping[str, str] | None = None) -> Hand: ...


class Hand:
    """A whole hand: actuator groups, the merged joint table, and its mechanism model.

    ``groups`` maps bus name -> actuator group. ``safe_state`` is the
    profile's policy (``"hold"`` or ``"torque_off"``); ``loop_rate_hz`` the
    control rate it was designed for. Subclasses add the mechanism
    (``model``) and :meth:`estimate` (derived quantities per read).
    """

    name = "hand"

    def __init__(self, groups: Mapping[str, Actuators], *, loop_rate_hz: float,
                 safe_state: SafeState, profile: Any = None, model: Any = None,
                 endpoints: Mapping[str, str] | None = None) -> None:
        if not groups:
            raise ValueError("a hand needs at least one actuator group")
        self.groups: dict[str, Actuators] = dict(groups)
        self.loop_rate_hz = loop_rate_hz
        self.safe_state: SafeState = safe_state
        self.profile = profile
        self.model = model
        #: bus name -> the endpoint it was opened at
        self.endpoints: dict[str, str] = dict(endpoints or {})
        joints: list[Joint] = []
        self._group_of: dict[str, str] = {}
        for bus, group in self.groups.items():
            for joint in group.joints:
                if joint.name in self._group_of:
                    raise ValueError(f"joint {joint.name!r} is on two buses "
                                     f"({self._group_of[joint.name]}, {bus})")
                self._group_of[joint.name] = bus
                # the hand names a joint's bus as its profile does (adapters name the port)
                joints.append(replace(joint, bus=bus))
        self.joints: tuple[Joint, ...] = tuple(joints)
        self.joint_names: tuple[str, ...] = tuple(j.name for j in joints)
        self._joint_map = {j.name: j for j in joints}
        self.feedback = any(j.feedback for j in joints)

    # -- description -------------------------------------------------------------------
    def joint(self, name: str) -> Joint:
        """The joint called ``name`` (KeyError naming the known joints)."""
        try:
            return self._joint_map[name]
        except KeyError:
            raise KeyError(f"hand {self.name} has no joint {name!r}; joints: "
                           f"{', '.join(self.joint_names)}") from None

    def bus_of(self, joint: str) -> str:
        """Name of the bus ``joint`` is on."""
        self.joint(joint)
        return self._group_of[joint]

    def describe(self) -> dict[str, Any]:
        """Joints, units, limits, buses and policies as plain data (API ``status``)."""
        return {
            "hand": self.name,
            "endpoints": dict(self.endpoints),
            "loop_rate_hz": self.loop_rate_hz,
            "safe_state": self.safe_state,
            "feedback": self.feedback,
            "joints": [
                {"name": j.name, "bus": self._group_of[j.name], "unit": j.unit,
                 "lower": j.lower, "upper": j.upper, "feedback": j.feedback,
                 "effort_unit": j.effort_unit, "effort_limit": j.effort_limit,
                 "velocity_limit": j.velocity_limit, "device_unit": j.unit_name}
                for j in self.joints],
        }

    # -- state ----------------------------------------------------------------------------
    def read(self, deadline: float) -> HandState:
        """Read every group by ``deadline`` and merge (see the module docstring)."""
        samples = {}
        for bus, group in self.groups.items():
            try:
                samples[bus] = group.read(deadline)
            except (TransportError, DeviceError) as exc:
                # The bus is gone, or the group could not read at all (a unit silent
                # before its model was learnt): its joints read nothing, the others still do.
                samples[bus] = Sample.empty(time.monotonic(), [j.name for j in group.joints],
                                            [Fault(None, _fault_kind(exc), f"{bus}: {exc}",
                                                   _recoverable(exc))])
        return self.merge(samples)

    def merge(self, samples: Mapping[str, Sample]) -> HandState:
        """One :class:`HandState` from each group's sample (the daemon reads buses in
        their own threads and merges here)."""
        n = len(self.joints)
        arrays = {k: np.full(n, np.nan) for k in ("position", "velocity", "effort", "stamp_s")}
        extra: dict[str, FloatArray] = {}
        faults: list[Fault] = []
        t_s = 0.0
        index = {name: i for i, name in enumerate(self.joint_names)}
        for sample in samples.values():
            t_s = max(t_s, sample.t_s)
            rows = [index[name] for name in sample.joints]
            for key, arr in arrays.items():
                arr[rows] = getattr(sample, key)
            for key, values in sample.extra.items():
                extra.setdefault(key, np.full(n, np.nan))[rows] = values
            faults.extend(sample.faults)
        merged = Sample(t_s, self.joint_names, arrays["position"], arrays["velocity"],
                        arrays["effort"], arrays["stamp_s"], tuple(faults), extra)
        return HandState(t_s, merged, self.feedback, self.estimate(merged))

    def estimate(self, sample: Sample) -> dict[str, Any]:
        """Hand-specific derived quantities of a sample (subclasses override)."""
        return {}

    # -- commands --------------------------------------------------------------------------
    def check(self, setpoints: Mapping[str, Setpoint]) -> None:
        """Every limit check of :meth:`command`, without sending (LimitError on the first)."""
        for name in setpoints:
            if name not in self._joint_map:
                raise LimitError(f"unknown joint {name!r}; joints: "
                                 f"{', '.join(self.joint_names)}", device=f"hand {self.name}",
                                 unit=name)
        check_setpoints(self._joint_map, setpoints, f"hand {self.name}")

    def command(self, setpoints: Mapping[str, Setpoint]) -> None:
        """Check all setpoints, then send each group its part."""
        self.check(setpoints)
        parts: dict[str, dict[str, Setpoint]] = {}
        for name, sp in setpoints.items():
            parts.setdefault(self._group_of[name], {})[name] = sp
        for bus, part in parts.items():
            self.groups[bus].command(part)

    def enable(self) -> None:
        """Power every joint, holding where it is."""
        for group in self.groups.values():
            group.enable()

    def hold(self) -> None:
        """Every joint holds its present position."""
        for group in self.groups.values():
            group.hold()

    def safe_stop(self) -> list[str]:
        """Every group to its safe state; returns the failures (one line each), if any.

        A failing group does not stop the others from reaching theirs.
        """
        problems = []
        for bus, group in self.groups.items():
            try:
                group.safe_stop()
            except Exception as exc:  # every group must get its chance to stop
                problems.append(f"{bus}: {exc}")
        return problems

    def recover(self, joint: str) -> str:
        """Recover the unit behind ``joint`` after a recoverable hardware fault."""
        return self.groups[self.bus_of(joint)].recover(joint)

    def arm_watchdog(self, timeout_s: float) -> dict[str, float | None]:
        """Arm every group's device-side deadman; the timeout each accepted (None: none)."""
        return {bus: group.arm_watchdog(timeout_s) for bus, group in self.groups.items()}

    def verify(self) -> list[str]:
        """Every group's problems against the profile (empty: all present and right)."""
        problems: list[str] = []
        for bus, group in self.groups.items():
            problems.extend(f"{bus}: {p}" for p in group.verify())
        return problems

    def close(self) -> None:
        """Release every bus."""
        for group in self.groups.values():
            group.close()

    def __enter__(self) -> Hand:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _fault_kind(exc: HandctlError) -> FaultKind:
    kinds: tuple[tuple[type[HandctlError], FaultKind], ...] = (
        (TransportError, "transport"), (StaleDataError, "stale"), (DeviceTimeout, "timeout"),
        (CorruptDataError, "corrupt"), (HardwareFault, "hardware"),
        (DeviceStatusError, "status"), (LimitError, "limit"))
    return next((k for cls, k in kinds if isinstance(exc, cls)), "status")


def _recoverable(exc: HandctlError) -> bool:
    return not isinstance(exc, HardwareFault) or exc.recoverable


def hand_module(name: str) -> HandModule:
    """The module of hand profile ``name`` (ConfigError naming the known hands)."""
    module = HANDS.get(name)
    if module is None:
        raise ConfigError(name, "name", f"unknown hand {name!r}; known: {', '.join(HANDS)}")
    loaded: HandModule = importlib.import_module(module)
    return loaded


def profile_path(name_or_path: str) -> Path:
    """``ruth`` -> ``configs/ruth.toml``; a path is returned as it is."""
    if name_or_path in HANDS:
        return CONFIGS / f"{name_or_path}.toml"
    return Path(name_or_path)


def substitute(endpoints: Mapping[str, str] | None, bus: str, default: str) -> str:
    """The endpoint for ``bus``: from ``endpoints`` (a simulator's READY line) or the profile."""
    if endpoints and bus in endpoints:
        return endpoints[bus]
    return default


def load_profile(name_or_path: str | Path) -> HandProfile:
    """Any hand's profile: ``ruth`` or a path; its ``name`` picks the hand module."""
    from handctl.config import load_toml

    path = profile_path(str(name_or_path))
    data = load_toml(path)
    name = data.get("name")
    if not isinstance(name, str):
        raise ConfigError(str(path), "name", f"{name!r}: a hand profile names its hand "
                          f"({', '.join(HANDS)})")
    return hand_module(name).profile_from_data(path, data)


def check_profile_text(path: str | Path, text: str) -> HandProfile:
    """Validate hand-profile text before it is written to ``path`` (errors name ``path``)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), "", f"not valid TOML: {exc}") from None
    name = data.get("name")
    if not isinstance(name, str):
        raise ConfigError(str(path), "name", f"{name!r}: a hand profile names its hand "
                          f"({', '.join(HANDS)})")
    return hand_module(name).profile_from_data(path, data)
