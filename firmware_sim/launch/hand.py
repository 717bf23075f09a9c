"""``python -m firmware_sim hand --profile configs/P.toml``: every device of a hand, its world.

Example::

    python -m firmware_sim hand --profile configs/ruth.toml --object cylinder:r=20mm,h=80mm \\
        --faults dxl.drop=0.001 --realism backlash

prints one line ``READY {"dxl": "serial:/dev/pts/5?baud=1000000", "backdoor":
"unix:/tmp/handctl-sim-.../backdoor.sock"}``: an endpoint per bus of the
profile, keyed by the profile's bus name, in the one endpoint syntax
(protocols/endpoint.py), so a host is pointed at the hand by replacing each
bus's ``endpoint`` with the printed one. UART buses are ptys at the profile's
baud, CAN buses an slcan adapter on a pty, the load cell Modbus TCP on
127.0.0.1. The backdoor (owner-only Unix socket, JSON lines) gives the world's
ground truth and injects faults; ops in docs/simulated_hands.md.

``--object`` (sphere:r=30mm | cylinder:r=20mm,h=80mm | box:40x40x40mm, with
optional ``,m=0.1kg,mu=0.5``; default: the world's own), ``--faults`` (hand
keys by joint/bus name: overload, overheat, mute, stuck, unplugged; device keys
as ``BUS.KEY``: firmware_sim/hands/faults.py), ``--realism`` (the world's
switches, off by default) are checked before any port opens; a bad one is a
one-line error naming the bad part.
"""

from __future__ import annotations

import argparse

from firmware_sim.hands import HandOptions, SimulatedHand, build_hand


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the whole-hand simulator."""
    parser.add_argument("--profile", required=True,
                        help="hand profile, e.g. configs/ruth.toml (its name picks the hand)")
    parser.add_argument("--object", default=None,
                        help="object between the fingers: sphere:r=30mm, cylinder:r=20mm,h=80mm, "
                             "box:40x40x40mm (+ ,m=0.1kg,mu=0.5); default: the world's own")
    parser.add_argument("--faults", default="",
                        help="e.g. overload=tendon,unplugged=dxl,dxl.drop=0.001 "
                             "(hand keys by joint/bus name; device keys as BUS.KEY)")
    parser.add_argument("--realism", default="",
                        help="the world's realism switches, comma-separated (ruth: backlash, "
                             "y_offset; srrs: backlash)")
    parser.add_argument("--no-wire-timing", dest="wire_timing", action="store_false",
                        help="deliver bytes and frames without modelling their wire time")


def start(args: argparse.Namespace) -> SimulatedHand:
    """Build the hand of ``args.profile`` and start serving it."""
    return build_hand(args.profile, HandOptions(object_spec=args.object, faults=args.faults,
                                                realism=args.realism,
                                                wire_timing=args.wire_timing))
