"""1 % dropped replies and 0.1 % corrupted bytes on the bus: the sequence survives and
no command the daemon sent is outside the profile's limits (issue 14 §4).

The simulator's own byte faults (``dxl.drop``/``dxl.corrupt`` on the Dynamixel
hands, ``maestro.drop``/``maestro.corrupt`` on heidari) act on every byte the
device sends back, so a reply loses a byte (a timeout, retried) or arrives with a
flipped bit (a checksum or CRC error, retried); the per-byte drop rate is the one
that loses 1 % of the cyclic reads' replies (``e2e_cases.lossy_spec``). A much
worse bus, 1 % of every byte lost, runs too (the ``-harsh`` cases). tum is
not here: its CAN station has no byte faults (a CAN frame with a flipped bit is
discarded by the controller's CRC and never reaches the host; the station's own
faults are per node: ``drop_status``, ``stale``), see docs/hand_sequences.md.

Every ``/hand/command`` message of the recording is checked against the limits the
daemon reports, which test_profiles_hil.py checks against the TOML.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest
from profile_rig import (
    E2E,
    LOSSY,
    LOSSY_HARSH,
    ProfileRig,
    grasp,
    outside_limits,
    release,
    start_rig,
)

pytestmark = [pytest.mark.backdoor("dynamixel"), E2E]

#: how long the hand holds on the lossy bus between grasp and release, s: 200 cycles at
#: ruth's and srrs's 200 Hz (ruth: ~600 replies, ~3 % = ~18 of them damaged)
HOLD_S = 1.0
CASES = [pytest.param((p, spec), id=p) for p, spec in LOSSY.items() if spec] + [
    pytest.param((p, spec), id=f"{p}-harsh") for p, spec in LOSSY_HARSH.items() if spec]


@pytest.fixture(scope="module", params=CASES)
def lossy(request: pytest.FixtureRequest, hil_target: Any,
          tmp_path_factory: pytest.TempPathFactory) -> Iterator[ProfileRig]:
    profile, spec = request.param
    if hil_target.is_real("dynamixel") or hil_target.is_real("maestro"):
        pytest.skip("byte faults are the simulator's")
    r = start_rig(profile, tmp_path_factory.mktemp(f"{profile}-lossy"), hil_target,
                  faults=spec, profile_window=True)
    try:
        yield r
    finally:
        r.stop()


def test_dropped_and_corrupted_bytes_are_survived_within_limits(lossy: ProfileRig) -> None:
    rig = lossy
    grasp(rig, timeout_s=60.0)
    time.sleep(HOLD_S)                   # the exposure: hold on the lossy bus
    assert rig.state() in ("holding", "fault_hold"), rig.status("supervisor")
    release(rig, timeout_s=60.0)
    assert rig.lifecycle() == "active"
    if rig.profile != "heidari":
        # the faults did happen: reads failed or came late (the daemon's bus counters);
        # heidari's host reads almost nothing back (no feedback), so there is little to lose
        buses = rig.status("buses")["buses"]
        assert any(b.get("failed_reads") or b.get("late_reads") for b in buses.values()), buses
    commands = rig.commands()
    assert commands, "nothing recorded"
    assert outside_limits(commands, rig.limits()) == []
