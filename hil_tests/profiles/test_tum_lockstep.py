"""The TUM sequence (seed 004 Fig. 6.10) against the simulated world in lock-step.

Lock-step (:mod:`lockstep`): the real ``TumHand`` over the slcan pty, the real
``TumSupervisor``, the world and its twelve drive plants on a stepped clock; the
ground truth (contacts, object pose) from the simulator's backdoor. What each
test pins down was broken before (docs/hand_sequences.md, the tum part): the
curl ran into the object, the force estimates reported contacts the world did
not have, and the move was refused or let the object go.
"""

from __future__ import annotations

import numpy as np
import pytest
from lockstep import Lockstep

from handctl.errors import HardwareFault

pytestmark = pytest.mark.backdoor("can")

#: the commanded move: 2 mm towards the palm (up: the palm faces down, gravity is +z)
MOVE_MM = np.array([0.0, 0.0, -2.0])
#: the achieved move along z lies between these (mm): within 0.5 mm of the command.
#: Measured -1.69 to -1.85 mm (10 runs), the same 1.5 s later: the move ends when the
#: fingertips (oil-model x_F through the finger kinematics) measure the 2 mm, the object
#: lags the tips by ~0.2 mm on its tangential pads. Was -0.4 to -1.5 mm: the move ended on
#: a piston tolerance 12x too coarse at the tips, its first step pressed the tips 1 mm
#: further in, and the force distribution's gravity pointed towards the palm, so the hold
#: pushed the object down and let it drift (docs/hand_sequences.md, the tum part).
MOVE_RANGE_MM = (-2.5, -1.5)
#: sideways the object stays within this of where it was (measured 0.06-0.62 mm over 10
#: runs; was 0.1-1.73 mm, 2 mm allowed, while the hold let the object drift)
SIDEWAYS_MM = 1.0
#: in the second after that the held object moves less than this (mm; measured <= 0.01)
DRIFT_MM = 0.2
#: the world's operator lets go of the object once all 12 pistons have been still for
#: 0.3 s: the hold must come to rest within this of world time after it starts. Measured
#: 0.50-1.4 s over 30 runs with the hold's dead band (supervisor/tum_hold.py); before it,
#: the force law hunted against the seals' stiction and the let-go came 0.5-7.9 s after
#: the hold started (13 runs), so the tests took the support away through the backdoor.
LET_GO_S = 2.5


def _fingers(truth: dict) -> set[int]:
    return {int(c["finger"]) for c in truth["contacts"]}


def _grasp(rig: Lockstep) -> None:
    rig.step()
    rig.step()
    rig.supervisor.request("grasp", {})
    rig.run_until(lambda: rig.state() in ("holding", "vertical_opening", "opening"), 10.0)
    assert rig.state() == "holding", rig.supervisor.status()["status"]


def _let_go(rig: Lockstep) -> None:
    """The hold comes to rest and the world's operator lets go by itself (every piston
    still for 0.3 s), within :data:`LET_GO_S` of the hold; then 0.3 s for the support to
    fade (0.2 s) and the object to settle on the pads."""
    t0 = rig.truth()["t_s"]
    rig.run_until(lambda: not rig.truth()["object"]["supported"], LET_GO_S)
    let_go = next(e for e in rig.truth()["events"] if e["kind"] == "let_go")
    assert let_go["t_s"] - t0 <= LET_GO_S and rig.state() == "holding", let_go
    for _ in range(round(0.3 / rig.period_s)):
        rig.step()


def test_the_grasp_pattern_holds_moves_and_releases_the_seeds_cuboid(tum: Lockstep) -> None:
    """position -> curl -> vertical closing -> check -> hold -> move 2 mm -> hold -> open,
    with the object held by all four fingertips throughout and where it was moved to."""
    _grasp(tum)
    assert tum.states[-5:] == ["positioning", "closing", "vertical_closing", "checking",
                               "holding"]
    # the hold comes to rest and the world lets go: only the fingers hold the object
    _let_go(tum)
    before = tum.truth()
    assert _fingers(before) == {1, 2, 3, 4} and not before["object"]["dropped"]
    reply = tum.supervisor.request("move_to", {"offset_mm": MOVE_MM.tolist()})
    assert reply["steps"] == 4
    tum.step()
    assert tum.state() == "manipulating"
    tum.run_until(lambda: tum.state() != "manipulating", 3.0)
    assert tum.state() == "holding", tum.supervisor.status()["status"]
    for _ in range(round(0.5 / tum.period_s)):   # holding at the new place
        tum.step()
    assert tum.state() == "holding", tum.supervisor.status()["status"]
    after = tum.truth()
    assert _fingers(after) == {1, 2, 3, 4} and not after["object"]["dropped"]
    moved = (np.array(after["object"]["position_m"])
             - np.array(before["object"]["position_m"])) * 1e3
    assert MOVE_RANGE_MM[0] < moved[2] < MOVE_RANGE_MM[1], moved
    assert np.linalg.norm(moved[:2]) < SIDEWAYS_MM, moved
    # the hold keeps it there: a second later it has not drifted (it sank 0.1-0.3 mm and
    # slid up to 1.5 mm sideways in that second while the distribution's gravity pointed
    # towards the palm and the fingers pushed the object down; now <= 0.01 mm)
    for _ in range(round(1.0 / tum.period_s)):
        tum.step()
    drift = (np.array(tum.truth()["object"]["position_m"])
             - np.array(after["object"]["position_m"])) * 1e3
    assert np.linalg.norm(drift) < DRIFT_MM and tum.state() == "holding", drift
    tum.supervisor.request("release", {})
    tum.run_until(lambda: tum.state() == "idle", 8.0)
    assert tum.states[-3:] == ["vertical_opening", "opening", "idle"]
    assert not tum.truth()["contacts"]


def _watch_contacts(rig: Lockstep, timeout_s: float) -> list[tuple[int, float, list[float]]]:
    """Step through the vertical closing; per finger flagged in contact: the finger, the
    flag's time and the times (world clock) at which the world had it touching."""
    touched: dict[int, list[float]] = {k: [] for k in range(1, 5)}
    flagged: list[tuple[int, float, list[float]]] = []
    end = rig.t_s + timeout_s
    while rig.t_s < end:
        before = list(rig.supervisor.in_contact)
        rig.step()
        truth = rig.truth()
        for k in _fingers(truth):
            touched[k].append(truth["t_s"])
        for k, (was, now) in enumerate(zip(before, rig.supervisor.in_contact, strict=True)):
            if now and not was:
                flagged.append((k + 1, truth["t_s"], list(touched[k + 1])))
        if rig.state() not in ("idle", "positioning", "closing", "vertical_closing"):
            break
    return flagged


def test_a_contact_is_reported_only_when_the_world_has_one(tum: Lockstep) -> None:
    """Was: the basic drives' estimates sat at 3-4 N in free motion (the oil column had
    cavitated at start-up, x_F off by 0.5 mm; the play operator's held value) and the
    absolute 3 N test flagged every finger within 50 ms while the world had two contacts.
    Now every finger flagged in contact touches in the world, within the contact dwell
    (50 ms) plus one cycle before the flag; the pads let the object rattle, so a finger
    may have let go again by the time its dwell has run."""
    tum.step()
    tum.step()
    tum.supervisor.request("grasp", {})
    flagged = _watch_contacts(tum, 8.0)
    assert sorted(k for k, _, _ in flagged) == [1, 2, 3, 4]
    window = tum.supervisor.params.contact_dwell_s + 2 * tum.period_s
    for finger, t, touched in flagged:
        assert any(t - window <= s <= t for s in touched), (finger, t, touched[-3:])


def test_no_contact_is_reported_when_the_object_is_out_of_reach() -> None:
    """A box wider than the open hand stays beyond the fingertips: the fingers flex fully,
    the estimates never report a touch, and the sequence says there was no object."""
    rig = Lockstep("tum", object_spec="box:100x100x40mm")
    try:
        assert "too large" in rig.truth()["object"]["placement"]
        rig.step()
        rig.step()
        rig.supervisor.request("grasp", {})
        flagged = _watch_contacts(rig, 8.0)
        assert flagged == []
        rig.run_until(lambda: rig.state() == "idle", 10.0)
        assert "no object" in rig.supervisor.outcome
        assert not rig.truth()["contacts"]
    finally:
        rig.close()


@pytest.mark.parametrize("hung_s", [0.1, 0.8], ids=["back-before-the-recover",
                                                    "back-after-a-refused-recover"])
def test_a_hung_drive_is_safe_named_and_recovered_where_it_is(tum: Lockstep,
                                                               hung_s: float) -> None:
    """A drive node whose firmware hangs while the hand holds (``stuck``: frozen status,
    frozen counter) -> the safe state naming the drive as hung; when it comes back
    (``unstick``: its own watchdog restarted it, so it reports disabled) the supervisor's
    recovery (``recover``: the node enabled again, holding where it is) resumes the hold
    with every fingertip still on the object, and the release works.

    Was: the frozen counter was only stale data; the supervisor sat in its safe state
    with nothing to recover (then latched a stop), and after the node came back a
    release was refused ("hand is in safe: f2_middle: stale") or found the node
    disabled. "Where it is": the object moves less than 1 mm from before the hang to
    the resumed hold (the hold is velocity 0 on the drives, the setpoints the present
    estimates; measured 0.0-0.1 mm).

    ``hung_s`` after the safe state the node comes back: before the supervisor's one
    ``recover`` (``recover_delay_s`` = 0.2 s), or after it was refused (the node still
    hung) but within ``recover_timeout_s`` (2 s): the drive restores itself on its first
    fresh frame, as that refused ``recover`` asked."""
    _grasp(tum)
    door = tum.sim.backdoor
    _let_go(tum)   # the fingers alone hold the object
    before = np.array(tum.truth()["object"]["position_m"])
    door.call("fault", fault="stuck", joint="f2_middle")
    tum.read_wait_s = 0.05  # the hung node sends nothing: do not wait a second for it
    tum.run_until(lambda: tum.state() == "safe", 1.0)
    reason = tum.supervisor.status()["reason"]
    assert "f2_middle" in reason and "hung" in reason, reason
    refused: list[str] = []
    for _ in range(round(hung_s / tum.period_s)):  # it stays hung a while
        try:
            tum.step()
        except HardwareFault as exc:  # the recover of a node still hung: as the daemon
            refused.append(str(exc))  # does, report it and go on
    assert tum.state() == ("safe" if hung_s < 0.2 else "recovering"), tum.states
    assert len(refused) == (hung_s > 0.2) and all("not recovered yet" in r for r in refused)
    door.call("fault", fault="unstick", joint="f2_middle")
    tum.read_wait_s = 1.0
    tum.run_until(lambda: tum.state() == "holding", 2.0)
    assert tum.states[-4:] == ["fault_hold", "safe", "recovering", "holding"] or \
        tum.states[-3:] == ["safe", "recovering", "holding"], tum.states
    for _ in range(round(0.5 / tum.period_s)):
        tum.step()
    nodes = door.call("can.nodes")
    assert nodes["restarts"]["6"] == 1 and nodes["nodes"]["6"] != "disabled", nodes
    assert tum.state() == "holding", tum.supervisor.status()["status"]
    after = tum.truth()
    assert _fingers(after) == {1, 2, 3, 4} and not after["object"]["dropped"]
    moved_mm = np.linalg.norm(np.array(after["object"]["position_m"]) - before) * 1e3
    assert moved_mm < 1.0, moved_mm
    tum.supervisor.request("release", {})
    tum.run_until(lambda: tum.state() == "idle", 8.0)
