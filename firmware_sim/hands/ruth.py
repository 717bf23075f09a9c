"""The simulated RUTH gripper (seeds/003): three MX-64 on one bus and the RUTH world.

The profile's joints map onto the world's roles by name (:data:`ROLES`):
``palm_left`` turns the crank θ1 (motor at P1), ``palm_right`` θ2 (motor at P5),
``tendon`` winds the fingers' tendon. The world is
:class:`firmware_sim.world.ruth.RuthWorld` (docs/world_ruth.md); its realism
switches are ``backlash`` and ``y_offset``.
"""

from __future__ import annotations

from firmware_sim.hands.base import HandOptions, SimulatedHand
from firmware_sim.hands.dynamixel import build_dynamixel_hand
from firmware_sim.hands.profile import HandProfile
from firmware_sim.world.objects import ObjectSpec
from firmware_sim.world.ruth import RuthWorld

#: profile joint -> world role
ROLES = {"palm_left": "theta1", "palm_right": "theta2", "tendon": "tendon"}


def build(profile: HandProfile, options: HandOptions, obj: ObjectSpec | None) -> SimulatedHand:
    """Serve the RUTH hand of ``profile``."""
    ids = {role: profile.joint(joint).unit for joint, role in ROLES.items()}

    def world(spec: ObjectSpec | None) -> RuthWorld:
        return RuthWorld(servo_ids=ids, object_spec=spec or "default", realism=options.realism)

    return build_dynamixel_hand(profile, options, obj, world, {"roles": ROLES})
