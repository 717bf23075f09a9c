"""Which per-profile end-to-end cases run, and on what bus: the profiles, the lossy-bus
fault specs (issue 14 §4's rates, and a harsher opt-in one), and the gates (the suite
runs them; ``HANDCTL_SKIP_PROFILES_E2E=1`` skips them; ``HANDCTL_PROFILES_E2E=1`` adds
the opt-in cases, each skipped otherwise with the bug outside these tests that fails it).
"""

from __future__ import annotations

import os

import pytest

from protocols.dynamixel.wire import fast_sync_read_reply_length, status_packet_length

PROFILES = ("ruth", "srrs", "heidari", "tum")
#: the HIL device kind of each profile's bus (``hil_rig.KINDS``) and its bus name
KIND = {"ruth": ("dynamixel", "dxl"), "srrs": ("dynamixel", "dxl"),
        "heidari": ("maestro", "maestro"), "tum": ("can", "can")}
#: the reply the daemon reads every cycle, bytes: Present Current, Velocity and Position
#: (2 + 4 + 4 = 10 bytes a servo; drivers/dynamixel/actuators.py READ_ITEMS) of three
#: servos; ruth's MX-64s answer a SYNC_READ with one status packet each (21 bytes),
#: srrs's XM430s a FAST_SYNC_READ with one combined packet (50 bytes); heidari's Maestro
#: a Get Position / Get Errors with 2 bytes. A reply with one byte missing is lost.
REPLY_BYTES = {"ruth": status_packet_length(10), "srrs": fast_sync_read_reply_length([10] * 3),
               "heidari": 2}


def per_byte(reply_rate: float, reply_bytes: int) -> float:
    """The per-byte loss probability that loses ``reply_rate`` of ``reply_bytes``-byte
    replies (a reply with one byte missing is a lost reply: the host times it out)."""
    return 1.0 - (1.0 - reply_rate) ** (1.0 / reply_bytes)


def lossy_spec(profile: str, dropped_replies: float, corrupt_bytes: float) -> str | None:
    """The simulator's byte-fault spec for ``dropped_replies`` of the cyclic reads' replies
    lost and ``corrupt_bytes`` of all reply bytes with a bit flipped. The simulator's
    ``drop`` acts per byte (firmware_sim/faults.py ByteFaults), hence :func:`per_byte`.
    None for tum: its CAN station has no byte faults (a CAN frame with a flipped bit is
    discarded by the controller's CRC and never reaches the host; the station's own
    faults are per node: ``drop_status``, ``stale``)."""
    if profile not in REPLY_BYTES:
        return None
    bus = KIND[profile][1]
    drop = per_byte(dropped_replies, REPLY_BYTES[profile])
    return f"{bus}.drop={drop:.6f},{bus}.corrupt={corrupt_bytes},{bus}.seed=7"


#: issue 14 §4's lossy bus: "1 % dropped replies and 0.1 % corrupted bytes" (per byte
#: 0.048 % dropped on ruth, 0.020 % on srrs, 0.50 % on heidari; with the flips, 3.1 % of
#: ruth's replies, 5.8 % of srrs's and 1.2 % of heidari's are damaged)
LOSSY = {p: lossy_spec(p, 0.01, 0.001) for p in PROFILES}
#: a much worse bus, 1 % of every reply *byte* lost (19 % of ruth's replies, 40 % of
#: srrs's, 2 % of heidari's; what these tests used before). It was opt-in while it
#: failed on two bugs, fixed since: the daemon's ``enable`` was not retried after a lost
#: reply (3 of 6 ruth activations faulted), and the Dynamixel fast read looped forever
#: once its due time equalled its deadline (a loaded link's grace reaches the host
#: latency; the bus thread spun at a whole core, "still reading")
LOSSY_HARSH = {p: (None if LOSSY[p] is None else
                   f"{KIND[p][1]}.drop=0.01,{KIND[p][1]}.corrupt=0.001,{KIND[p][1]}.seed=7")
               for p in PROFILES}


#: The per-profile end-to-end tests through the daemon run in the default suite
#: (docs/hand_sequences.md has their figures, the load they were measured at and why
#: they are judged as they are); ``HANDCTL_SKIP_PROFILES_E2E=1`` skips them (each
#: profile starts real processes: ~60 s of the suite on 2 cores).
SKIP_E2E = os.environ.get("HANDCTL_SKIP_PROFILES_E2E") == "1"
E2E = pytest.mark.skipif(SKIP_E2E, reason="HANDCTL_SKIP_PROFILES_E2E=1 skips the "
                         "per-profile end-to-end runs through the daemon")
#: ``HANDCTL_PROFILES_E2E=1`` also runs the opt-in cases: the ones that fail on a known
#: bug outside these tests, each skipped with its reason (test_profiles_hil.py's
#: LOAD_OPEN).
OPT_IN = os.environ.get("HANDCTL_PROFILES_E2E") == "1"


def opt_in(reason: str) -> pytest.MarkDecorator:
    """Skip unless ``HANDCTL_PROFILES_E2E=1``, with ``reason`` (a bug outside these tests)."""
    return pytest.mark.skipif(not OPT_IN, reason=f"{reason}; run with HANDCTL_PROFILES_E2E=1")


__all__ = ["E2E", "KIND", "LOSSY", "LOSSY_HARSH", "OPT_IN", "PROFILES", "REPLY_BYTES",
           "lossy_spec", "opt_in", "per_byte"]
