"""Every world's ground truth and release through the simulator's one backdoor protocol."""

from __future__ import annotations

import json

import pytest

from firmware_sim.backdoor import Backdoor
from firmware_sim.world.bench import replay
from firmware_sim.world.ruth import RuthWorld
from firmware_sim.world.srrs import SrrsWorld
from firmware_sim.world.tum import TumWorld


@pytest.mark.parametrize("make", [RuthWorld, SrrsWorld, TumWorld])
def test_truth_and_release_over_the_backdoor(make) -> None:
    world = make()
    door = Backdoor()
    door.extend(world.backdoor_ops(), prefix="world")
    # the 3-RRS world also has the light bulb's socket (catch: hold the object for a
    # regrasp) and the operator's place (a dropped object put back)
    extra = ["world.catch", "world.place"] if make is SrrsWorld else []
    assert door.names == [*extra, "world.release", "world.truth"]
    reply = door.handle({"op": "world.truth"})
    assert reply["ok"]
    truth = json.loads(json.dumps(reply["truth"]))  # JSON all the way
    assert truth["world"] in ("ruth", "srrs", "tum")
    assert truth["object"] is not None
    door.call("world.release")
    after = door.call("world.truth")["truth"]
    released = (after["object"]["phase"] == "released" if "phase" in after["object"]
                else after["object"]["supported"] is False)
    assert released
    assert after["events"][-1]["kind"] in ("lift", "let_go")


def test_the_step_cost_replay_times_every_phase() -> None:
    world_args = [("a", (1e-3, {1: 3.14, 2: 3.14, 3: 3.14}, {})),
                  ("b", (1e-3, {1: 3.15, 2: 3.14, 3: 3.14}, {}))] * 5
    out = replay(lambda: SrrsWorld(object_spec=None), world_args, repeats=1)
    assert out["steps"] == 10
    assert set(out["phases_us"]) == {"a", "b"}
    assert out["mean_us"] > 0.0
