"""Benchmark the supervisors' step cost; prints one JSON object.

    .venv/bin/python tools/bench_supervisor.py [--repeat 5] [--steps 2000]

Per hand (offline joint tables, the hand's default model and parameters),
each supervisor is walked through its grasp sequence on an observation
stream from an ideal-servo rule (the joints reach their goals; a rigid
object stops the closing joints), then held, and timed with
``time.perf_counter``:

* ``steady_us``: µs per ``step`` while holding a grasp (the cycle a 200 Hz loop
  runs most): median over ``--repeat`` blocks of ``--steps`` steps, with the
  blocks' range;
* ``sequence_us``: over every step of a whole grasp sequence (pre-shape to
  holding), the median, p99 and max µs — the max is a transition cycle or a
  grasp-check stage (one solver call);
* ``check_stages_ms``: the cost of each grasp-check stage's cycle, ms;
* ``request_ms``: planning a request in the caller's thread (RUTH ``move_to``,
  3-RRS ``rotate`` of 45° in three cycles, TUM ``move_to``), ms.

Timings on a shared machine are noisy: compare ratios; the lead re-runs on a
quiet machine.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from handctl.actuator import Sample
from handctl.hands.base import Hand, HandState
from handctl.hands.heidari import DEFAULT_PROFILE, load_profile
from handctl.hands.tum_model import TumModel
from handctl.supervisor import build
from handctl.supervisor.api import Decision, Observation
from handctl.supervisor.offline import offline_hand

DT_S = 0.005


class Stream:
    """Observations from an ideal-servo rule; ``stop`` holds joints at an object."""

    def __init__(self, hand: Hand, stop: Callable[[str, float], float | None]) -> None:
        self.hand, self.names = hand, hand.joint_names
        n = len(self.names)
        self.pos, self.eff = np.zeros(n), np.zeros(n)
        self.fb = np.array([j.feedback for j in hand.joints])
        self.stop = stop
        self.t = 10.0

    def obs(self) -> Observation:
        pos = np.where(self.fb, self.pos, np.nan)
        eff = np.where(self.fb, self.eff, np.nan)
        stamp = np.where(self.fb, self.t, np.nan)
        s = Sample(self.t, self.names, pos, np.zeros(len(pos)), eff, stamp)
        return Observation(self.t, HandState(self.t, s, bool(self.fb.any())), self.fb.copy())

    def apply(self, d: Decision) -> None:
        self.t += DT_S
        for name, sp in d.setpoints.items():
            k = self.names.index(name)
            if sp.position is None:
                self.eff[k] = sp.effort or 0.0
                continue
            block = self.stop(name, sp.position)
            self.pos[k] = sp.position if block is None else block
            self.eff[k] = (sp.effort or 5.0) if block is not None else 0.02


def _timed(sup: Any, stream: Stream, steps: int) -> list[float]:
    out = []
    for _ in range(steps):
        obs = stream.obs()
        t0 = time.perf_counter()
        d = sup.step(obs)
        out.append((time.perf_counter() - t0) * 1e6)
        stream.apply(d)
    return out


def _rig(hand_name: str) -> tuple[Any, Stream]:
    model = load_profile(DEFAULT_PROFILE).model if hand_name == "heidari" else None
    hand = offline_hand(hand_name, model)
    sup: Any = build(hand)
    if hand_name == "ruth":
        stream = Stream(hand, lambda j, p: 2.0 if j == "tendon" and p > 2.0 else None)
        stream.pos[:] = [math.radians(120.0), math.radians(60.0), 0.3]
    elif hand_name == "srrs":
        stream = Stream(hand, lambda j, p: 0.0 if p > 0.0 and sup.state in (
            "closing", "checking", "holding") else None)
    elif hand_name == "tum":
        m = TumModel()
        centre = np.array([0.0, 0.0, 0.075])

        def stop_tum(j: str, p: float) -> float | None:
            return None  # the finger-level rule is applied below (a tip meets the sphere)
        stream = Stream(hand, stop_tum)
        stream.pos[:] = 0.003
        base_apply = stream.apply

        def apply(d: Decision) -> None:
            base_apply(d)
            for k in range(4):
                sl = slice(3 * k, 3 * k + 3)
                a = m.angles(stream.pos[sl])
                tip = m.tip(k, (a.flexion_rad, a.abduction_rad, a.middle_rad))
                if np.linalg.norm(tip - centre) < 0.03 and sup.state == "vertical_closing":
                    stream.eff[sl] = 5.0
        stream.apply = apply  # type: ignore[method-assign]
    else:
        stream = Stream(hand, lambda j, p: None)
    return sup, stream


def bench_hand(name: str, repeat: int, steps: int) -> dict[str, Any]:
    sup, stream = _rig(name)
    stream.apply(sup.step(stream.obs()))
    sup.request("grasp", {})
    seq: list[float] = []
    stages: list[float] = []
    for _ in range(4000):
        in_check = sup.state == "checking"
        cost = _timed(sup, stream, 1)[0]
        seq.append(cost)
        if in_check:
            stages.append(cost / 1e3)
        if sup.state == "holding":
            break
    if sup.state != "holding":
        raise RuntimeError(f"{name}: the sequence did not reach holding: {sup.status()}")
    blocks = [statistics.median(_timed(sup, stream, steps)) for _ in range(repeat)]
    out: dict[str, Any] = {
        "steady_us": round(statistics.median(blocks), 1),
        "steady_us_range": [round(min(blocks), 1), round(max(blocks), 1)],
        "sequence_steps": len(seq),
        "sequence_us": {"median": round(statistics.median(seq), 1),
                        "p99": round(float(np.percentile(seq, 99)), 1),
                        "max": round(max(seq), 1)},
        "check_stages_ms": [round(s, 2) for s in stages],
    }
    t0 = time.perf_counter()
    if name == "ruth":
        x, y, phi = sup.model.pose(stream.pos[0], stream.pos[1])
        sup.request("move_to", {"pose": [x + 5.0, y + 5.0, math.degrees(phi) + 5.0]})
    elif name == "srrs":
        # about x: about +z a grasp carries only ~2° (docs/hand_sequences.md)
        sup.request("rotate", {"axis": [1.0, 0.0, 0.0], "angle_deg": 45.0})
    elif name == "tum":
        sup.request("move_to", {"offset_mm": [0.0, 0.0, 2.0]})
    if name != "heidari":
        out["request_ms"] = round((time.perf_counter() - t0) * 1e3, 1)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--steps", type=int, default=2000)
    args = p.parse_args()
    result = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                          "load_1min": os.getloadavg()[0]},
              "loop_period_us": DT_S * 1e6,
              "hands": {h: bench_hand(h, args.repeat, args.steps)
                        for h in ("ruth", "srrs", "heidari", "tum")}}
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
