"""The hands as built in-process: how their devices ship, one backdoor, hand-level faults."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from firmware_sim.backdoor import BackdoorError
from firmware_sim.clock import SteppedClock
from firmware_sim.hands import HandOptions, build_hand

CONFIGS = Path(__file__).resolve().parents[3] / "configs"


def _hand(name: str, **options):
    clock = SteppedClock()
    return build_hand(CONFIGS / f"{name}.toml", HandOptions(clock=clock, wire_timing=False,
                                                            **options)), clock


def test_ruth_servos_ship_as_the_hand_is_set_up() -> None:
    hand, _clock = _hand("ruth")
    with hand:
        servos = hand.buses["dxl"].bus.servos
        for sid, mode in ((1, 3), (2, 3), (3, 5)):
            s = servos[sid]
            assert s.read_item("Shutdown") == 0x14          # factory 0x34 without Overload
            assert s.read_item("Return Delay Time") == 0     # profile: return_delay_us = 0
            assert s.read_item("Operating Mode") == mode     # profile: joint mode
            assert not s.torque_on and s.hardware_error == 0
        start = hand.world.initial_shaft_angles()
        for sid, angle in start.items():
            assert servos[sid].position_rad == pytest.approx(angle, abs=2 * math.pi / 4096)


def test_one_backdoor_with_device_world_and_hand_operations() -> None:
    hand, clock = _hand("ruth")
    with hand:
        ops = hand.backdoor.call("ops")["ops"]
        assert {"dxl.servos", "dxl.inject", "dxl.set_load", "world.truth", "world.release",
                "hand", "truth", "fault", "faults", "stats"} <= set(ops)
        assert all(ops.values())  # each has its one-line description
        info = hand.backdoor.call("hand")
        assert info["buses"]["dxl"]["kind"] == "dynamixel"
        assert info["buses"]["dxl"]["endpoint"] == hand.endpoints["dxl"]
        assert info["joints"]["tendon"] == {"bus": "dxl", "unit": 3, "model": "MX-64",
                                            "mode": "current_position"}
        assert hand.backdoor.call("dxl.servos")["servos"][2]["mode"] == 5
        json.dumps(hand.backdoor.call("truth"))
        clock.advance(0.25)
        stats = hand.backdoor.call("stats")
        assert stats["sim_s"] == pytest.approx(0.25, abs=1e-3)
        assert hand.backdoor.call("truth")["truth"] == hand.backdoor.call("world.truth")["truth"]


def test_hand_faults_act_on_the_unit_behind_a_joint_and_on_whole_buses() -> None:
    hand, _clock = _hand("ruth")
    with hand:
        door = hand.backdoor
        servos = hand.buses["dxl"].bus.servos
        reply = door.call("fault", fault="overheat", joint="tendon")
        assert reply["id"] == 3 and servos[3].hardware_error == 0x04
        door.call("fault", fault="mute", joint="palm_left")
        assert servos[1].muted and not servos[2].muted
        door.call("fault", fault="unplug", bus="dxl")
        assert not hand.buses["dxl"].bus.endpoint.connected
        assert door.call("faults") == {"faults": [
            {"fault": "overheat", "joint": "tendon", "bus": None},
            {"fault": "mute", "joint": "palm_left", "bus": None},
            {"fault": "unplug", "joint": None, "bus": "dxl"}], "unplugged": ["dxl"]}
        door.call("fault", fault="replug", bus="dxl")
        door.call("fault", fault="unmute", joint="palm_left")
        assert hand.buses["dxl"].bus.endpoint.connected and not servos[1].muted
        assert [f["fault"] for f in door.call("faults")["faults"]] == ["overheat"]
        for request, why in (({"fault": "stuck", "joint": "tendon"},
                              "not possible on the dynamixel bus 'dxl'; possible: mute"),
                             ({"fault": "overload", "joint": "thumb"}, "no joint 'thumb'"),
                             ({"fault": "overload", "bus": "dxl"}, "give 'joint'"),
                             ({"fault": "mute"}, "exactly one of 'joint'"),
                             ({"fault": 3, "bus": "dxl"}, "'fault' must be one of")):
            with pytest.raises(BackdoorError, match=why):
                door.call("fault", **request)


def test_start_faults_are_in_force_when_the_hand_is_served() -> None:
    hand, _clock = _hand("srrs", faults="overload=finger2,dxl.mute=3,unplugged=dxl")
    with hand:
        servos = hand.buses["dxl"].bus.servos
        assert servos[2].hardware_error == 0x20 and servos[3].muted
        assert not hand.buses["dxl"].bus.endpoint.connected


def test_heidari_and_tum_serve_their_own_worlds_and_buses() -> None:
    hand, clock = _hand("heidari")
    with hand:
        ops = set(hand.backdoor.call("ops")["ops"])
        assert {"maestro.state", "maestro.fault", "world.gripper", "world.place_object"} <= ops
        truth = hand.backdoor.call("truth")["truth"]
        assert truth["world"] == "heidari"
        assert truth["object"]["radius_m"] == pytest.approx(0.030)
        with pytest.raises(BackdoorError, match="mute its bus"):
            hand.backdoor.call("fault", fault="mute", joint="thumb")
    hand, clock = _hand("tum", faults="stuck=f1_middle,loadcell.dead")
    with hand:
        door = hand.backdoor
        assert door.call("loadcell.faults")["faults"]["dead"] is True
        assert hand.buses["can"].station.nodes[3].stale
        clock.advance(0.01)
        assert door.call("stats")["sim_s"] == pytest.approx(0.01)
        door.call("fault", fault="mute", bus="loadcell")
        door.call("fault", fault="unmute", bus="loadcell")
        assert door.call("loadcell.faults")["faults"]["dead"] is False
        assert door.call("can.truth", node=1)["truth"]["state"] == "disabled"
        assert "can.loadcell" not in door.call("ops")["ops"]
