"""The TUM hydraulic hand's grasp pattern (seed 004 Fig. 6.10); the chart is in :mod:`.tum_chart`.

Positions are finger pistons x_F (m), efforts finger forces F_K (N), both as
the drives' oil model estimates them (seed 004 eq. 6.4). Positioning,
curling, vertical closing and opening are position control
(``Setpoint(position=x_F)``). A fingertip touches when one of its drives'
force estimates has risen by ``contact_force_n`` above its lowest value of the
vertical closing (a rise, not a level: :meth:`TumSupervisor.all_in_contact`);
that finger then stops.

The grasp check, one test per cycle: Edwards's stability and finite-friction
closure on the four fingertip contacts (normals towards their centroid),
then the force distribution of seed 004 §6.2 for the object's weight
(:class:`~handctl.grasp.force_distribution.ForceSolver`, least maximum finger
force, then least Σ|f|², every normal force ≥ ``min_normal_force_n``), mapped
onto the twelve pistons by :meth:`~handctl.hands.tum_model.TumModel.cylinder_forces`;
a piston force below 0 (the cylinders are single acting) or above its limit
rejects the grasp. Hold is force control on the oil-model estimates:
``Setpoint(effort=F_K)`` per drive, the force law running in the drive
adapter (:mod:`handctl.drivers.hydraulic_control`).

Manipulation (``move_to`` with ``offset_mm``) translates the grasp: the
request plans equal fingertip steps (finger IK per step, targets
``squeeze_m`` inside the object so the fingers keep pressing), the pistons'
forces for the held tip forces at every step, and refuses a plan that
leaves a limit. The steps go out as ``Setpoint(position=x_F, effort=F_K)``:
position control with the force as its limit, the hydraulic counterpart of
current-based position mode.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from statemachine import StateChart

from handctl.actuator import Setpoint
from handctl.errors import LimitError
from handctl.grasp.force_distribution import ForceSolver, GraspInfeasibleError, gravity_wrench
from handctl.hands.tum_model import DRIVES, FINGER_NAMES, TumModel
from handctl.supervisor.checks import StagedCheck
from handctl.supervisor.params import FaultParams
from handctl.supervisor.phases import HandSpec, guard
from handctl.supervisor.sequence import SequenceSupervisor
from handctl.supervisor.signals import Debounce
from handctl.supervisor.tum_chart import TumChart, TumParams
from handctl.supervisor.tum_hold import ForceHold
from handctl.supervisor.tum_manipulating import ManipulatingPhase
from handctl.supervisor.tum_plan import TumHeld, TumMove, check_forces

N_FINGERS = len(FINGER_NAMES)


def _drives(k: int) -> tuple[str, str, str]:
    return DRIVES[3 * k], DRIVES[3 * k + 1], DRIVES[3 * k + 2]


class TumSupervisor(ManipulatingPhase, SequenceSupervisor[TumParams]):
    """Supervisor of the TUM hand (twelve drives ``f1_basic_1`` .. ``f4_middle``)."""

    hand_name: ClassVar[str] = "tum"
    chart_class: ClassVar[type[StateChart]] = TumChart
    required_joints: ClassVar[tuple[str, ...]] = DRIVES

    def __init__(self, hand: HandSpec, params: TumParams | None = None,
                 faults: FaultParams | None = None) -> None:
        super().__init__(hand, params or TumParams(), faults)
        self.model = hand.model if isinstance(hand.model, TumModel) else TumModel()
        m, p = self.model, self.params
        self.neutral = np.tile(m.positions(0.0, 0.0, 0.0), N_FINGERS)
        self.curled = np.concatenate([m.positions(0.0, 0.0, c) for c in p.curl_middle_rad])
        self.flexed = np.concatenate([m.positions(m.finger.flexion_range_rad[1], 0.0, c)
                                      for c in p.curl_middle_rad])
        for name, pos in (("neutral", self.neutral), ("curled", self.curled),
                          ("flexed", self.flexed)):
            for d, x in zip(DRIVES, pos, strict=True):
                j = self.joint[d]
                if not j.lower <= x <= j.upper:
                    raise ValueError(f"the {name} pose needs {d} at {x * 1e3:.2f} mm, outside "
                                     f"{j.lower * 1e3:g}..{j.upper * 1e3:g} mm")
        self.solver = ForceSolver()
        # compile the 4-contact program now (~0.1-0.3 s), not in a control cycle
        self.solver.solve(0.03 * np.eye(3)[[0, 1, 0, 1]] * [[1], [1], [-1], [-1]],
                          -np.eye(3)[[0, 1, 0, 1]] * [[1], [1], [-1], [-1]], 1.0,
                          *gravity_wrench(0.1))
        self.touch = [Debounce() for _ in FINGER_NAMES]
        self.in_contact = [False] * N_FINGERS
        self.slip_watch = Debounce()
        #: the hold's dead band: drives at their force stand still (:mod:`.tum_hold`)
        self.force_hold = ForceHold(DRIVES, p.hold_rest_band_n, p.hold_resume_band_n)
        self.held: TumHeld | None = None
        self.mass_hint: float | None = None
        self.f_min = p.min_normal_force_n
        self.move: TumMove | None = None
        self.path_index = 0
        #: per drive, the lowest force estimate of the present vertical closing, N
        self.floor_n = np.full(len(DRIVES), np.inf)
        #: the pistons' drift from the checked grasp when a manipulation starts, m
        self.move_base = np.zeros(len(DRIVES))

    # -- requests -----------------------------------------------------------------------------
    def plan_grasp(self, values: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        f_min = float(values.get("min_normal_force_n", self.params.min_normal_force_n))
        return (values.get("object_mass_kg"), f_min), {}

    def accept_grasp(self, plan: Any) -> None:
        self.mass_hint, self.f_min = plan
        self.held, self.move, self.outcome = None, None, ""

    # -- setpoints ---------------------------------------------------------------------------
    def _x(self) -> np.ndarray:
        return np.array([self.value(d, "position") for d in DRIVES])

    def _forces(self) -> np.ndarray:
        return np.array([self.value(d, "effort") for d in DRIVES])

    def _ramp_to(self, targets: np.ndarray, speed: float,
                 only: tuple[int, ...] | None = None) -> dict[str, Setpoint]:
        out = {}
        for i, d in enumerate(DRIVES):
            x = self.ramp(d, float(targets[i]), speed) if only is None or i in only \
                else self.setpoint.get(d, float(targets[i]))
            self.setpoint[d] = x
            out[d] = Setpoint(position=x)
        return out

    def _at(self, targets: np.ndarray) -> tuple[bool, dict[str, Any]]:
        err = float(np.max(np.abs(self._x() - targets)))
        return err <= self.params.reach_tolerance_m, {"max_error_mm": err * 1e3}

    # -- phases ------------------------------------------------------------------------------
    def enter_idle(self) -> None:
        self.anchor(*DRIVES)

    def act_idle(self) -> dict[str, Setpoint]:
        return {}

    def enter_positioning(self) -> None:
        self.anchor(*DRIVES)

    resume_positioning = enter_positioning

    def act_positioning(self) -> dict[str, Setpoint]:
        return self._ramp_to(self.neutral, self.params.stroke_speed_m_s)

    @guard
    def at_neutral(self) -> tuple[bool, dict[str, Any]]:
        return self._at(self.neutral)

    enter_closing = enter_positioning
    resume_closing = enter_positioning

    def act_closing(self) -> dict[str, Setpoint]:
        return self._ramp_to(self.curled, self.params.stroke_speed_m_s)

    @guard
    def at_curl(self) -> tuple[bool, dict[str, Any]]:
        return self._at(self.curled)

    def enter_vertical_closing(self) -> None:
        self.anchor(*DRIVES)
        for d in self.touch:
            d.reset()
        self.in_contact = [False] * N_FINGERS
        self.floor_n = np.full(len(DRIVES), np.inf)

    def resume_vertical_closing(self) -> None:
        self.anchor(*DRIVES)
        self.carry(*self.touch)    # fingers found in contact before the hold stay so

    def act_vertical_closing(self) -> dict[str, Setpoint]:
        moving = tuple(i for k in range(N_FINGERS) if not self.in_contact[k]
                       for i in (3 * k, 3 * k + 1))
        return self._ramp_to(self.flexed, self.params.approach_speed_m_s, moving)

    @guard
    def all_in_contact(self) -> tuple[bool, dict[str, Any]]:
        """Every fingertip touches: its force estimate has risen by ``contact_force_n``
        above the lowest estimate of this phase, for ``contact_dwell_s``.

        A rise, not a level: at rest the oil model holds the value of its last moving
        branch (the stiction play of seed 004 Fig. 6.7), which may lie anywhere in the
        friction band (2 F_R, 2-3 N here) above the truth; a finger that starts moving
        forward without touching comes down to the rising branch (free motion: about
        0.5 N, the seal's viscous part the oil model does not have). Measured against
        the world's truth in hil_tests/profiles/test_tum_lockstep.py."""
        p = self.params
        f = self._forces()
        known = ~np.isnan(f)
        self.floor_n[known] = np.minimum(self.floor_n[known], f[known])
        rise = np.where(known & np.isfinite(self.floor_n), f - self.floor_n, -np.inf)
        peak = rise.reshape(N_FINGERS, 3).max(axis=1)
        for k in range(N_FINGERS):
            if not self.in_contact[k] and self.touch[k].update(
                    self.t_s, bool(peak[k] >= p.contact_force_n), p.contact_dwell_s):
                self.in_contact[k] = True
        return all(self.in_contact), {"contact": list(self.in_contact),
                                      "peak_rise_n": np.where(np.isfinite(peak), peak,
                                                              np.nan).tolist(),
                                      "threshold_n": p.contact_force_n}

    @guard
    def closed_empty(self) -> tuple[bool, dict[str, Any]]:
        x = self._x().reshape(N_FINGERS, 3)
        end = self.flexed.reshape(N_FINGERS, 3)
        done = [not self.in_contact[k] and float(np.max(np.abs(x[k, :2] - end[k, :2])))
                <= self.params.reach_tolerance_m for k in range(N_FINGERS)]
        if any(done):
            self.outcome = f"no object: finger {FINGER_NAMES[done.index(True)]} flexed fully " \
                           "without a contact"
        return any(done), {"flexed_without_contact": done}

    # checking: one test per cycle ----------------------------------------------------------
    def enter_checking(self) -> None:
        # a drive whose reading missed this cycle counts where it was last commanded (its
        # NaN would end in a KinematicsError that latches the supervisor)
        x = self._x()
        for i in np.flatnonzero(~np.isfinite(x)):
            x[i] = self.setpoint.get(DRIVES[i], float(self.neutral[i]))
        x = x.reshape(N_FINGERS, 3)
        q = np.array([[a.flexion_rad, a.abduction_rad, a.middle_rad]
                      for a in (self.model.angles(x[k]) for k in range(N_FINGERS))])
        tips = np.array([self.model.tip(k, q[k]) for k in range(N_FINGERS)])
        points, normals, centre = self.model.contacts(tips)
        mass = self.model.object_mass_kg if self.mass_hint is None else self.mass_hint
        held = TumHeld(q, tips, normals, centre, mass, StagedCheck([]))
        m = self.model

        def closure() -> tuple[bool, Any]:
            margin = m.closure_margin(points, normals)
            return margin > self.params.min_closure_margin, {"margin": margin, "mu": m.mu}

        def distribution() -> tuple[bool, Any]:
            try:
                d = self.solver.solve(points, normals, m.mu,
                                      *gravity_wrench(mass, down=self.params.gravity_down),
                                      f_min=self.f_min)
            except GraspInfeasibleError as exc:
                return False, f"{exc.blocking}: {exc.why}"
            pistons = np.concatenate([m.cylinder_forces(k, q[k], d.forces[k])
                                      for k in range(N_FINGERS)])
            try:
                check_forces(pistons)
                self.hand.check({dr: Setpoint(effort=float(f))
                                 for dr, f in zip(DRIVES, pistons, strict=True)})
            except LimitError as exc:
                return False, str(exc)
            held.tip_forces_n, held.piston_forces_n = d.forces, pistons
            return True, {"max_tip_force_n": d.max_force,
                          "max_piston_force_n": float(np.max(pistons)), "mass_kg": mass}

        held.check = StagedCheck([("edwards_stable", lambda: (m.edwards_stable(points, normals),
                                                              "mu -> inf")),
                                  ("force_closure", closure),
                                  ("force_distribution", distribution)])
        self.held = held
        self.anchor(*DRIVES)

    def act_checking(self) -> dict[str, Setpoint]:
        assert self.held is not None
        if self.in_phase_s() > 0.0:  # one test per cycle, none in the entry cycle
            self.held.check.advance(self.worker)
        return {d: Setpoint(position=self.setpoint[d]) for d in DRIVES if d in self.setpoint}

    @guard
    def grasp_ok(self) -> tuple[bool, dict[str, Any]]:
        c = self.held.check if self.held else None
        return (c is not None and c.done and c.passed), (c.as_dict() if c else {})

    @guard
    def grasp_rejected(self) -> tuple[bool, dict[str, Any]]:
        c = self.held.check if self.held else None
        bad = c is not None and c.done and not c.passed
        if bad and c is not None:
            self.outcome = f"grasp rejected: {c.summary()}"
        return bad, (c.as_dict() if c else {})

    # holding: force control on the oil-model estimates ---------------------------------------
    def resume_checking(self) -> None:
        """After a hold: keep the grasp found before it."""
        if self.held is None:
            self.enter_checking()

    def enter_holding(self) -> None:
        self.slip_watch.reset()
        self.force_hold.reset()

    def resume_holding(self) -> None:
        self.carry(self.slip_watch)
        self.force_hold.reset()   # after a hold or a recovery: control to the forces again

    def _hold_forces(self) -> dict[str, Setpoint]:
        assert self.held is not None and self.held.piston_forces_n is not None
        f = self.held.piston_forces_n
        now = self._forces()
        err = np.abs(now - f)
        worst = int(np.nanargmax(np.where(np.isnan(err), -np.inf, err)))
        self.sequence_warning = (f"{DRIVES[worst]} force {now[worst]:.1f} N, set "
                                 f"{f[worst]:.1f} N" if err[worst] > self.params.force_tolerance_n
                                 else "")
        return self.force_hold.setpoints(f, now)

    def act_holding(self) -> dict[str, Setpoint]:
        return self._hold_forces()

    @guard
    def contact_lost(self) -> tuple[bool, dict[str, Any]]:
        f = self._forces().reshape(N_FINGERS, 3)
        # a finger whose drives all missed this read is unknown, not lost (staleness is
        # the fault part's: fault_hold); -inf here read as a slip and latched the safe state
        known = ~np.all(np.isnan(f), axis=1)
        peak = np.max(np.where(np.isnan(f), -np.inf, f), axis=1)
        lost = bool(np.any(known & (peak < self.params.contact_lost_force_n)))
        ok = self.slip_watch.update(self.t_s, lost, self.params.slip_dwell_s)
        if ok:
            self.reason = self.outcome = f"slip: finger peak forces {np.round(peak, 2).tolist()} N"
        return ok, {"peak_force_n": np.where(known, peak, np.nan).tolist(),
                    "lost_below_n": self.params.contact_lost_force_n}

    # opening ---------------------------------------------------------------------------------
    def enter_vertical_opening(self) -> None:
        self.anchor(*DRIVES)
        self.move = None
        self.sequence_warning = ""

    resume_vertical_opening = enter_vertical_opening

    def act_vertical_opening(self) -> dict[str, Setpoint]:
        basic = tuple(i for k in range(N_FINGERS) for i in (3 * k, 3 * k + 1))
        return self._ramp_to(self.neutral, self.params.stroke_speed_m_s, basic)

    @guard
    def basic_open(self) -> tuple[bool, dict[str, Any]]:
        x = self._x().reshape(N_FINGERS, 3)[:, :2]
        err = float(np.max(np.abs(x - self.neutral.reshape(N_FINGERS, 3)[:, :2])))
        return err <= self.params.reach_tolerance_m, {"max_error_mm": err * 1e3}

    enter_opening = enter_vertical_opening
    resume_opening = enter_vertical_opening

    def act_opening(self) -> dict[str, Setpoint]:
        return self._ramp_to(self.neutral, self.params.stroke_speed_m_s)

    @guard
    def fingers_open(self) -> tuple[bool, dict[str, Any]]:
        ok, values = self._at(self.neutral)
        if ok:
            self.held = None
        return ok, values

    def enter_safe(self) -> None:
        self.move = None

    # -- resume, status ---------------------------------------------------------------------
    def can_resume(self, phase: str) -> tuple[bool, dict[str, Any]]:
        """Held phases resume only if every finger still presses on the object."""
        if phase not in ("checking", "holding", "manipulating"):
            return True, {"phase": phase}
        f = self._forces().reshape(N_FINGERS, 3)
        peak = np.nanmax(np.where(np.isnan(f), -np.inf, f), axis=1)
        ok = bool(np.all(peak >= self.params.contact_force_n)) and self.held is not None
        if not ok:
            self.outcome = f"grasp lost during recovery (peak forces {np.round(peak, 2)} N)"
        return ok, {"phase": phase, "peak_force_n": peak.tolist()}

    def describe_state(self) -> str:
        h = self.held
        if self.state in ("checking", "holding", "manipulating") and h is not None:
            text = h.check.summary()
            if self.state == "manipulating" and self.move is not None:
                text += f"; step {self.path_index}/{len(self.move.positions) - 1}"
            return text
        if self.state == "vertical_closing":
            return f"in contact: {sum(self.in_contact)} of {N_FINGERS} fingers"
        return self.outcome

    def progress(self) -> dict[str, Any]:
        out: dict[str, Any] = {"outcome": self.outcome}
        h = self.held
        if h is not None:
            out["grasp"] = {"tips_mm": (h.tips_m * 1e3).tolist(), "mass_kg": h.mass_kg,
                            "piston_forces_n": None if h.piston_forces_n is None
                            else h.piston_forces_n.tolist(), **h.check.as_dict()}
        if self.state == "holding":
            out["hold"] = self.force_hold.as_dict()   # which drives stand still
        if self.move is not None:
            out["path"] = {"index": self.path_index, "steps": len(self.move.positions) - 1}
        return out
