"""The TUM hold's dead band (supervisor/tum_hold.py): a drive at its force stands still."""

from __future__ import annotations

import numpy as np
import pytest

from handctl.actuator import Setpoint
from handctl.hands.tum_model import DRIVES
from handctl.supervisor.tum_hold import ForceHold

SET = np.linspace(10.0, 21.0, len(DRIVES))


def _kinds(sps: dict[str, Setpoint]) -> list[str]:
    return ["still" if sp.velocity == 0.0 and sp.effort is None else "force"
            for sp in (sps[d] for d in DRIVES)]


def test_force_control_until_the_band_then_still_until_the_error_leaves_the_wider_band():
    hold = ForceHold(DRIVES, 0.3, 1.0)
    est = SET + 2.0
    assert _kinds(hold.setpoints(SET, est)) == ["force"] * 12
    est[0] = SET[0] + 0.2                       # drive 0 reached its force
    sps = hold.setpoints(SET, est)
    assert _kinds(sps)[:2] == ["still", "force"]
    assert sps[DRIVES[1]].effort == pytest.approx(SET[1])
    for off in (0.6, -0.9, 1.0):                # inside the hysteresis: stays still
        est[0] = SET[0] + off
        assert _kinds(hold.setpoints(SET, est))[0] == "still"
    est[0] = SET[0] - 1.2                       # left it: force control again
    assert _kinds(hold.setpoints(SET, est))[0] == "force"
    est[0] = SET[0] - 0.6                       # not yet back inside the rest band
    assert _kinds(hold.setpoints(SET, est))[0] == "force"


def test_a_missing_estimate_keeps_the_drives_mode_and_reset_restarts_force_control():
    hold = ForceHold(DRIVES, 0.3, 1.0)
    est = SET.copy()
    assert _kinds(hold.setpoints(SET, est)) == ["still"] * 12
    est[3] = np.nan
    est[4] = SET[4] + 5.0
    kinds = _kinds(hold.setpoints(SET, est))
    assert kinds[3] == "still" and kinds[4] == "force"
    assert hold.as_dict()["resting"] == [d for i, d in enumerate(DRIVES) if i != 4]
    hold.reset()
    est[:] = SET + 0.5
    assert _kinds(hold.setpoints(SET, est)) == ["force"] * 12


@pytest.mark.parametrize("bands", [(1.0, 1.0), (-0.1, 1.0), (0.5, 0.2)])
def test_the_bands_must_be_ordered(bands):
    with pytest.raises(ValueError, match="bands"):
        ForceHold(DRIVES, *bands)
