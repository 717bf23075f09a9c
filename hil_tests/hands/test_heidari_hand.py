"""The simulated Heidari gripper through its real port: handctl's Maestro driver on the pty.

The grasp is the seed's open-loop close (seed 001; issue 14 §1): wind both
tendons to the profile's excursion at a set speed and hold. The hand has no
feedback, so whether the object is held is known only from the world's
backdoor. The world holds the object fixed (a planar, quasi-static gripper:
docs/heidari_gripper.md), so what moves with the mechanism is the fingers: the
tendon the servos wind is the excursion the host's calibration commanded.
"""

from __future__ import annotations

import math
import time

import pytest

from handctl.drivers.maestro import MaestroTimeout
from handctl.drivers.maestro_actuators import MaestroActuators


@pytest.mark.backdoor("maestro")
def test_the_open_loop_grasp_encloses_the_default_cylinder(heidari) -> None:
    hand, driver, _maestro, _advance = heidari()
    result = driver.open_loop_grasp(release=False)
    truth = hand.backdoor.call("truth")["truth"]
    assert truth["encloses"], truth
    assert {c["finger"] for c in truth["contacts"] if c["force_n"] > 0.1} == {"thumb", "index"}
    assert result.open_loop


@pytest.mark.backdoor("maestro")
def test_the_fingers_wind_the_tendon_the_host_commanded(heidari) -> None:
    """Free closing (no object): each servo shaft stands where the host's calibration puts
    the commanded excursion, so the world's tendon is wound by that much (within the
    MG995's dead band, ~0.5°, and the calibration's fit)."""
    hand, driver, _maestro, _advance = heidari(object_spec="cylinder:r=5mm,h=80mm")
    excursion_mm = 3.0
    driver.open_loop_grasp(excursion_mm=excursion_mm, release=False)
    pulley_m = driver.profile.model.pulley_radius_m
    for finger, channel in driver.profile.channels.items():
        state = hand.backdoor.call("maestro.channel", channel=channel)
        open_deg = driver.excursion_to_angle_deg(finger, 0.0)
        wound_m = abs(state["shaft_angle_rad"] - math.radians(open_deg)) * pulley_m
        assert wound_m * 1e3 == pytest.approx(excursion_mm, abs=0.1)


@pytest.mark.backdoor("maestro")
def test_a_cylinder_too_large_is_pushed_by_the_fingertips_not_enclosed(heidari) -> None:
    hand, driver, _maestro, _advance = heidari(object_spec="cylinder:r=50mm,h=80mm")
    driver.open_loop_grasp(release=False)
    truth = hand.backdoor.call("truth")["truth"]
    assert not truth["encloses"]
    assert truth["max_gap_deg"] >= 180.0


@pytest.mark.backdoor("maestro")
def test_a_muted_maestro_is_silent_on_the_port(heidari) -> None:
    hand, _driver, maestro, _advance = heidari()
    actuators = MaestroActuators(maestro)
    assert not actuators.read(time.monotonic() + 0.5).faults
    hand.backdoor.call("fault", fault="mute", bus="maestro")
    with pytest.raises(MaestroTimeout):
        maestro.get_errors()
    sample = actuators.read(time.monotonic() + 0.5)
    assert [f.kind for f in sample.faults] == ["timeout"]
    hand.backdoor.call("fault", fault="unmute", bus="maestro")
    assert not actuators.read(time.monotonic() + 0.5).faults


@pytest.mark.backdoor("maestro")
def test_a_pulled_cable_is_silence_and_commands_do_not_arrive(heidari) -> None:
    hand, driver, maestro, _advance = heidari(object_spec="cylinder:r=5mm,h=80mm")
    hand.backdoor.call("fault", fault="unplug", bus="maestro")
    target = driver.excursion_to_pulse_us("index", 3.0)
    maestro.set_target_us(driver.profile.channels["index"], target)  # lost on the cable
    with pytest.raises(MaestroTimeout):
        maestro.get_errors()
    hand.backdoor.call("fault", fault="replug", bus="maestro")
    channel = hand.backdoor.call("maestro.channel", channel=driver.profile.channels["index"])
    assert channel["target_us"] != pytest.approx(target)
    assert maestro.get_errors() is not None
