"""The ``--faults`` spec of a whole hand: hand-level faults by joint or bus name, device faults
by bus prefix.

A hand is one device assembly, so it declares its keys and parses the spec
itself (:func:`firmware_sim.faults.parse_fault_spec`); each device then gets
its part as an already parsed mapping and checks it against its own keys:

* **hand-level** keys name the profile's joints or buses, ``+``-separated:
  ``overload=JOINT`` / ``overheat=JOINT`` (a servo's hardware error, latched
  until REBOOT), ``mute=JOINT|BUS`` (a unit, or a whole device, that never
  answers), ``stuck=JOINT`` (a drive node whose firmware has hung: status frames
  keep coming with frozen data and a frozen counter), ``unplugged=BUS`` (the
  cable between the host's adapter and the devices pulled);
* **device** keys are the bus's device's own keys with the bus name in front:
  ``dxl.corrupt=0.01``, ``dxl.latency_ms=2``, ``maestro.jitter_us=3``,
  ``can.noise_bar=0.05``, ``can.loadcell_exception=4`` (each device's README
  lists them).

Example: ``--faults overload=tendon,dxl.drop=0.001,dxl.seed=7``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from firmware_sim.faults import FaultSpecError, parse_fault_spec

#: hand-level keys -> what their values name
HAND_FAULT_TARGETS: dict[str, str] = {
    "overload": "joint", "overheat": "joint", "mute": "joint or bus", "stuck": "joint",
    "unplugged": "bus",
}


@dataclass(frozen=True)
class HandFaults:
    """A parsed hand spec: per-bus device mappings and the hand-level faults to apply."""

    devices: dict[str, dict[str, Any]]
    #: (fault, target kind "joint"/"bus", name), in spec order
    hand: tuple[tuple[str, str, str], ...]


def parse_hand_faults(spec: str | Mapping[str, Any] | None,
                      device_keys: Mapping[str, Mapping[str, type]],
                      joints: Iterable[str]) -> HandFaults:
    """Parse ``spec`` against the buses' device keys (``{bus: FAULT_KEYS}``) and joint names."""
    joint_names = tuple(joints)
    allowed: dict[str, type] = {key: str for key in HAND_FAULT_TARGETS}
    for bus, keys in device_keys.items():
        allowed.update({f"{bus}.{key}": kind for key, kind in keys.items()})
    if spec is None or isinstance(spec, str):
        parsed = parse_fault_spec(spec, allowed)
    else:
        unknown = sorted(set(spec) - set(allowed))
        if unknown:
            raise FaultSpecError(f"unknown fault(s) {', '.join(map(repr, unknown))}; allowed: "
                                 f"{', '.join(sorted(allowed))}")
        parsed = dict(spec)
    devices: dict[str, dict[str, Any]] = {bus: {} for bus in device_keys}
    hand: list[tuple[str, str, str]] = []
    for key, value in parsed.items():
        bus, dot, device_key = key.partition(".")
        if dot:
            devices[bus][device_key] = value
            continue
        for name in (n.strip() for n in str(value).replace("/", "+").split("+")):
            if not name:
                continue
            hand.append((key, _target(key, name, joint_names, tuple(device_keys)), name))
    return HandFaults(devices, tuple(hand))


def _target(key: str, name: str, joints: tuple[str, ...], buses: tuple[str, ...]) -> str:
    wants = HAND_FAULT_TARGETS[key]
    if "joint" in wants and name in joints:
        return "joint"
    if "bus" in wants and name in buses:
        return "bus"
    names = [*(joints if "joint" in wants else ()), *(buses if "bus" in wants else ())]
    raise FaultSpecError(f"fault {key}={name!r}: not a {wants} of this hand; "
                         f"allowed: {', '.join(names)}")
