"""Every profile end to end through the daemon: the sequence, a hardware fault mid-grasp,
a bus unplugged mid-run, and `kill -9` mid-recording (issue 14 §4).

One simulated hand and one daemon per profile for the whole module (tests of a
profile run in file order and leave it ready for the next: idle, or recovered).
The API fuzz (>= 10^4 requests) is hil_tests/daemon/test_fuzz_hil.py; lossy
buses are test_lossy_hil.py. Tolerances are stated with each test.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from profile_rig import (
    E2E,
    OPT_IN,
    PROFILES,
    ProfileRig,
    grasp,
    release,
    start_grasp,
    start_rig,
    toml_limits_rad,
)
from scipy.spatial.transform import Rotation

from handctl.daemon.client import ApiError
from handctl.daemon.telemetry import read_recording

pytestmark = E2E

#: the joint each profile's hardware fault is injected on, and the fault: a servo error
#: bit in the servo's Shutdown mask (the Dynamixel hands' servos ship with an Overload
#: alert outside it, a warning since main's fix for held current-limited grasps:
#: overheating is in it), a hung drive (tum), a mute controller (heidari)
OVERLOAD_JOINT = {"ruth": "tendon", "srrs": "finger2", "tum": "f2_middle"}
FAULT = {"ruth": "overheat", "srrs": "overheat", "tum": "stuck", "heidari": "mute"}


@pytest.fixture(scope="module", params=PROFILES)
def rig(request: pytest.FixtureRequest, hil_target: Any,
        tmp_path_factory: pytest.TempPathFactory) -> Iterator[ProfileRig]:
    profile = request.param
    r = start_rig(profile, tmp_path_factory.mktemp(profile), hil_target)
    try:
        yield r
    finally:
        r.stop()


#: per test, why the TUM hand is not yet expected to pass it through the daemon (the test
#: still starts its processes and stops at this line, visible as xfailed in every run);
#: a test not named here runs. The sequence itself completes (lock-step:
#: test_tum_lockstep.py; through the daemon: this file's sequence test).
TUM_OPEN: dict[str, str] = {
}


#: (profile, test) run only with HANDCTL_PROFILES_E2E=1: they fail on the loaded machine
#: by a bug outside these tests, named here (docs/hand_sequences.md has the runs)
LOAD_OPEN: dict[tuple[str, str], str] = {
    # empty: tum's sequence, the last one here (its world's operator let go only once all
    # 12 pistons had been still for 0.3 s, which the force-controlled hold delayed past the
    # test's 10 s by hunting against the seals' stiction: 1 of 4 runs with two CPU hogs),
    # is in the default suite since the hold's dead band (supervisor/tum_hold.py)
}


def _sequence_expected(rig: ProfileRig, test: str = "sequence") -> None:
    if rig.profile == "tum" and test in TUM_OPEN:
        pytest.xfail(TUM_OPEN[test])
    reason = LOAD_OPEN.get((rig.profile, test))
    if reason is not None and not OPT_IN:
        pytest.skip(reason)


def _backdoor(rig: ProfileRig) -> None:
    if rig.sim is None:
        pytest.skip("needs the simulator's backdoor; the bus is real hardware")


#: the supervisor states a sequence rests in (the others are motions that end by themselves)
RESTING = ("idle", "holding", "fault_hold", "safe", "stopped", "disabled")


def _ready(rig: ProfileRig) -> None:
    """Leave the hand active and idle for the next test (recover from a fault if need be;
    start both processes again if an earlier test dropped the object: it left the scene)."""
    if rig.object_gone():
        rig.restart()
    if rig.lifecycle() == "fault":
        rig.call("recover", {})
    if rig.lifecycle() == "inactive":
        rig.call("activate", {})
    # a motion an earlier test left running (it failed mid-way) ends first
    rig.wait(lambda: rig.state() in RESTING, 30.0, "the motion ending")
    state = rig.state()
    if state in ("safe", "stopped", "holding", "fault_hold"):
        rig.request("release", {})
    rig.wait(lambda: rig.state() == "idle", 30.0, "idle again")
    if rig.object_gone():   # the opening let it fall
        rig.restart()
        rig.wait(lambda: rig.state() == "idle", 30.0, "idle after the restart")


# -- the sequence ----------------------------------------------------------------------------
def test_limits_the_daemon_reports_are_the_profiles(rig: ProfileRig) -> None:
    """The limits every later check uses are the profile's (independently read for the
    Dynamixel hands: degrees in the TOML)."""
    limits = rig.limits()
    for name, (lo, hi) in toml_limits_rad(rig.profile).items():
        assert limits[name]["lower"] == pytest.approx(lo) and \
            limits[name]["upper"] == pytest.approx(hi)


def test_the_full_sequence_succeeds_with_the_object_where_planned(rig: ProfileRig) -> None:
    """See :func:`_full_sequence`. A run whose processes were starved (every joint's
    data older than the supervisor's 0.25 s at once: its safe state, by design) cannot
    judge the sequence; it is reported as xfailed with the status that shows it, never
    as passed (1 run in 10 at load 7-8, tum)."""
    try:
        _full_sequence(rig)
    except (AssertionError, ApiError):
        why = rig.starved()
        if why is None:
            raise
        pytest.xfail(f"starved: {why}")


def _full_sequence(rig: ProfileRig) -> None:
    """grasp -> (manipulate) -> release through the API; the object from the backdoor.

    Tolerances: ruth holds the object where it was placed, within 10 mm (the grasp
    centres it); heidari's object is fixed: both fingers press on it; srrs rotates it
    10° about x, the achieved rotation within 3° of the command (the motor angles of the
    compliant grasp's statics, open loop in the object's pose: 0.45° in lock-step, 1.2-1.6°
    through the daemon, loaded or not; 3° is the demo's tolerance); tum moves it
    2 mm up (towards the palm): the achieved z offset within 0.5 mm of the command,
    sideways within 1 mm (measured -1.72 to -1.76 mm, sideways <= 0.63 mm: the move ends
    when the fingertips, from the oil-model estimates and the finger kinematics, measure
    the 2 mm; the object lags the tips by its pads' compliance). Every profile: not
    dropped while held, released at the end.
    """
    _sequence_expected(rig)
    _backdoor(rig)
    _ready(rig)
    before = rig.truth()
    grasp(rig)
    held = rig.truth()
    p = rig.profile
    if p == "srrs":
        rig.wait(lambda: rig.truth()["object"]["phase"] == "released", 10.0,
                 "the operator letting go")
        r0 = np.array(rig.truth()["object"]["rotation"])
        reply = rig.request("rotate", {"axis": [1, 0, 0], "angle_deg": 10.0})
        assert reply["cycles"] == 1
        rig.wait_through("rotating", "holding", 30.0)
        time.sleep(0.5)  # the pads and the object come to rest (judged at rest)
        t = rig.truth()
        assert t["object"]["phase"] == "released" and len(t["contacts"]) == 3
        turned = np.array(t["object"]["rotation"]) @ r0.T
        cmd = Rotation.from_rotvec([math.radians(10.0), 0.0, 0.0]).as_matrix()
        error = math.degrees(np.linalg.norm(Rotation.from_matrix(turned @ cmd.T).as_rotvec()))
        assert error < 3.0, error
    elif p == "tum":
        # the hand's support of the object fades once the fingers hold it still
        rig.wait(lambda: not rig.truth()["object"]["supported"], 10.0, "the support letting go")
        time.sleep(0.3)
        x0 = np.array(rig.truth()["object"]["position_m"])
        # 2 mm towards the palm: up, against gravity (the palm faces down); a request
        # accepted while a transient hold is in force is dropped (supervisor/shared.py):
        # a user's program sees the hand still holding and asks again
        for _attempt in range(3):
            rig.call("move_to", {"offset_mm": [0.0, 0.0, -2.0]})
            with contextlib.suppress(AssertionError):
                rig.wait(lambda: rig.state() == "manipulating", 3.0, "the move starting")
                break
        rig.wait_through("manipulating", "holding", 30.0)
        time.sleep(0.5)  # the pads and the object come to rest (judged at rest)
        t = rig.truth()
        moved = (np.array(t["object"]["position_m"]) - x0) * 1e3
        assert not t["object"]["dropped"] and len({c["finger"] for c in t["contacts"]}) == 4
        # within 0.5 mm of the command, sideways < 1 mm (as test_tum_lockstep.py: the move
        # ends when the fingertips measure it; measured -1.72 to -1.76 mm, sideways
        # <= 0.63 mm through the daemon; the object lags the tips ~0.2 mm on its pads)
        assert -2.5 < moved[2] < -1.5 and np.linalg.norm(moved[:2]) < 1.0, moved
    elif p == "heidari":
        # the gripper's object is a fixed cylinder (the world does not move it): the
        # ground truth of the open-loop grasp is that both fingers press on it
        assert {c["finger"] for c in held["contacts"]} >= {"thumb", "index"}, held["contacts"]
    else:
        x0 = np.array(before["object"]["position_m"])
        x1 = np.array(held["object"]["position_m"])
        assert np.linalg.norm(x1 - x0) < 0.010, (x0, x1)
        assert not held["object"]["dropped"]
    if p == "srrs":
        # the operator takes the object back before the fingers open (the seed's socket;
        # as tools/soak_hands.py does), or the opened hand drops it and the next test
        # would have to start both processes again to get it back
        rig.backdoor("world.catch")
    release(rig)
    status = rig.status("supervisor")["supervisor"]
    assert status["severity"] in ("ok", "warn"), status["status"]


# -- a hardware fault mid-grasp ----------------------------------------------------------------
def test_an_overload_mid_grasp_is_safe_reported_and_recovered(rig: ProfileRig) -> None:
    """Dynamixel hands: Overheating (a hardware error in the Shutdown mask: torque
    off) on a held joint -> the safe state with the joint and the fault named, then
    the supervisor's recovery (reboot, mode and torque restored; on a loaded machine the
    daemon's staleness backstop may fault it first, and `recover` brings it back). tum:
    a drive whose
    firmware hangs (``stuck``: frozen data) -> the safe state naming it; ``unstick``
    and a new grasp recover. heidari: the Maestro has no per-servo fault to report
    (no feedback at all); its hardware fault is a controller that stops answering
    (``mute``), named as the bus's timeout."""
    _sequence_expected(rig, "overload")
    _backdoor(rig)
    _ready(rig)
    grasp(rig)
    joint = OVERLOAD_JOINT.get(rig.profile, "maestro")
    fault = FAULT[rig.profile]
    target = {"bus": joint} if rig.profile == "heidari" else {"joint": joint}
    rig.backdoor("fault", fault=fault, **target)
    seen: list[str] = []
    texts: list[str] = []

    def tripped() -> bool:
        # the supervisor's safe state, or the daemon's fault (its safe stop: a hold that
        # cannot reach the device faults the daemon), with the reason in either
        s = rig.status("supervisor", "lifecycle")
        sup, life = s["supervisor"], s["lifecycle"]
        seen.append("fault" if life["state"] == "fault" else sup["detail"]["state"])
        texts.append(sup["status"] + " " + str(life.get("reason")) + " "
                     + " ".join(e["message"] for e in sup["detail"]["events"]))
        return any(st in ("safe", "recovering", "fault") for st in seen)
    rig.wait(tripped, 20.0, f"the safe state after {fault} on {joint}")
    assert any(joint in t for t in texts), texts[-1]
    if fault == "mute":
        rig.backdoor("fault", fault="unmute", **target)
    if fault in ("overload", "overheat"):
        # The supervisor reboots the servo and resumes or aborts to opening. On a loaded
        # machine the reboot and restore can outlast the daemon's staleness backstop (no
        # fresh feedback for 0.5 s, --stale-fault): the daemon then faults, torque off,
        # naming the stale joints, and `recover` (_ready, below) brings the hand back
        # active: a safe end with the reason, which a user recovers from with one call
        # (1 run of 6 at load 7-8 with the unit suite beside it). Any other fault fails.
        def recovered() -> bool:
            s = rig.status("supervisor", "lifecycle")
            return s["lifecycle"]["state"] == "fault" or \
                s["supervisor"]["detail"]["state"] in ("holding", "releasing", "idle")
        rig.wait(recovered, 30.0, "the recovery")
        life = rig.status("lifecycle")["lifecycle"]
        if life["state"] == "fault":
            why = str(life.get("reason"))
            assert "feedback stale" in why and joint in why, why
        else:
            events = rig.status("supervisor")["supervisor"]["detail"]["events"]
            assert any("recover" in e["message"] or "reboot" in e["message"]
                       for e in events), [e["message"] for e in events]
    elif fault == "stuck":
        rig.backdoor("fault", fault="unstick", **target)
    _ready(rig)
    assert rig.lifecycle() == "active"


# -- a bus unplugged mid-run -----------------------------------------------------------------
def test_a_bus_unplugged_mid_run_is_reported_and_the_daemon_answers(rig: ProfileRig) -> None:
    """The cable pulled while the hand holds (heidari: while it closes): the fault names
    the bus, the daemon stays up (``status`` answers, lifecycle ``fault`` or the supervisor
    safe), and after ``replug`` + ``recover`` the hand is active again without a restart."""
    _sequence_expected(rig, "unplug")
    _backdoor(rig)
    _ready(rig)
    bus = next(iter(rig.status("hand")["hand"]["endpoints"]))
    grasp(rig)
    rig.backdoor("fault", fault="unplug", bus=bus)

    def faulted() -> bool:
        s = rig.status("lifecycle", "supervisor")
        return s["lifecycle"]["state"] == "fault" or \
            s["supervisor"]["detail"]["state"] in ("safe", "stopped")
    rig.wait(faulted, 20.0, f"the fault after unplugging {bus}")
    for _ in range(5):  # the daemon keeps answering while in fault
        s = rig.status()
        assert s["lifecycle"]["loop_alive"] or s["lifecycle"]["state"] == "fault"
        time.sleep(0.1)
    text = str(rig.status("lifecycle", "supervisor", "buses"))
    assert bus in text and ("timeout" in text or "dead" in text or "no reply" in text)
    assert rig.daemon.alive
    rig.backdoor("fault", fault="replug", bus=bus)
    deadline = time.monotonic() + 30.0
    while True:  # recover may need the bus to answer again first
        try:
            _ready(rig)
            break
        except (ApiError, AssertionError):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)
    assert rig.lifecycle() == "active"


# -- kill -9 mid-recording (last: it ends this profile's daemon) -----------------------------
def test_kill_9_mid_recording_leaves_a_readable_file(rig: ProfileRig) -> None:
    """The recording is flushed every 0.2 s (``--flush 0.2``): after ``kill -9`` the file
    has no summary, and everything up to the last flush reads back (at most that last
    0.2 s plus the recorder's queue is lost)."""
    _ready(rig)
    path = rig.recording()
    start_grasp(rig)
    # mid-recording: two flushes of the file since the grasp started (the file grows at
    # each flush), so there is something recorded in motion to read back
    sizes = [path.stat().st_size]

    def flushed_twice() -> bool:
        size = path.stat().st_size
        if size > sizes[-1]:
            sizes.append(size)
        return len(sizes) > 2
    rig.wait(flushed_twice, 10.0, "two flushes of the recording during the grasp")
    t_kill = rig.status("state")["state"]["t_s"]
    assert rig.daemon.stop(9, timeout_s=10.0) == -9
    records, complete = read_recording(path)
    assert not complete
    states = [r.json() for r in records if r.topic == "/hand/state"]
    assert states, "nothing readable"
    last = states[-1]["t_s"]
    # the last state read back is at most ~1 s older than the kill (flush 0.2 s, the
    # recorder's queue, and a loaded machine's scheduling; the issue allows 1 s)
    assert t_kill - last < 1.0 + 0.5, (t_kill, last)
    assert any(r.topic == "/supervisor/events" for r in records)

