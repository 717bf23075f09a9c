"""A free rigid body (6 degrees of freedom) for the hand worlds' objects.

State in the hand frame: centre of mass ``pos`` (m), velocity ``vel`` (m/s),
orientation as a unit quaternion ``quat`` (w, x, y, z) and angular velocity
``omega`` (rad/s). :meth:`RigidBody.integrate` advances one step of
semi-implicit (symplectic) Euler with Euler's equations in the body frame,
where the inertia is diagonal. :meth:`RigidBody.support_wrench` is the
spring-damper that holds an object where it was put (a table, an operator's
hand) until it is let go; it turns the object as stiffly as it moves it (the
same natural frequency about every axis).
"""

from __future__ import annotations

import math
from math import sqrt

Mat = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


class RigidBody:
    """Mass, principal inertia and the state of one object (see the module docstring)."""

    def __init__(self, mass_kg: float, inertia_kg_m2: tuple[float, float, float],
                 pos: tuple[float, float, float]) -> None:
        if not mass_kg > 0.0 or min(inertia_kg_m2) <= 0.0:
            raise ValueError("a rigid body needs a positive mass and inertia")
        self.mass = mass_kg
        self.inertia = inertia_kg_m2
        self.pos = list(pos)
        self.vel = [0.0, 0.0, 0.0]
        self.quat = [1.0, 0.0, 0.0, 0.0]
        self.omega = [0.0, 0.0, 0.0]
        self.hold_pos = tuple(pos)
        #: orientation the support holds (w, x, y, z): the start pose unless :meth:`hold_here`
        self.hold_quat = (1.0, 0.0, 0.0, 0.0)

    def hold_here(self) -> None:
        """Make the present pose the one :meth:`support_wrench` holds (an operator taking
        the object where it is)."""
        self.hold_pos = tuple(self.pos)
        self.hold_quat = (self.quat[0], self.quat[1], self.quat[2], self.quat[3])

    def rotation(self) -> Mat:
        """Orientation as a rotation matrix (rows): body -> hand."""
        w, x, y, z = self.quat
        return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
                (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
                (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))

    def rotation_vector(self) -> tuple[float, float, float]:
        """Orientation as a rotation vector (axis × angle, rad) from the start."""
        w, x, y, z = self.quat
        if w < 0.0:
            w, x, y, z = -w, -x, -y, -z
        s = sqrt(x * x + y * y + z * z)
        if s < 1e-15:
            return (2.0 * x, 2.0 * y, 2.0 * z)
        angle = 2.0 * math.atan2(s, w)
        return (x / s * angle, y / s * angle, z / s * angle)

    def _rotation_vector_from_hold(self) -> tuple[float, float, float]:
        """Rotation vector (hand frame) from the held orientation to the present one."""
        w1, x1, y1, z1 = self.quat
        w0, x0, y0, z0 = self.hold_quat
        # q = q1 * conj(q0): the rotation that takes the held pose to the present one
        w = w1 * w0 + x1 * x0 + y1 * y0 + z1 * z0
        x = -w1 * x0 + x1 * w0 - y1 * z0 + z1 * y0
        y = -w1 * y0 + x1 * z0 + y1 * w0 - z1 * x0
        z = -w1 * z0 - x1 * y0 + y1 * x0 + z1 * w0
        if w < 0.0:
            w, x, y, z = -w, -x, -y, -z
        s = sqrt(x * x + y * y + z * z)
        if s < 1e-15:
            return (2.0 * x, 2.0 * y, 2.0 * z)
        angle = 2.0 * math.atan2(s, w)
        return (x / s * angle, y / s * angle, z / s * angle)

    def at_rest(self, v2: float = 1e-16, w2: float = 1e-14) -> bool:
        """True when both speeds are below the given squares (m²/s², rad²/s²)."""
        vx, vy, vz = self.vel
        wx, wy, wz = self.omega
        return vx * vx + vy * vy + vz * vz <= v2 and wx * wx + wy * wy + wz * wz <= w2

    def support_wrench(self, r: Mat, k_n_per_m: float) -> tuple[float, ...]:
        """Force and torque (hand frame) of the support holding the body at its start pose:
        stiffness ``k`` and critical damping in translation, k·I/m about each body axis."""
        m = self.mass
        c = 2.0 * sqrt(k_n_per_m * m)
        (ox, oy, oz), (hx, hy, hz) = self.pos, self.hold_pos
        vx, vy, vz = self.vel
        fx = -k_n_per_m * (ox - hx) - c * vx
        fy = -k_n_per_m * (oy - hy) - c * vy
        fz = -k_n_per_m * (oz - hz) - c * vz
        kw = k_n_per_m / m
        cw = 2.0 * sqrt(kw)
        rv = self.rotation_vector() if self.hold_quat == (1.0, 0.0, 0.0, 0.0) else \
            self._rotation_vector_from_hold()
        wx, wy, wz = self.omega
        ix, iy, iz = self.inertia
        # body frame, where the inertia is diagonal
        b = [r[0][j] * rv[0] + r[1][j] * rv[1] + r[2][j] * rv[2] for j in range(3)]
        bw = [r[0][j] * wx + r[1][j] * wy + r[2][j] * wz for j in range(3)]
        s = (-ix * (kw * b[0] + cw * bw[0]), -iy * (kw * b[1] + cw * bw[1]),
             -iz * (kw * b[2] + cw * bw[2]))
        return (fx, fy, fz, r[0][0] * s[0] + r[0][1] * s[1] + r[0][2] * s[2],
                r[1][0] * s[0] + r[1][1] * s[1] + r[1][2] * s[2],
                r[2][0] * s[0] + r[2][1] * s[1] + r[2][2] * s[2])

    def integrate(self, h: float, r: Mat, fx: float, fy: float, fz: float,
                  tx: float, ty: float, tz: float) -> None:
        """One step of ``h`` seconds under force f and torque τ about the centre (hand frame)."""
        m = self.mass
        ix, iy, iz = self.inertia
        vx, vy, vz = self.vel
        vx += h * fx / m
        vy += h * fy / m
        vz += h * fz / m
        wx, wy, wz = self.omega
        bwx = r[0][0] * wx + r[1][0] * wy + r[2][0] * wz
        bwy = r[0][1] * wx + r[1][1] * wy + r[2][1] * wz
        bwz = r[0][2] * wx + r[1][2] * wy + r[2][2] * wz
        btx = r[0][0] * tx + r[1][0] * ty + r[2][0] * tz
        bty = r[0][1] * tx + r[1][1] * ty + r[2][1] * tz
        btz = r[0][2] * tx + r[1][2] * ty + r[2][2] * tz
        # Euler's equations: I ω̇ = τ − ω × Iω
        bwx += h * (btx - (iz - iy) * bwy * bwz) / ix
        bwy += h * (bty - (ix - iz) * bwz * bwx) / iy
        bwz += h * (btz - (iy - ix) * bwx * bwy) / iz
        wx = r[0][0] * bwx + r[0][1] * bwy + r[0][2] * bwz
        wy = r[1][0] * bwx + r[1][1] * bwy + r[1][2] * bwz
        wz = r[2][0] * bwx + r[2][1] * bwy + r[2][2] * bwz
        self.vel = [vx, vy, vz]
        self.omega = [wx, wy, wz]
        p = self.pos
        self.pos = [p[0] + h * vx, p[1] + h * vy, p[2] + h * vz]
        qw, qx, qy, qz = self.quat
        hh = 0.5 * h
        qw, qx, qy, qz = (qw - hh * (wx * qx + wy * qy + wz * qz),
                          qx + hh * (wx * qw + wy * qz - wz * qy),
                          qy + hh * (wy * qw + wz * qx - wx * qz),
                          qz + hh * (wz * qw + wx * qy - wy * qx))
        norm = sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        self.quat = [qw / norm, qx / norm, qy / norm, qz / norm]

    def substeps(self, k_pads_n_per_m: float, c_pads_n_s_per_m: float, k_turn_n_per_m: float,
                 c_turn_n_s_per_m: float, lever_m: float, k_support_n_per_m: float,
                 dt_s: float) -> int:
        """Substeps per ``dt_s`` for pads of total stiffness and damping (k, c; of which the
        parts that can turn the body, k_turn and c_turn, act at up to ``lever_m`` from the
        centre) and the support of :meth:`support_wrench`."""
        m, i = self.mass, min(self.inertia)
        lever2 = lever_m * lever_m
        ks = k_support_n_per_m
        return substeps_for(m, i, k_pads_n_per_m + ks, c_pads_n_s_per_m + 2.0 * sqrt(ks * m),
                            k_turn_n_per_m * lever2 + ks * i / m,
                            c_turn_n_s_per_m * lever2 + 2.0 * i * sqrt(ks / m), dt_s)


def substeps_for(mass_kg: float, inertia_kg_m2: float, k_n_per_m: float, c_n_s_per_m: float,
                 k_nm_per_rad: float, c_nms_per_rad: float, dt_s: float, omega_h: float = 1.2,
                 damping_h: float = 1.0) -> int:
    """Substeps per ``dt_s`` that keep semi-implicit Euler inside its stability limits
    (ω·h < 2, c·h/m < 2) with a margin: ω·h ≤ ``omega_h`` and c·h/m ≤ ``damping_h`` for the
    total translational (k, c) and rotational (k_r, c_r, against the smallest inertia)
    stiffness and damping acting on the body."""
    omega = max(sqrt(k_n_per_m / mass_kg), sqrt(k_nm_per_rad / inertia_kg_m2))
    rate = max(c_n_s_per_m / mass_kg, c_nms_per_rad / inertia_kg_m2)
    return max(1, math.ceil(omega * dt_s / omega_h), math.ceil(rate * dt_s / damping_h))
