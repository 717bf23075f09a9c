"""How the servos of one bus move through simulated time: alone, or with a world.

Without a world every servo integrates its own time (:meth:`ServoPhysics.process`:
1 ms ticks, rest states skipped in closed form), which costs nothing while a
hand is idle. A world (a mechanism with an object, ``firmware_sim/world/``)
couples servos -- a five-bar driven by two of them -- so with one attached
every servo of the bus advances *in lock-step, tick by tick*: each 1 ms tick
the world sees every bound servo's shaft angle and velocity and returns the
external torque on each shaft, which that tick applies.

:class:`~.bus.ServoWorld` is the protocol a world implements. Angles and torques
are on the output shaft in SI units, positive in the direction in which
Present Position increases at the factory settings (Drive Mode bit 0 clear);
the angle is 0 where Present Position is 0 with Homing Offset 0. Drive Mode
reverse and Homing Offset only change how the host *sees* the shaft, so they
do not rewire the mechanism: the world always sees the physical shaft.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from .physics import TICK_S
from .servo import SimulatedServo

if TYPE_CHECKING:
    from .bus import ServoWorld

#: Rounding slack when counting whole ticks in a span, s.
_EPS_S = 1e-9


class LockStep:
    """Advances a bus's servos by spans of simulated time (see the module docstring)."""

    def __init__(self, servos: Sequence[SimulatedServo]) -> None:
        self.servos = list(servos)
        self.world: ServoWorld | None = None
        self.bound: dict[int, SimulatedServo] = {}
        self._unbound: list[SimulatedServo] = []
        self._carry_s = 0.0
        self.ticks = 0  # lock-step ticks run (diagnostics)

    @property
    def carry_s(self) -> float:
        """Simulated time since the last whole tick (no world attached), s."""
        return self._carry_s

    def attach(self, world: ServoWorld, bound: Mapping[int, SimulatedServo]) -> None:
        """Couple ``world`` to the servos in ``bound`` (key: the ID the world uses)."""
        # All servos have seen the same whole ticks; the sub-tick remainder is kept here.
        for servo in self.servos:
            servo.carry_s = 0.0
        self.world = world
        self.bound = dict(bound)
        ids = {id(s) for s in self.bound.values()}
        self._unbound = [s for s in self.servos if id(s) not in ids]

    def detach(self) -> None:
        """Back to independent servos (with their fast-forward)."""
        for servo in self.servos:
            servo.unsettle()
        self.world = None
        self.bound = {}
        self._unbound = []

    def advance(self, dt_s: float) -> None:
        """Move every servo ``dt_s`` seconds forward."""
        world = self.world
        if world is None:
            # Servos change only at whole ticks, and every servo sees the same spans:
            # keep the remainder here and hand them whole ticks only (a request every
            # 300 µs then costs no per-servo call at all until a tick is due).
            self._carry_s += dt_s
            whole = math.floor((self._carry_s + _EPS_S) / TICK_S) * TICK_S
            if whole > 0:
                self._carry_s = max(0.0, self._carry_s - whole)
                for servo in self.servos:
                    servo.process(whole)
            return
        remaining = self._carry_s + dt_s
        bound = self.bound
        unbound = self._unbound
        while remaining >= TICK_S - _EPS_S:
            angles = {key: s.motor.position_rad for key, s in bound.items()}
            velocities = {key: s.motor.velocity_rad_s for key, s in bound.items()}
            torques = world.step(TICK_S, angles, velocities)
            for key, servo in bound.items():
                servo.tick(TICK_S, float(torques.get(key, 0.0)))
            for servo in unbound:
                servo.tick(TICK_S, 0.0)
            remaining -= TICK_S
            self.ticks += 1
        self._carry_s = max(0.0, remaining)
