"""The 3-RRS light-bulb task in lock-step: large rotations by release-regrasp-rotate cycles.

The socket (backdoor ``world.catch``, called as each regrasp opens the hand) holds the
object while the fingers reopen. After each regrasp the supervisor takes the grasp it
found, checks it, books the object's turn since the contact from the motor angles, and
plans the next cycle for what is left (``handctl.supervisor.srrs_regrasp``). The world's
truth (simulator only) judges it. Figures: docs/hand_sequences.md, srrs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from lockstep import Lockstep
from scipy.spatial.transform import Rotation

pytestmark = pytest.mark.backdoor("dynamixel")

#: +20° about x in two cycles (10° each: 20° does not fit the grasp), measured 20.94° about
#: x with 1.55° about y and -2.83° about z. About the axis: the one-grasp tolerance of
#: test_srrs_lockstep.py (1.5°), the regrasp's own turn about x being estimated (world
#: 2.01°, hand 1.11°) ...
AXIS_TOLERANCE_DEG = 1.5
#: ... off the axis: what a regrasp's squeeze turns the object about z, which the next cycle
#: (planned about the request's axis) does not undo: 1.5-2.8° over the 7 regrasps measured
#: (+20° x, -20° z), so 3° per regrasp
OFF_AXIS_PER_REGRASP_DEG = 3.0
#: the hand's estimate of a regrasp's turn about z (motor angles through the compliant
#: grasp's statics) against the world's turn over the whole regrasp (cycle end to next
#: cycle start): within 0.07-0.36° over the 5 regrasps of -20° about z. The margin above
#: that is the part the motor angles cannot show (opening and closing against the socket,
#: 0.0-0.1° measured, the let-go's tail after the estimate)
REGRASP_ESTIMATE_TOLERANCE_DEG = 0.5


@dataclass
class Run:
    """A rotate request run to its end: the world's orientation at each cycle's start and
    end (hand frame rotation matrices) and the states seen."""

    reply: dict[str, object]
    marks: list[tuple[str, np.ndarray]] = field(default_factory=list)
    states: list[str] = field(default_factory=list)

    def turns(self) -> list[tuple[str, np.ndarray]]:
        """The world's rotation vector (rad) of each cycle and regrasp, in order."""
        return [(b[0], Rotation.from_matrix(b[1] @ a[1].T).as_rotvec())
                for a, b in zip(self.marks, self.marks[1:], strict=False)]

    def total(self, rend: np.ndarray) -> np.ndarray:
        return np.asarray(Rotation.from_matrix(rend @ self.marks[0][1].T).as_rotvec())


def _orientation(rig: Lockstep) -> np.ndarray:
    return np.array(rig.truth()["object"]["rotation"])


def _rotate(rig: Lockstep, axis: list[float], angle_deg: float, world_s: float) -> Run:
    """Grasp, let the operator let go, request the rotation and step it to its end, the
    socket catching the object as each regrasp opens the hand. Fails on a drop."""
    rig.step()
    rig.step()
    rig.supervisor.request("grasp", {})
    rig.run_until(lambda: rig.state() == "holding", 10.0)
    run = Run(rig.supervisor.request("rotate", {"axis": axis, "angle_deg": angle_deg}))
    rig.run_until(lambda: rig.state() == "rotating", 2.0)
    run.marks.append(("start", _orientation(rig)))
    run.states.append("rotating")
    end = rig.t_s + world_s
    while rig.t_s < end:
        rig.step()
        state = rig.state()
        if state != run.states[-1]:
            if state == "regrasp_opening":
                assert rig.sim.backdoor.call("world.catch")["phase"] == "placed"
                run.marks.append(("cycle", _orientation(rig)))
            elif state == "holding" and run.states[-1] == "rotating":
                run.marks.append(("cycle", _orientation(rig)))
            elif state in ("rotating", "holding") and run.states[-1] == "checking":
                run.marks.append(("regrasp", _orientation(rig)))
            run.states.append(state)
        assert rig.truth()["object"]["phase"] != "dropped", run.states
        if state == "holding" and rig.supervisor.task is None:
            break
    assert rig.state() == "holding", (run.states, rig.supervisor.status()["status"])
    for _ in range(100):  # 0.5 s of holding: the object stays where it was left
        rig.step()
    truth = rig.truth()
    assert truth["object"]["phase"] == "released" and len(truth["contacts"]) == 3
    return run


def test_a_large_rotation_about_x_completes_from_the_grasps_the_regrasps_found(
        srrs: Lockstep) -> None:
    """Was: the later cycles were planned from the first grasp's motor angles, and a regrasp
    more than 0.05 rad from them stopped the rotation. Now each cycle starts from the
    grasp found and turns what the hand estimates is left."""
    run = _rotate(srrs, [1.0, 0.0, 0.0], 20.0, 30.0)
    outcome = srrs.supervisor.outcome
    assert "rotated 20.0° in 2 cycle(s)" in outcome or "rotated 19.9° in 2 cycle(s)" in \
        outcome, outcome
    regrasps = sum(1 for what, _ in run.turns() if what == "regrasp")
    assert regrasps == 1, run.states
    total = np.degrees(run.total(_orientation(srrs)))
    assert abs(total[0] - 20.0) < AXIS_TOLERANCE_DEG, total
    assert float(np.linalg.norm(total[1:])) < OFF_AXIS_PER_REGRASP_DEG * regrasps + \
        AXIS_TOLERANCE_DEG, total


def test_each_regrasp_turns_the_object_as_the_hand_estimates(srrs: Lockstep) -> None:
    """-20° about z (the direction that loads the contacts: cycles of 2-3°): every
    regrasp's turn, which the squeeze and the socket's let-go give, is booked from the
    motor angles; the hand's figure follows the world's. The rotation ends when the
    estimate reaches the request. (The world's total is not this test's: about z the
    cycles turn the object 1.7-2.6 times what the statics predict, docs/hand_sequences.md.)"""
    run = _rotate(srrs, [0.0, 0.0, 1.0], -20.0, 60.0)
    prog = srrs.supervisor.progress_
    assert prog is not None and prog.done(srrs.supervisor.params.finish_tolerance_rad)
    assert "rotated -20.0° in" in srrs.supervisor.outcome or \
        "rotated -19.9° in" in srrs.supervisor.outcome, srrs.supervisor.outcome
    world = [rv for what, rv in run.turns() if what == "regrasp"]
    hand = [rv for what, _, rv in prog.records if what == "regrasp"]
    assert len(world) == len(hand) >= 3, (run.states, prog.records)
    for w, h in zip(world, hand, strict=True):
        assert math.degrees(abs(w[2] - h[2])) < REGRASP_ESTIMATE_TOLERANCE_DEG, (
            np.degrees(w), np.degrees(h))
        assert math.degrees(w[2]) < -1.0     # the squeeze turns it about -z, every time


def test_about_plus_z_the_regrasps_undo_the_cycles_and_the_rotation_stops_saying_so(
        srrs: Lockstep) -> None:
    """About +z a grasp transmits ~1.2° (the turn unloads the contacts) and each regrasp's
    squeeze turns the object back about -z: the hand sees no progress after a cycle and
    its regrasp and stops with that reason, holding the object. The world agrees: the
    object has not turned about +z (measured -3 to -4°). The light-bulb task about +z
    is not done by this hand's regrasp cycles (docs/hand_sequences.md)."""
    run = _rotate(srrs, [0.0, 0.0, 1.0], 10.0, 40.0)
    outcome = srrs.supervisor.outcome
    assert "rotation stopped after" in outcome and "turn the object back" in outcome, outcome
    total = np.degrees(run.total(_orientation(srrs)))
    assert total[2] < 1.0, total
