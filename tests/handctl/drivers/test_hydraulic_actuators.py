"""HydraulicActuators over a python-can virtual bus against the simulated station.

Three drive nodes (the station of firmware_sim, lock-stepped by a SteppedClock)
and the host's drives from configs/tum.toml; drive 1 presses the bending bar,
2 and 3 move freely. Each step advances the clock one sample period and waits
until every drive has taken its new frame (the laws run on it and send).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from pathlib import Path

import can
import numpy as np
import pytest

from firmware_sim.clock import SteppedClock
from firmware_sim.devices.hydraulic.station import HydraulicStation
from handctl.actuator import Actuators, Setpoint
from handctl.drivers.hydraulic import DriveNetwork
from handctl.drivers.hydraulic_actuators import HydraulicActuators
from handctl.errors import LimitError
from handctl.hands.tum import load_profile
from handctl.transports.can_bus import CanBus
from protocols.hydraulic.frames import DriveState

PROFILE = Path(__file__).resolve().parents[3] / "configs" / "tum.toml"
_channels = itertools.count()


class Bench:
    def __init__(self, safe_state="hold"):
        profile = load_profile(PROFILE)
        channel = f"hyd-act-{next(_channels)}"
        self.node_bus = can.Bus(interface="virtual", channel=channel)
        self.clock = SteppedClock()
        self.station = HydraulicStation(self.node_bus, drives=3, bar_drive=1, clock=self.clock,
                                        faults={"seed": 4, "noise_bar": 0.0})
        network = DriveNetwork(CanBus(f"virtual:{channel}"))
        names = ["f1_basic_1", "f1_basic_2", "f1_middle"]
        drives = {n: profile.make_drive(network, n) for n in names}
        for d in drives.values():
            # Lock-stepped: wall-clock age means nothing here (a loaded machine stretches
            # a step); stale frames are still caught by the rolling counter.
            d.settings = dataclasses.replace(d.settings, max_feedback_age_s=5.0)
        self.act = HydraulicActuators(network, drives, profile.limits.to_limits(),
                                      safe_state=safe_state)
        self.drives = drives
        self.period = 1.0 / profile.can.rate_hz

    def step(self, n=1):
        for _ in range(n):
            before = [d.health.fresh_frames + d.health.stale_frames for d in self.drives.values()]
            self.clock.advance(self.period)
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline and any(
                    d.health.fresh_frames + d.health.stale_frames == b
                    for d, b in zip(self.drives.values(), before, strict=True)):
                time.sleep(0.0002)
            time.sleep(0.0005)  # the law's command reaches the bus before the next sample

    def close(self):
        self.act.close()
        self.station.close()
        self.node_bus.shutdown()


@pytest.fixture
def bench():
    b = Bench()
    yield b
    b.close()


def test_is_an_actuator_group_with_si_joints(bench):
    act = bench.act
    assert isinstance(act, Actuators)
    j = act.joints[0]
    assert (j.name, j.unit, j.effort_unit, j.unit_name) == ("f1_basic_1", "m", "N", "node 1")
    assert (j.lower, j.upper) == (0.0, 0.014) and j.effort_limit == 30.0
    bench.step(3)
    assert act.verify() == []
    act.enable()
    bench.step(2)
    s = act.read(time.monotonic() + 0.5)
    assert s.joints == ("f1_basic_1", "f1_basic_2", "f1_middle")
    assert np.all(np.isfinite(s.position)) and np.all(np.isfinite(s.effort))
    assert np.all(np.isfinite(s.extra["pressure_bar"])) and not s.faults
    assert np.all(s.age_s(time.monotonic()) < 0.5)


def test_force_setpoint_presses_the_bar_to_the_force(bench):
    act, plant = bench.act, bench.station.plants[1]
    bench.step(2)
    act.command({"f1_basic_1": Setpoint(effort=10.0)})
    bench.step(600)
    s = act.read(time.monotonic() + 0.5)
    print(f"\nforce 10 N: estimate {s.value('f1_basic_1', 'effort'):.2f} N, "
          f"bar {plant.bar_force_n:.2f} N")
    # P control on an integrating plant: no steady error except what the stiction band
    # (F_R0 + c·p, about 1-2 N here) holds the estimate at.
    assert s.value("f1_basic_1", "effort") == pytest.approx(10.0, abs=1.0)
    # The nominal coefficients are not calibrated: the true force is near, not at, 10 N.
    assert plant.bar_force_n == pytest.approx(10.0, abs=3.0)


def test_position_and_velocity_setpoints(bench):
    act, plants = bench.act, bench.station.plants
    bench.step(2)
    act.command({"f1_basic_2": Setpoint(position=0.004), "f1_middle": Setpoint(velocity=0.004)})
    bench.step(round(1.5 / bench.period))   # 1.5 s whatever the profile's rate
    s = act.read(time.monotonic() + 0.5)
    print(f"\nposition 4 mm: estimate {s.value('f1_basic_2', 'position') * 1e3:.3f} mm, "
          f"true {plants[2].x_f_m * 1e3:.3f} mm; rack at 4 mm/s: {plants[3].v_a_m_s * 1e3:.2f}")
    assert s.value("f1_basic_2", "position") == pytest.approx(0.004, abs=2e-4)
    assert plants[2].x_f_m == pytest.approx(0.004, abs=1e-3)
    assert plants[3].v_a_m_s == pytest.approx(0.004, rel=0.05)
    assert s.value("f1_middle", "velocity") > 0  # the finger extends
    act.hold()
    bench.step(40)
    assert abs(plants[3].v_a_m_s) < 1e-4 and bench.station.nodes[3].enabled


@pytest.mark.parametrize("setpoint,why", [
    (Setpoint(position=0.02), "position 0.02 m outside 0..0.014"),
    (Setpoint(effort=31.0), "effort 31 N outside ±30"),
    (Setpoint(effort=-1.0), "a finger only pushes"),
    (Setpoint(velocity=math.nan), "not a finite number"),
])
def test_out_of_limit_setpoints_are_refused_before_anything_is_sent(bench, setpoint, why):
    bench.step(2)
    before = {n: node.commands_received for n, node in bench.station.nodes.items()}
    with pytest.raises(LimitError, match=why.replace("(", r"\(").replace("±", "±")):
        bench.act.command({"f1_middle": Setpoint(velocity=0.001), "f1_basic_1": setpoint})
    bench.step(2)
    after = {n: node.commands_received for n, node in bench.station.nodes.items()}
    assert after == before  # the good setpoint in the same command was not applied either


def test_stale_feedback_means_no_push_and_a_reported_fault(bench):
    act, station = bench.act, bench.station
    bench.step(2)
    act.command({"f1_basic_1": Setpoint(effort=8.0)})
    bench.step(100)
    station.nodes[1].stale = True
    bench.step(10)
    s = act.read(time.monotonic() + 0.05)
    assert any(f.joint == "f1_basic_1" and f.kind == "stale" for f in s.faults)
    assert math.isnan(s.position[0])  # stale feedback is not a measurement
    bench.step(3)
    assert station.plants[1].motor_setpoint_m_s <= 0.0  # on hold: not pushing
    with pytest.raises(LimitError, match="feedback status frozen"):
        act.command({"f1_basic_1": Setpoint(effort=8.0)})
    act.command({"f1_basic_1": Setpoint(velocity=-0.001)})  # retreating is allowed
    station.nodes[1].stale = False
    bench.step(5)
    act.command({"f1_basic_1": Setpoint(effort=8.0)})  # fresh again: accepted


def test_watchdog_is_armed_over_can_and_fires():
    b = Bench()
    try:
        b.step(2)
        # The ack comes back in the next simulated sample: advance while waiting.
        with _ticking(b):
            assert b.act.arm_watchdog(0.2) == pytest.approx(0.2)
        assert all(n.command_timeout_s == pytest.approx(0.2) for n in b.station.nodes.values())
        b.act.command({"f1_middle": Setpoint(velocity=0.003)})
        b.step(20)
        b.act.close()  # the host goes silent
        for _ in range(60):
            b.clock.advance(b.period)
        node = b.station.nodes[3]
        assert node.state is DriveState.WATCHDOG and b.station.plants[3].motor_setpoint_m_s == 0
    finally:
        b.station.close()
        b.node_bus.shutdown()


def test_safe_stop_per_policy_disables_with_torque_off():
    b = Bench(safe_state="torque_off")
    try:
        b.step(2)
        b.act.command({"f1_middle": Setpoint(velocity=0.003)})
        b.step(10)
        b.act.safe_stop()
        b.step(3)
        assert all(not n.enabled for n in b.station.nodes.values())
        assert "holding where it is" in b.act.recover("f1_middle")
        b.step(3)
        assert b.station.nodes[3].enabled  # recover holds: enabled, at rest
    finally:
        b.close()


def _ticking(b: Bench):
    """A context in which the clock advances in a thread (a DriveConfig's ack comes back
    in the node's next sample)."""
    import contextlib
    import threading

    @contextlib.contextmanager
    def run():
        stop = threading.Event()

        def tick():
            while not stop.is_set():
                b.clock.advance(b.period)
                time.sleep(0.002)
        t = threading.Thread(target=tick, daemon=True)
        t.start()
        try:
            yield
        finally:
            stop.set()
            t.join()
    return run()


def _hang(b: Bench, node_id: int = 1) -> float:
    """Arm the watchdog (0.2 s), hold 8 N on f1_basic_1, then hang its node for longer
    than ``hung_after_frames``; returns the piston estimate before the hang."""
    b.step(2)
    with _ticking(b):
        assert b.act.arm_watchdog(0.2) == pytest.approx(0.2)
    b.act.command({"f1_basic_1": Setpoint(effort=8.0)})
    b.step(100)
    x_before = float(b.act.read(time.monotonic() + 0.05).position[0])
    b.station.nodes[node_id].stale = True
    b.step(b.drives["f1_basic_1"].settings.hung_after_frames + 2)
    s = b.act.read(time.monotonic() + 0.02)
    hung = [f for f in s.faults if f.joint == "f1_basic_1" and f.kind == "hardware"]
    assert hung and hung[0].recoverable and "hung" in hung[0].message, s.faults
    return x_before


def _restored(b: Bench, x_before: float) -> None:
    node = b.station.nodes[1]
    assert node.command_timeout_s == pytest.approx(0.2)   # the armed watchdog, again
    assert node.enabled and b.station.plants[1].motor_setpoint_m_s == 0.0  # held
    s = b.act.read(time.monotonic() + 0.05)
    assert not [f for f in s.faults if f.kind == "hardware"], s.faults
    # the estimate continues where it was (the rack did not move): no jump
    assert abs(s.position[0] - x_before) < 2e-4, (s.position[0], x_before)


def test_a_hung_then_restarted_node_is_a_recoverable_fault_until_recover_restores_it():
    """Frozen for ``hung_after_frames`` -> a recoverable hardware fault (not just stale
    data); the node's restart (disabled, its watchdog back at the power-on 0.5 s) keeps
    a recoverable hardware fault until ``recover`` sends the armed watchdog again and
    holds the drive enabled where it is. Was: a stale warning only, and ``recover``
    neither noticed the restart nor restored the watchdog."""
    b = Bench()
    try:
        x_before = _hang(b)
        node = b.station.nodes[1]
        node.restart()
        assert node.command_timeout_s == pytest.approx(0.5)  # its power-on setting
        b.step(3)
        s = b.act.read(time.monotonic() + 0.05)
        lost = [f for f in s.faults if f.joint == "f1_basic_1" and f.kind == "hardware"]
        # the restart's "disabled" may be hidden by the hold already in flight: the hang
        # alone says the node may have lost its settings
        assert lost and lost[0].recoverable and "recover restores" in lost[0].message, \
            s.faults
        with _ticking(b):
            done = b.act.recover("f1_basic_1")
        assert "watchdog 0.2 s restored" in done and "holding where it is" in done, done
        b.step(3)
        _restored(b, x_before)
    finally:
        b.close()


def test_a_recover_while_the_node_hangs_restores_it_when_it_comes_back():
    """``recover`` on a node still hung refuses (recoverable), holds, and leaves the
    restore to the node's first fresh frame: after its restart the watchdog is back at
    0.2 s and no fault remains, with no second ``recover`` (the supervisor's recovery
    tries once; the node may come back later within its timeout)."""
    from handctl.errors import HardwareFault
    b = Bench()
    try:
        x_before = _hang(b)
        with pytest.raises(HardwareFault, match=r"not recovered yet.*restored when"):
            b.act.recover("f1_basic_1")
        b.step(10)   # still hung
        assert b.station.nodes[1].command_timeout_s == pytest.approx(0.2)
        b.station.nodes[1].restart()
        b.step(5)    # fresh frames: the DriveConfig goes out, the node acknowledges
        _restored(b, x_before)
    finally:
        b.close()


def test_a_node_the_host_disabled_is_not_a_restart(bench):
    """torque off by the host, then enabled again: no restart is reported."""
    act = bench.act
    bench.step(2)
    act.hold()
    bench.step(5)
    for st in act._state.values():
        st.drive.stop(disable=True)
    bench.step(5)
    act.hold()
    bench.step(5)
    s = act.read(time.monotonic() + 0.05)
    assert not [f for f in s.faults if f.kind == "hardware"], s.faults
    assert all(d.health.restarts == 0 for d in bench.drives.values())
