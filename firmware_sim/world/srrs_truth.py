"""The 3-RRS world's ground truth and backdoor operations (:class:`.srrs.SrrsWorld`).

Kept apart from the physics: what a test or the demo may ask the simulated world
(the object's pose, the contacts, the mechanism) and what the operator of the seed's
experiments does by hand (let go, hold the object in the bulb's socket, put a dropped
object back).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from firmware_sim.world import base

if TYPE_CHECKING:
    from firmware_sim.world.srrs import SrrsWorld


def backdoor_ops(world: SrrsWorld) -> dict[str, Any]:
    """``truth`` and ``release`` (:func:`.base.backdoor_ops`), ``catch``
    (:meth:`SrrsWorld.catch`) and ``place`` (:meth:`SrrsWorld.place_again`)."""
    ops = base.backdoor_ops(world, world.let_go)

    def catch(_request: dict[str, Any]) -> dict[str, Any]:
        """The operator takes the object where it is (until the hand has regrasped it)."""
        return {"phase": world.catch(), "t_s": world.t_s}

    def place(_request: dict[str, Any]) -> dict[str, Any]:
        """The operator puts a dropped object back where it was first placed."""
        return {"phase": world.place_again(), "t_s": world.t_s}

    ops["catch"] = catch
    ops["place"] = place
    return ops


def truth(world: SrrsWorld) -> dict[str, Any]:
    """Ground truth for the backdoor (JSON-ready); the caller holds the world's lock."""
    obj = None
    rigid = world.rigid
    if world.spec is not None and rigid is not None:
        obj = {"spec": world.spec.text, "centre_m": list(rigid.pos),
               "rotation": [list(row) for row in rigid.rotation()],
               "rotation_vector_rad": list(rigid.rotation_vector()),
               "velocity_m_s": list(rigid.vel), "phase": world.phase,
               "placement": world.placement, "mu": world.mu,
               "distance_from_o_m": math.sqrt(sum(v * v for v in rigid.pos))}
    contacts = [{"finger": i + 1, "position_m": list(world.tips[i]),
                 "force_n": list(world.forces[i]), "normal_n": pad.normal_n,
                 "tangential_n": pad.tangential_n, "slipping": pad.slipping,
                 "slip_m": pad.slip_m}
                for i, pad in enumerate(world.pads) if pad.active]
    return {"world": "srrs", "t_s": world.t_s, "object": obj, "contacts": contacts,
            "events": world.events.as_list(),
            "mechanism": {"theta1_rad": list(world.theta1), "beta_rad": list(world.beta),
                          "tips_m": [list(t) for t in world.tips]},
            "loads_nm": {str(k): v for k, v in world.loads_nm.items()},
            "realism": sorted(world.realism)}
