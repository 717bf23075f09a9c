"""The simulated 3-RRS spherical hand (seeds/002): three XM430-W350 and the 3-RRS world.

The profile's joints ``finger1``, ``finger2``, ``finger3`` turn the R1 joints of
the world's fingers 1-3 (:class:`firmware_sim.world.srrs.SrrsWorld`,
docs/world_srrs.md; fingers at azimuths 0°, 120°, 240°). Realism: ``backlash``.
"""

from __future__ import annotations

from firmware_sim.hands.base import HandOptions, SimulatedHand
from firmware_sim.hands.dynamixel import build_dynamixel_hand
from firmware_sim.hands.profile import HandProfile
from firmware_sim.world.objects import ObjectSpec
from firmware_sim.world.srrs import SrrsWorld

#: profile joints in the world's finger order
ROLES = ("finger1", "finger2", "finger3")


def build(profile: HandProfile, options: HandOptions, obj: ObjectSpec | None) -> SimulatedHand:
    """Serve the 3-RRS hand of ``profile``."""
    ids = tuple(profile.joint(joint).unit for joint in ROLES)

    def world(spec: ObjectSpec | None) -> SrrsWorld:
        return SrrsWorld(servo_ids=ids, object_spec=spec or "default", realism=options.realism)

    return build_dynamixel_hand(profile, options, obj, world,
                                {"roles": {j: f"finger {k + 1}" for k, j in enumerate(ROLES)}})
