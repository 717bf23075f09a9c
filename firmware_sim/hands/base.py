"""A whole simulated hand: its buses (each a device on its real transport), its world, one
backdoor.

:class:`HandBus` is one bus of the profile as the simulator serves it: the
endpoint a host opens, the device's own backdoor operations, and the
hand-level faults that make sense on it (each bus kind declares its table,
:attr:`HandBus.FAULTS`; nothing above a bus special-cases a kind).
:class:`SimulatedHand` joins the buses and the world and builds the backdoor:

* ``BUS.OP`` — every device operation, prefixed by the profile's bus name
  (``dxl.servos``, ``dxl.inject``, ``maestro.state``, ``can.truth`` ...);
* ``world.OP`` — the world's own operations (``world.truth``, ``world.release``;
  heidari: ``world.gripper``, ``world.place_object``);
* hand-level: ``hand`` (what is served), ``truth`` (the world's ground truth),
  ``fault`` (inject or clear a fault by joint or bus name), ``faults`` (the
  hand-level faults in force), ``stats`` (simulated time against wall and CPU
  time: the real-time factor).

The ops are listed with their parameters in docs/simulated_hands.md.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from firmware_sim.backdoor import Backdoor, BackdoorError, Operation
from firmware_sim.clock import REAL_TIME, Clock
from firmware_sim.hands.faults import HAND_FAULT_TARGETS, HandFaults, parse_hand_faults
from firmware_sim.hands.profile import HandProfile

#: hand-level fault name -> the fault that clears it
CLEARS = {"mute": "unmute", "stuck": "unstick", "unplug": "replug"}
#: what a spec key of :mod:`.faults` does at start
START_FAULTS = {"overload": "overload", "overheat": "overheat", "mute": "mute",
                "stuck": "stuck", "unplugged": "unplug"}


@dataclass(frozen=True)
class HandOptions:
    """How to build a hand: object (spec string, None = the world's default), faults,
    realism switches, wire timing, and the clock every device and the world follow."""

    object_spec: str | None = None
    faults: str | Mapping[str, Any] | None = None
    realism: str | Iterable[str] | None = None
    wire_timing: bool = True
    clock: Clock = REAL_TIME


class HandBus:
    """One bus of a hand (subclasses per bus kind; see the module docstring).

    ``FAULTS`` maps the hand-level faults this bus supports to the method that
    applies them; each method takes the joint's unit (servo ID, channel, node)
    or None for the whole bus, and returns what it did.
    """

    kind: ClassVar[str] = ""
    FAULTS: ClassVar[Mapping[str, str]] = {}

    def __init__(self, name: str) -> None:
        self.name = name
        self.endpoint = ""
        self.unplugged = False

    def ops(self) -> dict[str, Operation]:
        """The device's own backdoor operations (unprefixed)."""
        return {}

    def inject(self, fault: str, unit: int | None) -> dict[str, Any]:
        """Apply hand-level ``fault`` to ``unit`` (None: the whole bus)."""
        method = self.FAULTS.get(fault)
        if method is None:
            raise BackdoorError(f"fault {fault!r} is not possible on the {self.kind} bus "
                                f"{self.name!r}; possible: {', '.join(sorted(self.FAULTS))}")
        result: dict[str, Any] = getattr(self, method)(fault, unit)
        return result

    def unplug(self, fault: str, unit: int | None) -> dict[str, Any]:
        """Pull (``unplug``) or put back (``replug``) the bus cable."""
        if unit is not None:
            raise BackdoorError(f"{fault} acts on a whole bus: give 'bus', not a joint")
        self.unplugged = fault == "unplug"
        self._set_connected(not self.unplugged)
        return {"bus": self.name, "unplugged": self.unplugged}

    def _set_connected(self, connected: bool) -> None:
        raise NotImplementedError

    def sync(self) -> None:
        """Bring devices that advance lazily up to their clock (before reading times)."""

    def sim_time_s(self) -> float:
        """Simulated time the bus's devices have reached, s."""
        return 0.0

    def close(self) -> None:
        """Stop serving."""


def delegate(door: Backdoor) -> dict[str, Operation]:
    """The operations of ``door`` as a table another Backdoor can extend with (prefixed)."""
    docs = door.handle({"op": "ops"})["ops"]

    def make(name: str) -> Operation:
        def op(request: dict[str, Any]) -> dict[str, Any]:
            return door.call(name, **{k: v for k, v in request.items() if k != "op"})
        op.__doc__ = docs.get(name, "")
        return op

    return {name: make(name) for name in door.names}


@dataclass
class SimulatedHand:
    """A running hand: ``endpoints`` (bus name -> endpoint), ``backdoor``, ``close()``.

    ``world`` is the world object; ``truth`` its ground truth as a JSON-ready
    dict; ``world_ops`` its backdoor operations; ``describe`` what the hand module
    adds to the ``hand`` op (e.g. how joints map onto the world's roles).
    """

    profile: HandProfile
    buses: dict[str, HandBus]
    world: Any
    truth: Callable[[], dict[str, Any]]
    world_ops: Mapping[str, Operation]
    world_time_s: Callable[[], float]
    clock: Clock = REAL_TIME
    describe: dict[str, Any] = field(default_factory=dict)
    #: more figures for the ``stats`` op (e.g. how far a coupling fell behind)
    more_stats: Callable[[], dict[str, Any]] | None = None
    closers: list[Callable[[], None]] = field(default_factory=list)
    endpoints: dict[str, Any] = field(init=False)
    backdoor: Backdoor = field(init=False)

    def __post_init__(self) -> None:
        self.endpoints = {name: bus.endpoint for name, bus in self.buses.items()}
        self._t0_wall = time.monotonic()
        self._t0_cpu = time.process_time()
        self._t0_sim = self.world_time_s()
        self._active: dict[tuple[str, str], dict[str, Any]] = {}
        door = Backdoor()
        for name, bus in self.buses.items():
            door.extend(bus.ops(), prefix=name)
        door.extend(self.world_ops, prefix="world")
        door.extend({"hand": self._op_hand, "truth": self._op_truth, "fault": self._op_fault,
                     "faults": self._op_faults, "stats": self._op_stats})
        self.backdoor = door

    @property
    def name(self) -> str:
        """The hand (ruth, srrs, heidari, tum)."""
        return self.profile.name

    # -- faults ----------------------------------------------------------------------------
    def apply_start_faults(self, parsed: HandFaults) -> None:
        """Apply the hand-level part of a parsed ``--faults`` spec."""
        for key, target, name in parsed.hand:
            self.inject(START_FAULTS[key], **{target: name})

    def inject(self, fault: str, *, joint: str | None = None,
               bus: str | None = None) -> dict[str, Any]:
        """Apply a hand-level fault to a joint (its unit) or to a whole bus."""
        if (joint is None) == (bus is None):
            raise BackdoorError("give exactly one of 'joint' (a profile joint) or 'bus'")
        if joint is not None:
            spec = self.profile.joints.get(joint)
            if spec is None:
                raise BackdoorError(f"no joint {joint!r}; joints: "
                                    f"{', '.join(self.profile.joints)}")
            target, unit = self.buses[spec.bus], spec.unit
        else:
            if bus not in self.buses:
                raise BackdoorError(f"no bus {bus!r}; buses: {', '.join(self.buses)}")
            target, unit = self.buses[str(bus)], None
        result = target.inject(fault, unit)
        where = (joint or bus, fault)
        base = next((f for f, c in CLEARS.items() if c == fault), None)
        if base is not None:
            self._active.pop((str(where[0]), base), None)
        else:
            self._active[(str(where[0]), fault)] = {"fault": fault, "joint": joint, "bus": bus}
        return result

    # -- backdoor ops ----------------------------------------------------------------------
    def _op_hand(self, request: dict[str, Any]) -> dict[str, Any]:
        """The hand: profile, buses and their endpoints, joints and their units, world."""
        joints = {j.name: {"bus": j.bus, "unit": j.unit, "model": j.model, "mode": j.mode}
                  for j in self.profile.joints.values()}
        return {"hand": self.name, "profile": self.profile.path,
                "loop_rate_hz": self.profile.loop_rate_hz,
                "buses": {n: {"kind": b.kind, "endpoint": b.endpoint,
                              "faults": sorted(b.FAULTS)} for n, b in self.buses.items()},
                "joints": joints, "realtime": self.clock.realtime, **self.describe}

    def _op_truth(self, request: dict[str, Any]) -> dict[str, Any]:
        """The world's ground truth: object pose, contacts and forces, events (slip, drop)."""
        return {"truth": self.truth()}

    def _op_fault(self, request: dict[str, Any]) -> dict[str, Any]:
        """Inject or clear a fault: fault + joint or bus (see docs/simulated_hands.md)."""
        fault = request.get("fault")
        if not isinstance(fault, str):
            known = sorted({*START_FAULTS.values(), *CLEARS.values()})
            raise BackdoorError(f"'fault' must be one of {', '.join(known)}; got {fault!r}")
        return self.inject(fault, joint=request.get("joint"), bus=request.get("bus"))

    def _op_faults(self, request: dict[str, Any]) -> dict[str, Any]:
        """The hand-level faults in force (injected and not cleared)."""
        return {"faults": list(self._active.values()),
                "unplugged": [n for n, b in self.buses.items() if b.unplugged]}

    def _op_stats(self, request: dict[str, Any]) -> dict[str, Any]:
        """Wall, simulated and CPU time since start: real-time factor and CPU load."""
        for bus in self.buses.values():
            bus.sync()
        wall = time.monotonic() - self._t0_wall
        cpu = time.process_time() - self._t0_cpu
        sim = self.world_time_s() - self._t0_sim
        return {"wall_s": wall, "sim_s": sim, "cpu_s": cpu,
                "sim_per_wall": sim / wall if wall > 0 else None,
                "cpu_per_wall": cpu / wall if wall > 0 else None,
                "buses": {n: b.sim_time_s() for n, b in self.buses.items()},
                **(self.more_stats() if self.more_stats is not None else {})}

    # -- lifecycle -------------------------------------------------------------------------
    def close(self) -> None:
        """Stop every device (idempotent)."""
        while self.closers:
            with contextlib.suppress(Exception):
                self.closers.pop()()
        for bus in self.buses.values():
            with contextlib.suppress(Exception):
                bus.close()
        self.buses = {}

    def __enter__(self) -> SimulatedHand:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def hand_faults(spec: str | Mapping[str, Any] | None, profile: HandProfile,
                device_keys: Mapping[str, Mapping[str, type]]) -> HandFaults:
    """Parse a hand's ``--faults`` (:mod:`.faults`) for its buses' device keys."""
    return parse_hand_faults(spec, device_keys, profile.joints)


__all__ = ["HAND_FAULT_TARGETS", "HandBus", "HandOptions", "SimulatedHand", "delegate",
           "hand_faults"]
