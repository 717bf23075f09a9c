"""Whole simulated hands: every device of a hand profile on its real transport, with the
hand's world attached (``python -m firmware_sim hand --profile configs/P.toml``).

:data:`HANDS` is the registry: profile ``name`` -> module with ``build(profile, options,
object) -> SimulatedHand``; a new hand is one entry. :func:`build_hand` reads the
profile (:mod:`.profile`), checks the object spec and builds the hand.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from firmware_sim.hands.base import HandOptions, SimulatedHand
from firmware_sim.hands.profile import HandProfile, ProfileError, read_profile
from firmware_sim.world.objects import parse_object_spec

#: hand name (the profile's ``name``) -> module building it
HANDS: dict[str, str] = {
    "ruth": "firmware_sim.hands.ruth",
    "srrs": "firmware_sim.hands.srrs",
    "heidari": "firmware_sim.hands.heidari",
    "tum": "firmware_sim.hands.tum",
}


def build_hand(profile: str | Path | HandProfile,
               options: HandOptions | None = None) -> SimulatedHand:
    """Build and start the simulated hand of ``profile`` (a path or a read profile)."""
    options = options or HandOptions()
    hand = profile if isinstance(profile, HandProfile) else read_profile(profile)
    if hand.name not in HANDS:
        raise ProfileError(hand.path, "name", f"{hand.name!r}; simulated hands: "
                                              f"{', '.join(HANDS)}")
    # the object first: a bad spec is refused before any port is opened
    obj = None if options.object_spec is None else parse_object_spec(options.object_spec)
    module = importlib.import_module(HANDS[hand.name])
    built: SimulatedHand = module.build(hand, options, obj)
    return built


__all__ = ["HANDS", "HandOptions", "SimulatedHand", "build_hand"]
