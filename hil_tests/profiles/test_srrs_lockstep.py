"""The 3-RRS sequence against the simulated world in lock-step (deterministic): the rotation
reaches the object, and the world's socket op (the release-regrasp-rotate cycles:
``test_srrs_regrasp_lockstep.py``).

Lock-step (:mod:`lockstep`): the real ``SrrsHand`` over the pty, the real
``SrrsSupervisor``, the world on a stepped clock. Ground truth: simulator only.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from lockstep import Lockstep
from scipy.spatial.transform import Rotation

from handctl.kinematics.srrs import rotation_matrix
from handctl.supervisor.requests import RequestError

pytestmark = pytest.mark.backdoor("dynamixel")

#: the object's rotation after a 10° rotate about x is within this of the command (measured
#: 0.45° with the compliant grasp's goals, tracked; the rigid IK's goals gave 3.7°: 8.0°
#: about an axis 20° off x)
ROTATION_TOLERANCE_DEG = 1.5


def _held(rig: Lockstep) -> np.ndarray:
    """Grasp; wait until the operator has let go (only the fingers hold it); its rotation."""
    rig.step()
    rig.step()
    rig.supervisor.request("grasp", {})
    rig.run_until(lambda: rig.state() == "holding", 10.0)
    rig.run_until(lambda: rig.truth()["object"]["phase"] == "released", 3.0)
    return np.array(rig.truth()["object"]["rotation"])


def _turned(rig: Lockstep, r0: np.ndarray) -> np.ndarray:
    """Rotation vector (rad, hand frame) of the object since ``r0``."""
    return np.asarray(Rotation.from_matrix(np.array(rig.truth()["object"]["rotation"]) @ r0.T)
                      .as_rotvec())


def test_a_rotation_about_x_turns_the_held_object_as_commanded(srrs: Lockstep) -> None:
    """Was: the rotation's goals kept the torque-mode squeeze (every finger saturated at its
    Goal Current), so they did not set the orientation; the object turned off and dropped."""
    r0 = _held(srrs)
    reply = srrs.supervisor.request("rotate", {"axis": [1, 0, 0], "angle_deg": 10.0})
    assert reply["cycles"] == 1
    # the rotation starts once the grip has settled (regrasp_settle_s in holding)
    srrs.run_until(lambda: srrs.state() == "rotating", 2.0)
    srrs.run_until(lambda: srrs.state() != "rotating", 5.0)
    for _ in range(200):  # 1 s of holding: the rotated object stays where the IK put it
        srrs.step()
    assert srrs.state() == "holding", srrs.supervisor.status()["status"]
    truth = srrs.truth()
    assert truth["object"]["phase"] == "released" and len(truth["contacts"]) == 3
    commanded = rotation_matrix(np.array([1.0, 0.0, 0.0]), math.radians(10.0))
    turned = Rotation.from_rotvec(_turned(srrs, r0)).as_matrix()
    error = math.degrees(np.linalg.norm(Rotation.from_matrix(turned @ commanded.T).as_rotvec()))
    assert error < ROTATION_TOLERANCE_DEG
    assert "rotated 10.0° in 1 cycle(s), open loop" in srrs.supervisor.outcome


def test_a_turn_about_z_is_planned_in_the_cycles_the_grasp_can_transmit(srrs: Lockstep) -> None:
    """About +z the grasp unloads (the R2 springs, docs/hand_sequences.md): the plan's
    cycles are as large as the contact forces allow (the compliant grasp's statics), not
    ``max_cycle_deg``; a rotation the grasp cannot do within ``max_cycles`` is refused."""
    _held(srrs)
    reply = srrs.supervisor.request("rotate", {"axis": [0, 0, 1], "angle_deg": 6.0,
                                               "max_cycle_deg": 20.0})
    assert reply["cycles"] >= 3 and max(reply["cycle_deg"]) < 3.0, reply
    assert sum(reply["cycle_deg"]) == pytest.approx(6.0)
    x = srrs.supervisor.request("rotate", {"axis": [1, 0, 0], "angle_deg": 6.0})
    assert x["cycles"] == 1, x   # about x the grasp carries it in one
    with pytest.raises(RequestError, match="max_cycles"):
        srrs.supervisor.request("rotate", {"axis": [0, 0, 1], "angle_deg": 60.0})


def test_without_the_socket_an_opened_hand_drops_the_object(srrs: Lockstep) -> None:
    _held(srrs)
    srrs.supervisor.request("release", {})
    srrs.run_until(lambda: srrs.truth()["object"]["phase"] == "dropped", 3.0)


def test_the_socket_holds_the_object_while_the_hand_opens_and_gives_it_back(
        srrs: Lockstep) -> None:
    _held(srrs)
    centre = np.array(srrs.truth()["object"]["centre_m"])
    assert srrs.sim.backdoor.call("world.catch")["phase"] == "placed"
    srrs.supervisor.request("release", {})
    srrs.run_until(lambda: srrs.state() == "idle", 5.0)
    for _ in range(100):
        srrs.step()
    truth = srrs.truth()
    assert truth["object"]["phase"] == "placed" and not truth["contacts"]
    assert np.linalg.norm(np.array(truth["object"]["centre_m"]) - centre) < 1e-3
    srrs.supervisor.request("grasp", {})
    srrs.run_until(lambda: srrs.truth()["object"]["phase"] == "released", 10.0)
    assert len(srrs.truth()["contacts"]) == 3


def test_a_transient_hold_keeps_the_grasp(srrs: Lockstep) -> None:
    """Was: the hand's hold set every goal to the present position, which in current-based
    position mode takes the squeeze away: the fingers went slack and the object dropped on
    every transient hold (the supervisor's fault_hold on a stale read, the daemon's
    stale-feedback guard)."""
    _held(srrs)
    srrs.hand.hold()
    for _ in range(100):               # 0.5 s of world time with nothing else sent
        srrs._sync()
        srrs.clock.advance(srrs.period_s)
    truth = srrs.truth()
    assert truth["object"]["phase"] == "released" and len(truth["contacts"]) == 3
    sample = srrs.hand.read(time.monotonic() + 1.0).sample
    assert np.all(np.abs(sample.effort) >= srrs.supervisor.params.contact_current_a), sample


def test_a_tracked_rotation_leads_the_fingers_along_its_own_goals(srrs: Lockstep) -> None:
    """The fingers of a compliant (tracked) plan go where its goals take them, not along
    the rigid IK path: the step advanced only while the next rigid waypoint lay within
    max_lead_rad of the fingers, so near the end of a turn the path stopped advancing and
    the rotation timed out (the demo, 1 run in 5 at load 2-4). A tight lead shows it."""
    import dataclasses

    srrs.supervisor.params = dataclasses.replace(srrs.supervisor.params, max_lead_rad=0.02)
    _held(srrs)
    srrs.supervisor.request("rotate", {"axis": [1, 0, 0], "angle_deg": 10.0})
    srrs.run_until(lambda: srrs.state() == "rotating", 2.0)
    srrs.run_until(lambda: srrs.state() != "rotating", 5.0)
    assert srrs.state() == "holding", srrs.supervisor.status()["status"]
    assert "rotated 10.0° in 1 cycle(s), open loop" in srrs.supervisor.outcome


def test_a_held_object_stays_where_the_operator_let_go_of_it(srrs: Lockstep) -> None:
    """Was: held by three fingers at one Goal Current (current mode), the object rolled
    6° about x and -3.7° about z in the 0.5 s after the settle (the torques balance
    wherever it turns); once the operator has let go it is now held where it is in the
    position loop. Measured from the let-go to 1.5 s later: 2.1° (the settling while
    the support fades, in current mode until the 0.6 s settle is over), 8.0° before;
    the bound lies between the two."""
    r0 = _held(srrs)
    for _ in range(300):   # 1.5 s of holding, nothing requested
        srrs.step()
    assert srrs.state() == "holding", srrs.supervisor.status()["status"]
    assert math.degrees(float(np.linalg.norm(_turned(srrs, r0)))) < 4.0
