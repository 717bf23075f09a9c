"""The simulated Heidari gripper (seeds/001): a Maestro with MG995s and the tendon gripper world.

The Maestro is built from the profile's ``maestro`` bus (channels, device
number, baud, CRC, the serial timeout its profile declares) and serves its USB
command port on a pty; the joints ``thumb`` and ``index`` name the channels
whose servos wind the two tendons of
:class:`firmware_sim.world.tendon_gripper.TendonGripperWorld`
(docs/heidari_gripper.md).

The world is planar: its object is a cylinder seen along its axis, fixed where
the open hand advancing along +y first touches it. ``--object`` gives its
radius (``cylinder:r=...`` or ``sphere:r=...``: the section through the centre);
a box has no circular section and is refused, and so is ``mu=`` (the world's
pads are frictionless, seed eqs. 4 and 10 with μ = 0). The default object is
the 30 mm-radius cylinder at the centre line, inside the grasp range of
docs/heidari_gripper.md. In real time the tendons' tension tables are built
before READY (1-2 s), so the first closing does not hold the Maestro's replies.
The world has no realism switches and no events: it is quasi-static (the
servos' shaft angles set the finger shapes).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

from firmware_sim.backdoor import BackdoorError
from firmware_sim.devices.maestro import SimulatedMaestro
from firmware_sim.devices.maestro.backdoor import maestro_ops
from firmware_sim.devices.maestro.device import FAULT_KEYS
from firmware_sim.hands.base import HandBus, HandOptions, SimulatedHand, hand_faults
from firmware_sim.hands.profile import BusSpec, HandProfile, ProfileError
from firmware_sim.world.base import parse_realism
from firmware_sim.world.objects import ObjectSpec, ObjectSpecError, parse_object_spec
from firmware_sim.world.tendon_gripper import TendonGripperWorld
from protocols.endpoint import format_endpoint

DEFAULT_OBJECT = "cylinder:r=30mm,h=80mm"
FINGERS = ("thumb", "index")


class MaestroHandBus(HandBus):
    """The Maestro of a hand on its pty (one device: it is muted or unplugged as a whole)."""

    kind = "maestro"
    FAULTS: ClassVar[Mapping[str, str]] = {
        "mute": "mute", "unmute": "mute", "unplug": "unplug", "replug": "unplug"}

    def __init__(self, spec: BusSpec, faults: dict[str, Any], options: HandOptions) -> None:
        super().__init__(spec.name)
        s = spec.settings
        self.maestro = SimulatedMaestro(
            channels=s["channels"], device_number=s["device_number"], baud=s["baud"],
            wire_timing=options.wire_timing, faults=faults, crc=s["crc"],
            serial_timeout_10ms=round(s["serial_timeout_s"] * 100), clock=options.clock)
        self.endpoint = format_endpoint("serial", self.maestro.path, baud=s["baud"])
        self.driven: dict[int, str] = {}

    def ops(self) -> dict[str, Any]:
        return dict(maestro_ops(self.maestro, driven=self.driven))

    def mute(self, fault: str, unit: int | None) -> dict[str, Any]:
        """The controller executes commands but never answers (mute), or answers again."""
        if unit is not None:
            raise BackdoorError("a Maestro answers as one device: mute its bus, not a joint")
        self.maestro.set_faults(mute=fault == "mute")
        return {"fault": fault, "bus": self.name}

    def _set_connected(self, connected: bool) -> None:
        self.maestro.endpoint.connected = connected

    def sync(self) -> None:
        self.maestro.sync()

    def sim_time_s(self) -> float:
        return self.maestro.time_s

    def close(self) -> None:
        self.maestro.close()


def _radius_m(obj: ObjectSpec | None) -> float:
    spec = obj or parse_object_spec(DEFAULT_OBJECT)
    if spec.shape == "box":
        raise ObjectSpecError(f"object spec {spec.text!r}: the heidari world is planar (a "
                              "cylinder seen along its axis); give cylinder:r=... or sphere:r=...")
    if spec.mu is not None:
        raise ObjectSpecError(f"object spec {spec.text!r}: mu= has no effect in the heidari "
                              "world (frictionless pads, seed eqs. 4 and 10 with mu = 0)")
    return spec.radius_m


def _tabulate_closing(maestro: SimulatedMaestro, world: TendonGripperWorld,
                      channels: dict[str, int]) -> None:
    """Tabulate each tendon's tension over a quarter turn of its servo now (1-2 s of CPU).

    The world tabulates lazily along the closing path; in real time that work would
    otherwise fall into the first closing, inside the Maestro's lock, and hold its
    replies back by tens of milliseconds. A stepped clock absorbs it."""
    for finger, channel in channels.items():
        shaft = world.shaft_for_wound(finger, world.params.pulley_radius_m * math.pi / 2.0)
        load = maestro.servos[channel].load_torque_fn
        if load is not None:
            load(shaft, 0.0)


def build(profile: HandProfile, options: HandOptions, obj: ObjectSpec | None) -> SimulatedHand:
    """Serve the Heidari gripper of ``profile``."""
    parse_realism(options.realism, {}, "heidari")  # none exist: refuse any name
    radius = _radius_m(obj)
    spec = profile.bus_of_kind("maestro")
    extra = [b for b in profile.buses if b != spec.name]
    if extra:
        raise ProfileError(profile.path, f"bus.{extra[0]}",
                           f"this hand is one Maestro; the simulator has no {extra[0]!r}")
    channels = {name: profile.joint(name).unit for name in FINGERS}
    for name, ch in channels.items():
        if not 0 <= ch < spec.settings["channels"]:
            raise ProfileError(profile.path, f"joint.{name}.channel",
                               f"{ch} outside 0..{spec.settings['channels'] - 1}")
    faults = hand_faults(options.faults, profile, {spec.name: FAULT_KEYS})
    hb = MaestroHandBus(spec, faults.devices[spec.name], options)
    try:
        world = TendonGripperWorld(object_radius_m=radius).attach(
            hb.maestro, thumb_channel=channels["thumb"], index_channel=channels["index"])
        hb.driven = dict(world.channels)
        if options.clock.realtime:
            _tabulate_closing(hb.maestro, world, channels)

        def truth() -> dict[str, Any]:
            return {"world": "heidari", "t_s": hb.maestro.time_s, **world.state().as_dict()}

        hand = SimulatedHand(profile, {spec.name: hb}, world, truth, world.backdoor_ops(),
                             hb.sim_time_s, options.clock,
                             {"roles": {n: f"{n} tendon, channel {c}" for n, c in channels.items()},
                              "feedback": "none: a Maestro reports its pulse ramp, not the "
                                          "shaft (the world's truth is the backdoor's only)"})
        hand.apply_start_faults(faults)
    except BaseException:
        hb.close()
        raise
    return hand
