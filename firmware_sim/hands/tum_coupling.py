"""Drive plants and the TUM world in lock-step, 1 ms at a time, on any simulator clock.

The drive nodes run on a private :class:`~firmware_sim.clock.SteppedClock`
(the station's clock): each :meth:`PistonCoupling.tick` advances it by 1 ms —
every node dispatches the host's frames, steps its plant and sends the status
frames due — and then steps the world with every finger piston's position and
velocity; the forces the world returns load the pistons during the next tick
(``DrivePlant.external_force_n``), the coupling the world's tests use
(docs/world_tum.md: the interface carries forces only).

Who calls :meth:`tick`: with the hand on ``REAL_TIME`` a thread keeps the
inner clock at the wall clock (waking every millisecond, catching up in whole
ticks and recording how far behind it fell); with the hand on a stepped clock
every ``advance`` of that clock runs the ticks it covers.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

from firmware_sim.clock import Clock, SteppedClock
from firmware_sim.devices.hydraulic.plant import DrivePlant

log = logging.getLogger(__name__)

TICK_S = 1e-3


class PistonCoupling:
    """Steps ``inner`` (the station's clock) and ``world`` together (module docstring).

    ``plants`` are the drive plants by node id; ``held`` nodes are not on a
    finger (their hose is on the bending bar): the world sees their piston
    standing at ``held[node]`` and their plant feels no finger force.
    ``after_tick`` runs after every tick (the TUM hand: the slcan link hands
    the frames of that tick to the pty in one chain).
    """

    def __init__(self, world: Any, plants: Mapping[int, DrivePlant], inner: SteppedClock,
                 outer: Clock, held: Mapping[int, float] | None = None,
                 after_tick: Callable[[], object] | None = None) -> None:
        self.world = world
        self.after_tick = after_tick
        self.plants = dict(plants)
        self.inner = inner
        self.held = dict(held or {})
        self.ticks = 0
        #: how far the simulation fell behind the wall clock at worst, s (real time)
        self.max_lag_s = 0.0
        self.late_wakeups = 0
        self._lock = threading.Lock()
        self._carry_s = 0.0
        self._outer_last = outer.now()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        inner.on_advance(self._step_world)  # after the nodes: they registered first
        on_advance = getattr(outer, "on_advance", None)
        if outer.realtime or not callable(on_advance):
            self._thread = threading.Thread(target=self._run, name="tum-world", daemon=True)
            self._thread.start()
        else:
            on_advance(self._follow)

    def _step_world(self, now: float) -> None:
        held = self.held
        pistons = {n: ((held[n], 0.0) if n in held else (p.x_f_m, p.v_f_m_s))
                   for n, p in self.plants.items()}
        loads = self.world.step(TICK_S, pistons)
        for n, p in self.plants.items():
            if n not in held:
                p.external_force_n = float(loads.get(n, 0.0))

    def tick(self) -> None:
        """1 ms: nodes and plants (the inner clock's listeners), then the world."""
        with self._lock:
            self.inner.advance(TICK_S)
            self.ticks += 1
            if self.after_tick is not None:
                self.after_tick()

    def _follow(self, now: float) -> None:
        """The outer stepped clock moved: run the whole ticks it covers."""
        self._carry_s += now - self._outer_last
        self._outer_last = now
        while self._carry_s >= TICK_S - 1e-9:
            self._carry_s -= TICK_S
            self.tick()

    def _run(self) -> None:
        t0 = time.monotonic()
        done = 0
        while not self._stop.is_set():
            due = int((time.monotonic() - t0) / TICK_S)
            if due - done > 1:
                self.late_wakeups += 1
            try:
                while done < due and not self._stop.is_set():
                    self.tick()
                    done += 1
            except Exception:  # a world bug must not stop the drives; logged, then it goes on
                log.exception("TUM world tick failed")
                done = due
            lag = time.monotonic() - t0 - done * TICK_S
            self.max_lag_s = max(self.max_lag_s, lag)
            self._stop.wait(max(0.0, t0 + (done + 1) * TICK_S - time.monotonic()))

    @property
    def sim_time_s(self) -> float:
        """Simulated time of the drives and the world since start, s."""
        return self.ticks * TICK_S

    def close(self) -> None:
        """Stop the real-time thread (idempotent)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
