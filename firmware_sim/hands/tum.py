"""The simulated TUM hydraulic hand (seeds/004): 12 drive nodes on CAN, the load cell, the world.

Built from the profile's ``can`` bus (bit rate, status rate) and ``modbus`` bus
(the load cell), and its drive joints: each joint ``f<finger>_<cylinder>``
(``f1_basic_1`` ... ``f4_middle``) names the node (``node``) whose drive moves
that cylinder of that finger of :class:`firmware_sim.world.tum.TumWorld`
(docs/world_tum.md). The nodes sit behind an slcan adapter on a pty (the host
opens it like a CANable); the load cell answers Modbus TCP on 127.0.0.1. All 12
drives press fingers, so the load cell weighs an unloaded bending bar (0 N and
its noise): it is there for the host to find; a calibration against the bar
runs on ``python -m firmware_sim hydraulic`` (the calibration rig).

Nodes, plants, load cell and world run in lock-step 1 ms ticks
(:mod:`.tum_coupling`). The world has no realism switches (the plant carries
the oil's hysteresis and the hose).

Faults by bus: ``can`` — a muted joint is a node that stops sending status
(``drop_status`` and ``drop_reference``), a stuck one keeps sending frozen data
with a frozen counter (``stale``: its firmware hung), an unplugged bus is the
CAN cable pulled at the adapter (nothing received, nothing acknowledged);
``loadcell`` — muted or unplugged: it answers nothing (the client times out).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any, ClassVar

from firmware_sim.backdoor import Backdoor, BackdoorError
from firmware_sim.clock import SteppedClock
from firmware_sim.devices.hydraulic.backdoor import station_backdoor
from firmware_sim.devices.hydraulic.station import FAULT_KEYS, HydraulicStation
from firmware_sim.hands.base import HandBus, HandOptions, SimulatedHand, delegate, hand_faults
from firmware_sim.hands.profile import BusSpec, HandProfile, JointSpec, ProfileError
from firmware_sim.hands.tum_coupling import PistonCoupling
from firmware_sim.transports.slcan_pty import SlcanPtyAdapter
from firmware_sim.world.base import parse_realism
from firmware_sim.world.objects import ObjectSpec
from firmware_sim.world.tum import CYLINDERS, TumWorld

_JOINT = re.compile(r"^f([1-9])_(" + "|".join(CYLINDERS) + r")$")
_LOADCELL = "loadcell_"


class CanHandBus(HandBus):
    """The drive nodes behind the slcan adapter."""

    kind = "can"
    FAULTS: ClassVar[Mapping[str, str]] = {
        "mute": "mute", "unmute": "mute", "stuck": "stuck", "unstick": "stuck",
        "unplug": "unplug", "replug": "unplug"}

    def __init__(self, name: str, station: HydraulicStation, adapter: SlcanPtyAdapter,
                 coupling: PistonCoupling, bitrate: int) -> None:
        super().__init__(name)
        self.station, self.adapter, self.coupling = station, adapter, coupling
        self.endpoint = f"slcan:{adapter.path}?bitrate={bitrate}"
        self.door: Backdoor = station_backdoor(station, adapter)

    def ops(self) -> dict[str, Any]:
        ops = delegate(self.door)
        ops.pop("loadcell")  # served under the load cell's own bus name
        return ops

    def _nodes(self, unit: int | None) -> list[int]:
        return sorted(self.station.nodes) if unit is None else [unit]

    def mute(self, fault: str, unit: int | None) -> dict[str, Any]:
        """Nodes that stop (mute) or resume (unmute) sending status and reference frames."""
        nodes = self._nodes(unit)
        for n in nodes:
            node = self.station.nodes[n]
            with node._lock:
                node.drop_status = node.drop_reference = fault == "mute"
        return {"fault": fault, "nodes": nodes}

    def stuck(self, fault: str, unit: int | None) -> dict[str, Any]:
        """Nodes whose firmware hangs: frozen status data and counter (``stuck``); or
        comes back (``unstick``): the node's own watchdog restarts its firmware, so it
        answers again as after a reset (disabled, the power-on watchdog setting, the
        counter from 0), not where it hung (:meth:`SimulatedDriveNode.restart`)."""
        nodes = self._nodes(unit)
        for n in nodes:
            node = self.station.nodes[n]
            if fault == "stuck":
                with node._lock:
                    node.stale = True
            elif node.stale:
                node.restart()
        return {"fault": fault, "nodes": nodes}

    def _set_connected(self, connected: bool) -> None:
        self.adapter.bus_connected = connected

    def sim_time_s(self) -> float:
        return self.coupling.sim_time_s

    def close(self) -> None:
        self.coupling.close()
        self.station.close()
        self.adapter.close()
        self.station.bus.shutdown()


class ModbusHandBus(HandBus):
    """The load cell on Modbus TCP (one device: muted or unplugged, it answers nothing)."""

    kind = "modbus"
    FAULTS: ClassVar[Mapping[str, str]] = {
        "mute": "dead", "unmute": "dead", "unplug": "unplug", "replug": "unplug"}

    def __init__(self, name: str, station: HydraulicStation, door: Backdoor) -> None:
        super().__init__(name)
        lc = station.loadcell
        assert lc is not None
        self.loadcell = lc
        self.endpoint = f"{lc.url}?unit={lc.map.device_id}"
        self._door = door
        self._muted = False

    def ops(self) -> dict[str, Any]:
        return {"faults": delegate(self._door)["loadcell"]}

    def dead(self, fault: str, unit: int | None) -> dict[str, Any]:
        """The transmitter stops answering (mute) or answers again (unmute)."""
        self._muted = fault == "mute"
        self.loadcell.faults.dead = self._muted or self.unplugged
        return {"fault": fault, "bus": self.name}

    def _set_connected(self, connected: bool) -> None:
        self.loadcell.faults.dead = self._muted or not connected


def _drive_map(profile: HandProfile, joints: list[JointSpec]) -> dict[int, tuple[int, str]]:
    """node -> (finger index 0.., cylinder) from the joint names."""
    out: dict[int, tuple[int, str]] = {}
    for j in joints:
        m = _JOINT.match(j.name)
        if m is None:
            raise ProfileError(profile.path, f"joint.{j.name}", "a TUM drive joint is named "
                               "f<finger>_<cylinder> with cylinder " + ", ".join(CYLINDERS))
        out[j.unit] = (int(m.group(1)) - 1, m.group(2))
    if sorted(out) != list(range(1, len(out) + 1)):
        raise ProfileError(profile.path, "joint", f"drive nodes must be 1..{len(out)}; "
                                                  f"the profile names {sorted(out)}")
    return out


def _split_faults(profile: HandProfile, can_bus: str, lc_bus: str | None,
                  spec: Any) -> tuple[Any, dict[str, Any]]:
    keys: dict[str, dict[str, type]] = {
        can_bus: {k: t for k, t in FAULT_KEYS.items() if not k.startswith(_LOADCELL)}}
    if lc_bus is not None:
        keys[lc_bus] = {k[len(_LOADCELL):]: t for k, t in FAULT_KEYS.items()
                        if k.startswith(_LOADCELL)}
    parsed = hand_faults(spec, profile, keys)
    station = dict(parsed.devices[can_bus])
    if lc_bus is not None:
        station.update({_LOADCELL + k: v for k, v in parsed.devices[lc_bus].items()})
    return parsed, station


def build(profile: HandProfile, options: HandOptions, obj: ObjectSpec | None) -> SimulatedHand:
    """Serve the TUM hand of ``profile``."""
    parse_realism(options.realism, {}, "tum")  # none exist: refuse any name
    can_spec: BusSpec = profile.bus_of_kind("can")
    modbus = [b for b in profile.buses.values() if b.kind == "modbus"]
    lc_bus = modbus[0].name if modbus else None
    extra = [b for b in profile.buses if b not in (can_spec.name, lc_bus)]
    if extra or len(modbus) > 1:
        raise ProfileError(profile.path, "bus", "this hand is one CAN bus and at most one "
                                                "Modbus load cell")
    drives = _drive_map(profile, profile.joints_on(can_spec.name))
    parsed, station_faults = _split_faults(profile, can_spec.name, lc_bus, options.faults)
    world = TumWorld(drive_nodes=drives, object_spec=obj or "default")
    bitrate = can_spec.settings["bitrate_bps"]
    # The nodes reach the adapter over its in-process link (no virtual channel): the same
    # wire model without a thread wake-up and a frame copy per frame (slcan_link).
    adapter = SlcanPtyAdapter(None, bitrate_bps=bitrate, wire_timing=options.wire_timing)
    node_bus = adapter.device_bus
    assert node_bus is not None
    inner = SteppedClock()
    try:
        station = HydraulicStation(node_bus, drives=len(drives),
                                   rate_hz=can_spec.settings["rate_hz"], bar_drive=0,
                                   clock=inner, faults=station_faults, loadcell=True)
    except BaseException:
        adapter.close()
        node_bus.shutdown()
        raise
    coupling = PistonCoupling(world, station.plants, inner, options.clock,
                              after_tick=node_bus.deliver_held)
    cb = CanHandBus(can_spec.name, station, adapter, coupling, bitrate)
    buses: dict[str, HandBus] = {can_spec.name: cb}
    try:
        if lc_bus is not None:
            buses[lc_bus] = ModbusHandBus(lc_bus, station, cb.door)
        hand = SimulatedHand(profile, buses, world, world.truth, world.backdoor_ops(),
                             lambda: coupling.sim_time_s, options.clock,
                             {"roles": {j.name: f"node {j.unit}: finger {drives[j.unit][0] + 1} "
                                                f"{drives[j.unit][1]}"
                                        for j in profile.joints_on(can_spec.name)},
                              "coupling": {"tick_s": 1e-3}},
                             lambda: {"max_lag_s": coupling.max_lag_s,
                                      "late_wakeups": coupling.late_wakeups})
        hand.apply_start_faults(parsed)
    except BaseException:
        cb.close()
        raise
    return hand


def coupling_of(hand: SimulatedHand) -> PistonCoupling:
    """The lock-step coupling of a TUM hand (for tools and tests: its lag figures)."""
    bus = hand.buses[hand.profile.bus_of_kind("can").name]
    if not isinstance(bus, CanHandBus):
        raise BackdoorError("not a TUM hand")
    return bus.coupling
