"""The 3-RRS spherical hand world (seeds/002): three RRS fingers and an object.

Three XM430-W350 turn the R1 joints (a :class:`~firmware_sim.world.base.ServoWorld`,
through gears of ratio n_i: θ1 = direction·(shaft − home)/n_i). Each leg's
R2 joint is passive, held at β_init by return springs (seed §IV) and relaxed
every step to the balance of its spring and the fingertip force (one Newton
step, the pad's stiffness along the R2 motion included). The fingertips are
point contacts with friction (seed §III.A, μ = 1): rubber pads with an
elastic-Coulomb law (:mod:`.contact`), so a contact force that leaves its
friction cone slips, and a contact that would have to pull opens.

The object is a free rigid body (:mod:`.rigid`), held where it was put by the
operator (seed §V.A: "held approximately at the home position, while the
actuators closed the fingers around the object in torque control mode") until
all three fingertips press with ``lift_force_n`` and the motors have been still
for ``lift_after_s`` with no finger pushed back to its open stop (or
:meth:`SrrsWorld.let_go`); the operator's support then fades over RELEASE_S.
From then on only the fingertips and gravity act: while the contacts stick, the
object moves as the platform of the 3-RRS mechanism — it turns about the fixed
centre O when the motors turn (the pads' compliance allows a small departure).
With every contact open for ``drop_after_s`` the object is dropped and leaves
the scene. Phases (``truth()["object"]["phase"]``): placed, released, dropped.

Loads on the servos: the R1 moment of the fingertip force, ``−f·(u × t)``, a
stiff stop beyond the gear sector, viscous gear-train loss. Realism switch
``backlash`` (off by default): 15 arcmin of gear play between each shaft and its
R1 joint (X-series e-manual).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from firmware_sim.world import srrs_truth
from firmware_sim.world.base import RELEASE_S, Backlash, EventLog, locked, new_lock, parse_realism
from firmware_sim.world.contact import PointContact
from firmware_sim.world.objects import Body, ObjectSpec, parse_object_spec
from firmware_sim.world.rigid import RigidBody
from firmware_sim.world.srrs_legs import Vec, design_legs
from firmware_sim.world.srrs_params import SrrsParams

REALISM = {"backlash": "15 arcmin gear play between each XM430 shaft and its R1 joint "
                       "(ROBOTIS e-manual, X-series 430)"}


class SrrsWorld:
    """3-RRS hand + object, stepped by the servo bus (see the module docstring)."""

    def __init__(self, servo_ids: Iterable[int] = (1, 2, 3),
                 object_spec: str | ObjectSpec | None = "default",
                 realism: str | Iterable[str] | None = None,
                 params: SrrsParams | None = None,
                 offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 auto_let_go: bool = True) -> None:
        self.params = p = params or SrrsParams.load()
        self.lock = new_lock()
        ids = tuple(servo_ids)
        if len(ids) != 3 or len(set(ids)) != 3:
            raise ValueError(f"servo_ids must be three distinct IDs (fingers 1-3), got {ids}")
        self.ids = ids
        self.realism = parse_realism(realism, REALISM, "srrs")
        play = p.backlash_rad if "backlash" in self.realism else 0.0
        self._backlash = [Backlash(play) for _ in ids]
        self.legs, self.home_contacts = design_legs(
            p.r_sph_m, p.l1_ratio, p.beta0_rad, p.azimuths_rad, p.design_diameter_m,
            p.axis_turn)
        self.events = EventLog()
        self.t_s = 0.0
        self.auto_let_go = auto_let_go
        self.theta1 = [p.open_theta1_rad] * 3
        self.beta = [leg.beta0 for leg in self.legs]
        self.tips: list[Vec] = [leg.tip(t, b) for leg, t, b in
                                zip(self.legs, self.theta1, self.beta, strict=True)]
        self.pads = [PointContact(f"finger{i + 1}") for i in range(3)]
        self.forces: list[Vec] = [(0.0, 0.0, 0.0)] * 3  # on the object, hand frame, N
        self._normals: list[Vec] = [(0.0, 0.0, 1.0)] * 3  # pads' outward normals, hand frame
        self.loads_nm: dict[int, float] = dict.fromkeys(ids, 0.0)
        self.phase = "empty"
        self.spec: ObjectSpec | None = None
        self.body: Body | None = None
        self.rigid: RigidBody | None = None
        if object_spec is not None:
            self.spec = (parse_object_spec(p.default_object) if object_spec == "default"
                         else object_spec if isinstance(object_spec, ObjectSpec)
                         else parse_object_spec(object_spec))
            self.body = self.spec.body()
        self.mu = p.mu if self.spec is None or self.spec.mu is None else self.spec.mu
        self.placement = "none"
        self._still_s = 0.0
        self._free_s = 0.0
        self._let_go_t: float | None = None
        #: a caught object (:meth:`catch`): "opening" until every fingertip has let go,
        #: "closing" until all three press again (then it is let go at once), "" otherwise
        self._regrasp = ""
        self._last_key: tuple[float, ...] | None = None
        self._was = [(False, False)] * 3
        self._substeps = 1
        self._offset_m = offset_m
        self._place(offset_m)

    # -- placement ---------------------------------------------------------------------------
    def _place(self, offset_m: tuple[float, float, float]) -> None:
        body = self.body
        if body is None:
            return
        p = self.params
        zc = math.sqrt(p.r_sph_m ** 2 - (0.5 * p.design_diameter_m) ** 2)
        cx, cy, cz = offset_m[0], offset_m[1], zc + offset_m[2]
        self.placement = ("at the fixed centre's home" if offset_m == (0.0, 0.0, 0.0)
                          else f"offset {tuple(round(v * 1e3, 1) for v in offset_m)} mm "
                               "from home")
        # an object that overlaps the open fingertips cannot go between them: it rests on top
        lifted = False
        while not all(body.sdf(t[0] - cx, t[1] - cy, t[2] - cz)[0] > 0.0 for t in self.tips):
            cz += 0.001
            lifted = True
        if lifted:
            self.placement += ", lifted clear of the open fingertips (too large to enter)"
        self.rigid = RigidBody(body.mass_kg, body.inertia_kg_m2, (cx, cy, cz))
        # a sphere's normal forces pass through its centre: only shear turns it
        sphere = body.shape == "sphere"
        self._substeps = self.rigid.substeps(
            3.0 * max(p.k_n, p.k_shear), 3.0 * max(p.c_n, p.c_shear),
            3.0 * (p.k_shear if sphere else max(p.k_n, p.k_shear)),
            3.0 * (p.c_shear if sphere else max(p.c_n, p.c_shear)),
            body.bounding_radius_m, p.support_k_n_per_m, 1e-3)
        self.phase = "placed"

    def initial_shaft_angles(self) -> dict[int, float]:
        """Shaft angles (rad) with every finger at its open angle."""
        p = self.params
        return {sid: p.shaft_home_rad + p.direction * n * p.open_theta1_rad
                for sid, n in zip(self.ids, p.gear_ratios, strict=True)}

    def _support_scale(self) -> float:
        """1 while placed, fading to 0 over RELEASE_S after let go."""
        if self.phase == "placed":
            return 1.0
        if self._let_go_t is None:
            return 0.0
        return max(0.0, 1.0 - (self.t_s - self._let_go_t) / RELEASE_S)

    @locked
    def let_go(self) -> None:
        """The operator releases the object (over RELEASE_S): then only the fingers hold it."""
        if self.phase == "placed":
            self.phase = "released"
            self._let_go_t = self.t_s
            self.events.record("let_go", self.t_s,
                               normal_n=[round(c.normal_n, 4) for c in self.pads])

    @locked
    def catch(self) -> str:
        """The operator takes the object where it is now (the support of the seed's
        light-bulb task: the bulb's socket holds it while the hand opens and regrasps, a
        release-regrasp-rotate cycle; without it an opened hand drops the object). It is
        let go again once the fingers have opened (every fingertip below ``lift_force_n``)
        and all three press on it again with the motors still for ``lift_after_s``, as at
        the start: the socket holds the bulb until the hand's grip has settled, so the
        squeeze builds up against the socket, not against the free object (the R2 springs
        turn a free object as the squeeze changes, docs/world_srrs.md). Returns the phase
        (``placed`` if taken; an object already placed or dropped is left as it is)."""
        if self.phase == "released" and self.rigid is not None:
            self.rigid.hold_here()
            self.phase = "placed"
            self._let_go_t = None
            self._still_s = self._free_s = 0.0
            self._regrasp = "opening"
            self.events.record("caught", self.t_s,
                               centre_m=[round(v, 5) for v in self.rigid.pos])
        return self.phase

    @locked
    def place_again(self) -> str:
        """The operator puts a dropped object back where it was first placed (between
        grasps, as a person restarting the task would; an unattended soak needs it). It
        rests on top if the fingertips are in the way (:meth:`_place`). Returns the phase
        (an object that is not dropped is left as it is)."""
        if self.phase == "dropped" and self.body is not None:
            self._let_go_t = None
            self._still_s = self._free_s = 0.0
            self._regrasp = ""
            self._place(self._offset_m)
            self.events.record("placed_again", self.t_s, placement=self.placement)
        return self.phase

    # -- stepping ----------------------------------------------------------------------------
    @locked
    def step(self, dt_s: float, angles_rad: Mapping[int, float],
             velocities_rad_s: Mapping[int, float]) -> dict[int, float]:
        """Advance by ``dt_s`` with the servos at these shaft angles; returns the loads."""
        if not 0.0 < dt_s < 1.0:
            raise ValueError(f"dt_s must be a positive time below 1 s, got {dt_s}")
        p = self.params
        self.t_s += dt_s
        rates = []
        for k, sid in enumerate(self.ids):
            n = p.gear_ratios[k]
            self.theta1[k] = p.direction * (self._backlash[k].follow(angles_rad[sid])
                                            - p.shaft_home_rad) / n
            rates.append(p.direction * velocities_rad_s.get(sid, 0.0) / n)
        key = tuple(self.theta1)
        if key == self._last_key and self._settled():
            self._bookkeeping(dt_s, rates)
            return self._loads(rates)  # nothing moves: forces and loads stay as they are
        self._last_key = key
        for i, leg in enumerate(self.legs):
            self.tips[i] = leg.tip(self.theta1[i], self.beta[i])
        rigid = self.rigid
        if rigid is None or self.phase in ("dropped", "empty"):
            for pad in self.pads:
                if pad.active:
                    pad.release()
            self.forces = [(0.0, 0.0, 0.0)] * 3
        else:
            h = dt_s / self._substeps
            for _ in range(self._substeps):
                self._contacts(rigid, rates)
                self._move(rigid, h)
            self._relax_r2()
        self._bookkeeping(dt_s, rates)
        return self._loads(rates)

    def _settled(self) -> bool:
        """The object is at rest under a steady support and nothing slips."""
        rigid = self.rigid
        if rigid is None or self.phase in ("dropped", "empty"):
            return True
        if not rigid.at_rest() or 0.0 < self._support_scale() < 1.0:
            return False
        return not any(pad.slipping for pad in self.pads)

    def _contacts(self, rigid: RigidBody, rates: list[float]) -> None:
        """Evaluate the three fingertip pads against the object (forces on it, hand frame)."""
        p = self.params
        body = self.body
        assert body is not None
        r = rigid.rotation()
        ox, oy, oz = rigid.pos
        vx, vy, vz = rigid.vel
        wx, wy, wz = rigid.omega
        for i, (leg, t) in enumerate(zip(self.legs, self.tips, strict=True)):
            dx, dy, dz = t[0] - ox, t[1] - oy, t[2] - oz
            ux, uy, uz = leg.u
            q = rates[i]
            # tip velocity from the R1 motion, θ̇ (u × t), minus the object's point velocity
            rvx = q * (uy * t[2] - uz * t[1]) - (vx + wy * dz - wz * dy)
            rvy = q * (uz * t[0] - ux * t[2]) - (vy + wz * dx - wx * dz)
            rvz = q * (ux * t[1] - uy * t[0]) - (vz + wx * dy - wy * dx)
            pad = self.pads[i]
            if pad.evaluate(body, r[0][0] * dx + r[1][0] * dy + r[2][0] * dz,
                            r[0][1] * dx + r[1][1] * dy + r[2][1] * dz,
                            r[0][2] * dx + r[1][2] * dy + r[2][2] * dz,
                            r[0][0] * rvx + r[1][0] * rvy + r[2][0] * rvz,
                            r[0][1] * rvx + r[1][1] * rvy + r[2][1] * rvz,
                            r[0][2] * rvx + r[1][2] * rvy + r[2][2] * rvz,
                            0.0, p.k_n, p.c_n, p.k_shear, p.c_shear, self.mu):
                fx, fy, fz = pad.force_x, pad.force_y, pad.force_z
                self.forces[i] = (r[0][0] * fx + r[0][1] * fy + r[0][2] * fz,
                                  r[1][0] * fx + r[1][1] * fy + r[1][2] * fz,
                                  r[2][0] * fx + r[2][1] * fy + r[2][2] * fz)
                nx, ny, nz = pad.nx, pad.ny, pad.nz
                self._normals[i] = (r[0][0] * nx + r[0][1] * ny + r[0][2] * nz,
                                    r[1][0] * nx + r[1][1] * ny + r[1][2] * nz,
                                    r[2][0] * nx + r[2][1] * ny + r[2][2] * nz)
            else:
                self.forces[i] = (0.0, 0.0, 0.0)

    def _move(self, rigid: RigidBody, h: float) -> None:
        p = self.params
        m = rigid.mass
        g = p.gravity_m_s2
        fx, fy, fz = m * g[0], m * g[1], m * g[2]
        tx = ty = tz = 0.0
        ox, oy, oz = rigid.pos
        for (gx, gy, gz), t in zip(self.forces, self.tips, strict=True):
            dx, dy, dz = t[0] - ox, t[1] - oy, t[2] - oz
            fx += gx
            fy += gy
            fz += gz
            tx += dy * gz - dz * gy
            ty += dz * gx - dx * gz
            tz += dx * gy - dy * gx
        r = rigid.rotation()
        scale = self._support_scale()
        if scale > 0.0:
            sx, sy, sz, stx, sty, stz = rigid.support_wrench(r, p.support_k_n_per_m)
            fx, fy, fz = fx + scale * sx, fy + scale * sy, fz + scale * sz
            tx, ty, tz = tx + scale * stx, ty + scale * sty, tz + scale * stz
        rigid.integrate(h, r, fx, fy, fz, tx, ty, tz)

    def _relax_r2(self) -> None:
        """One Newton step per leg of f_leg·(w × t) = k_β (β − β0) (+ stops), f_leg = −f."""
        p = self.params
        lo, hi = p.beta_limits_rad
        for i, leg in enumerate(self.legs):
            th, b = self.theta1[i], self.beta[i]
            t = self.tips[i]
            w = leg.r2_axis(th)
            eb = (w[1] * t[2] - w[2] * t[1], w[2] * t[0] - w[0] * t[2], w[0] * t[1] - w[1] * t[0])
            f = self.forces[i]
            torque = -(f[0] * eb[0] + f[1] * eb[1] + f[2] * eb[2])
            spring = p.k_beta * (b - leg.beta0)
            k = p.k_beta
            if b > hi:
                spring += p.k_stop * (b - hi)
                k += p.k_stop
            elif b < lo:
                spring += p.k_stop * (b - lo)
                k += p.k_stop
            pad = self.pads[i]
            if pad.active:  # the pad's stiffness along the R2 motion of the tip
                n = self._normals[i]
                en = n[0] * eb[0] + n[1] * eb[1] + n[2] * eb[2]
                e2 = eb[0] * eb[0] + eb[1] * eb[1] + eb[2] * eb[2]
                k_t = 0.0 if pad.slipping else p.k_shear
                k += p.k_n * en * en + k_t * (e2 - en * en)
            self.beta[i] = b + (torque - spring) / k
            self.tips[i] = leg.tip(th, self.beta[i])

    def _bookkeeping(self, dt_s: float, rates: list[float]) -> None:
        p = self.params
        t = self.t_s
        for i, pad in enumerate(self.pads):
            state = (pad.active, pad.slipping)
            old = self._was[i]
            if state != old:
                if pad.active and not old[0]:
                    self.events.record("contact", t, finger=i + 1)
                elif not pad.active and old[0]:
                    self.events.record("contact_lost", t, finger=i + 1)
                if pad.slipping and not old[1]:
                    self.events.record("slip", t, finger=i + 1, normal_n=round(pad.normal_n, 4),
                                       tangential_n=round(pad.tangential_n, 4))
                self._was[i] = state
        pressing = [pad.active and pad.normal_n >= p.lift_force_n for pad in self.pads]
        if self._regrasp == "opening" and not any(pressing):
            self._regrasp = "closing"  # the fingers have opened: the next grasp takes it
        elif self._regrasp == "closing" and all(pressing):
            # the fingers grip it again: the socket lets go once the grip has settled
            self._regrasp = "settling"
            self._still_s = 0.0
        if self.phase == "placed" and (self.auto_let_go or self._regrasp == "settling") \
                and self._regrasp in ("", "settling"):
            # the operator lets go of an object the fingers close on, not of one that has
            # pushed a finger back against its open stop (it rests on the fingertips)
            open_stop = p.theta1_limits_rad[0] + 0.02
            if (all(pad.active and pad.normal_n >= p.lift_force_n for pad in self.pads)
                    and all(abs(r) < p.still_rad_s for r in rates)
                    and all(q > open_stop for q in self.theta1)):
                self._still_s += dt_s
                if self._still_s >= p.lift_after_s:
                    self._regrasp = ""
                    self.let_go()
            else:
                self._still_s = 0.0
        elif self.phase == "released":
            if any(pad.active for pad in self.pads):
                self._free_s = 0.0
            else:
                self._free_s += dt_s
                if self._free_s >= p.drop_after_s:
                    self.phase = "dropped"
                    assert self.rigid is not None
                    self.events.record("drop", t, centre_m=[round(v, 5) for v in self.rigid.pos])

    def _loads(self, rates: list[float]) -> dict[int, float]:
        p = self.params
        lo, hi = p.theta1_limits_rad
        out = self.loads_nm
        for i, sid in enumerate(self.ids):
            f = self.forces[i]
            t = self.tips[i]
            ux, uy, uz = self.legs[i].u
            # load of the object on the R1 joint: −f·(u × t)
            tau = -(f[0] * (uy * t[2] - uz * t[1]) + f[1] * (uz * t[0] - ux * t[2])
                    + f[2] * (ux * t[1] - uy * t[0]))
            q = self.theta1[i]
            if q > hi:
                tau -= p.k_stop * (q - hi)
            elif q < lo:
                tau -= p.k_stop * (q - lo)
            tau -= p.r1_damping * rates[i]
            if not self._backlash[i].engaged:
                tau = 0.0
            out[sid] = p.direction * tau / p.gear_ratios[i]
        return dict(out)

    # -- truth -------------------------------------------------------------------------------
    def backdoor_ops(self) -> dict[str, Any]:
        """Backdoor operations: ``truth``, ``release``, ``catch`` and ``place``
        (:func:`.srrs_truth.backdoor_ops`)."""
        return srrs_truth.backdoor_ops(self)

    @locked
    def truth(self) -> dict[str, Any]:
        """Ground truth for the backdoor (JSON-ready; :func:`.srrs_truth.truth`)."""
        return srrs_truth.truth(self)
