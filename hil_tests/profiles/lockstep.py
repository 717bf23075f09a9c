"""A whole sequence in lock-step: the simulated hand in-process on a stepped clock, the
real hand adapter on its transports, the real supervisor stepped by this loop.

What the daemon's loop does each cycle (read, observe, step, act, write), here on the
simulator's time axis, so a test of the sequence against the world's physics is
deterministic and independent of the machine's load. Observation times and sample
stamps are the simulator's clock (``t_s``), not the host's monotonic clock: the bytes
still cross the real pty or CAN bus, but a cycle takes exactly ``period_s`` of world
time. Used by the lock-step tests of the srrs and tum sequences; the daemon tests of
this directory run the same sequences in real time.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from firmware_sim.clock import SteppedClock
from firmware_sim.hands import HandOptions, SimulatedHand, build_hand
from handctl.hands.base import Hand, HandState, hand_module, profile_path
from handctl.supervisor import build as build_supervisor
from handctl.supervisor.api import Decision, Observation


class Lockstep:
    """``Lockstep("srrs")``: hand, adapter and supervisor; :meth:`run` steps them."""

    def __init__(self, profile: str, *, object_spec: str | None = None,
                 period_s: float | None = None, settle: Callable[[Hand], None] | None = None
                 ) -> None:
        self.clock = SteppedClock()
        path = profile_path(profile)
        options: dict[str, Any] = {"clock": self.clock, "wire_timing": False}
        if object_spec is not None:
            options["object_spec"] = object_spec
        #: how long a read waits for the devices, s (wall time: their threads deliver)
        self.read_wait_s = 1.0
        self.sim: SimulatedHand = build_hand(path, HandOptions(**options))
        module = hand_module(profile)
        try:
            self.hand: Hand = module.build(module.load_profile(path), dict(self.sim.endpoints))
            self.period_s = period_s or 1.0 / self.hand.loop_rate_hz
            for group in self.hand.groups.values():
                # the simulator shares this process (and its GIL): a reply may wait for a
                # thread switch, so the reply window gets 50 ms of host latency (the profile's
                # 2 ms is for a USB adapter to a separate device)
                if hasattr(group, "wait_for_new"):
                    # stepped: the frames of this step are in flight when the read starts;
                    # a read must take them, not the previous step's (TumHand's real-time
                    # loop takes the newest without waiting)
                    group.wait_for_new = True
                bus = getattr(group, "bus", None)
                if bus is not None and hasattr(bus, "host_latency_s"):
                    bus.host_latency_s = 0.05
            if settle is not None:
                settle(self.hand)
            self.hand.enable()
            self.supervisor = build_supervisor(self.hand)
        except BaseException:
            self.sim.close()
            raise
        self.t_s = 10.0
        #: a hand whose devices stream their state (CAN drives) rather than answer reads
        self.streamed = any(type(g).__name__ == "HydraulicActuators"
                            for g in self.hand.groups.values())
        for g in self.hand.groups.values():
            # stepped: a frame's wall-clock age says nothing (the host waits for the step);
            # staleness is still judged by the drives' rolling counters (as hil_tests/hands)
            for st in getattr(g, "_state", {}).values():
                drive = getattr(st, "drive", None)
                if drive is not None and hasattr(drive, "settings"):
                    drive.settings = dataclasses.replace(drive.settings, max_feedback_age_s=5.0)
        self.decisions: list[Decision] = []
        self.states: list[str] = []

    def truth(self) -> dict[str, Any]:
        """The world's ground truth."""
        out: dict[str, Any] = self.sim.backdoor.call("truth")["truth"]
        return out

    def observe(self) -> Observation:
        """One read of the hand, stamped on the world's clock, waiting up to
        :attr:`read_wait_s` for its replies or frames (a test that silences a device
        shortens it: a hung drive sends nothing, and waiting a second for it in every
        cycle made the hung-drive test take 90 s)."""
        hs = self.hand.read(time.monotonic() + self.read_wait_s)
        s = hs.sample
        stamp = np.where(np.isnan(s.stamp_s), np.nan, self.t_s)
        sample = dataclasses.replace(s, t_s=self.t_s, stamp_s=stamp)
        state = HandState(self.t_s, sample, hs.feedback, hs.estimates)
        fresh = np.array([j.feedback for j in self.hand.joints]) & ~np.isnan(sample.position)
        return Observation(self.t_s, state, fresh, 0.0, 0)

    def step(self) -> Decision:
        """One cycle: read, step the supervisor, act, write, advance the world.

        On a CAN hand the drives send their status frames as the world steps (they are
        not asked): there the world steps first and the read takes the frames it sent."""
        if self.streamed:
            self.clock.advance(self.period_s)
            self.t_s += self.period_s
        d: Decision = self.supervisor.step(self.observe())
        if d.action == "enable":
            self.hand.enable()
        elif d.action == "hold":
            self.hand.hold()
        elif d.action == "safe_stop":
            self.hand.safe_stop()
        elif d.action == "recover":
            for j in d.recover:
                self.hand.recover(j)
        if d.setpoints:
            self.hand.command(d.setpoints)
        self.decisions.append(d)
        state = str(self.supervisor.status()["state"])
        if not self.states or self.states[-1] != state:
            self.states.append(state)
        if not self.streamed:
            self._sync()
            self.clock.advance(self.period_s)
            self.t_s += self.period_s
        return d

    def _sync(self) -> None:
        """Every command sent has been taken before the world steps (a round trip; on a
        CAN hand a short wait: its frames go out at once and nothing answers them)."""
        if self.streamed:
            time.sleep(0.002)
        else:
            self.hand.read(time.monotonic() + 1.0)

    def run_until(self, done: Callable[[], bool], timeout_s: float) -> None:
        """Step until ``done()`` or ``timeout_s`` of world time, then fail with the states."""
        end = self.t_s + timeout_s
        while not done():
            if self.t_s > end:
                raise AssertionError(f"not done within {timeout_s} s of world time; states "
                                     f"{self.states}; {self.supervisor.status()['status']}")
            self.step()

    def state(self) -> str:
        return str(self.supervisor.status()["state"])

    def close(self) -> None:
        self.hand.close()
        self.sim.close()
