"""Graspable objects: the spec string every hand world takes, and their geometry.

Spec syntax (shared by all worlds and ``--object``)::

    sphere:r=30mm
    cylinder:r=20mm,h=80mm
    box:40x40x40mm                      (x by y by z edge lengths)
    ...,m=0.1kg,mu=0.5                  (optional mass and friction coefficient)

Lengths take ``mm``, ``cm`` or ``m``; a box may give the unit once at the
end (``40x40x40mm``) or on every edge. Mass takes ``kg`` or ``g``; without
``m=`` the mass is that of a solid of :data:`DEFAULT_DENSITY_KG_M3`. ``mu``
(the Coulomb friction coefficient between the object and the fingertips)
overrides the world's own value. A bad spec raises :class:`ObjectSpecError`
naming the bad part.

Body frame: origin at the centroid; a cylinder's axis is the body z axis; a
box's edges are the body x, y, z axes. Each world places the body frame in its
hand frame. :meth:`Body.sdf` is the signed distance from the surface (m, < 0
inside) and the outward unit normal of the nearest surface point, in scalar
float arithmetic (the worlds call it every simulated millisecond).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Density of an object given without a mass, kg/m³ (a YCB tennis ball: 58 g, Ø 65 mm
#: -> ~400 kg/m³; a light test object, an assumption of this simulator).
DEFAULT_DENSITY_KG_M3 = 400.0

SHAPES = ("sphere", "cylinder", "box")
_LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
_MASS_UNITS = {"kg": 1.0, "g": 1e-3}
_SHAPE_KEYS = {"sphere": ("r",), "cylinder": ("r", "h"), "box": ()}
_OPTIONAL_KEYS = ("m", "mu")
#: friction coefficients above this are refused as typos (rubber on rubber is ~1-2)
MU_MAX = 5.0


class ObjectSpecError(ValueError):
    """An object spec string that cannot be understood; the message names the bad part."""


@dataclass(frozen=True)
class ObjectSpec:
    """A parsed object: shape, dimensions (m), mass (kg), optional friction coefficient."""

    shape: str
    radius_m: float = 0.0
    height_m: float = 0.0
    size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mass_kg: float = 0.0
    mu: float | None = None

    @property
    def text(self) -> str:
        """The canonical spec string (mm, kg)."""
        if self.shape == "sphere":
            dims = f"r={self.radius_m * 1e3:.12g}mm"
        elif self.shape == "cylinder":
            dims = f"r={self.radius_m * 1e3:.12g}mm,h={self.height_m * 1e3:.12g}mm"
        else:
            dims = "x".join(f"{v * 1e3:.12g}" for v in self.size_m) + "mm"
        mu = "" if self.mu is None else f",mu={self.mu:.12g}"
        return f"{self.shape}:{dims},m={self.mass_kg:.12g}kg{mu}"

    def body(self) -> Body:
        """The geometry and inertia of this object."""
        return Body(self)


def _number(part: str, text: str, units: dict[str, float], what: str, spec: str) -> float:
    for unit in sorted(units, key=len, reverse=True):
        if text.endswith(unit):
            digits = text[: -len(unit)]
            try:
                value = float(digits) * units[unit]
            except ValueError:
                break
            if not (math.isfinite(value) and value > 0.0):
                raise ObjectSpecError(f"object spec {spec!r}: {part!r}: {what} must be a "
                                      f"positive finite number")
            return value
    raise ObjectSpecError(f"object spec {spec!r}: {part!r}: {what} must be a number with a "
                          f"unit ({', '.join(units)})")


def parse_object_spec(spec: str) -> ObjectSpec:
    """Parse ``SHAPE:PARAMS`` (see the module docstring) into an :class:`ObjectSpec`."""
    if not isinstance(spec, str):
        raise ObjectSpecError(f"object spec must be a string, got {type(spec).__name__}")
    shape, sep, rest = spec.strip().partition(":")
    shape = shape.strip().lower()
    if shape not in SHAPES:
        raise ObjectSpecError(f"object spec {spec!r}: unknown shape {shape!r}; "
                              f"allowed: {', '.join(SHAPES)}")
    if not sep or not rest.strip():
        raise ObjectSpecError(f"object spec {spec!r}: {shape} needs its dimensions after ':' "
                              f"(e.g. {_example(shape)})")
    parts = [p.strip() for p in rest.split(",")]
    size: tuple[float, float, float] | None = None
    values: dict[str, float] = {}
    for part in parts:
        if not part:
            raise ObjectSpecError(f"object spec {spec!r}: empty item between commas")
        key, eq, value = part.partition("=")
        key = key.strip().lower()
        if not eq:
            if shape == "box" and size is None and "x" in part:
                size = _box_size(part, spec)
                continue
            raise ObjectSpecError(f"object spec {spec!r}: {part!r} is not key=value "
                                  f"(e.g. {_example(shape)})")
        allowed = _SHAPE_KEYS[shape] + _OPTIONAL_KEYS
        if key not in allowed:
            raise ObjectSpecError(f"object spec {spec!r}: {part!r}: unknown key {key!r} for a "
                                  f"{shape}; allowed: {', '.join(allowed)}")
        if key in values:
            raise ObjectSpecError(f"object spec {spec!r}: {part!r}: {key} given twice")
        value = value.strip().lower()
        if key == "mu":
            try:
                coefficient = float(value)
            except ValueError:
                coefficient = math.nan
            if not (math.isfinite(coefficient) and 0.0 <= coefficient <= MU_MAX):
                raise ObjectSpecError(f"object spec {spec!r}: {part!r}: mu must be a number in "
                                      f"[0, {MU_MAX:g}]")
            values[key] = coefficient
        elif key == "m":
            values[key] = _number(part, value, _MASS_UNITS, "mass", spec)
        else:
            values[key] = _number(part, value, _LENGTH_UNITS, "length", spec)
    if shape == "box":
        if size is None:
            raise ObjectSpecError(f"object spec {spec!r}: a box needs its edges, e.g. "
                                  f"box:40x40x40mm")
        volume = size[0] * size[1] * size[2]
        spec_out = ObjectSpec("box", size_m=size)
    else:
        for key in _SHAPE_KEYS[shape]:
            if key not in values:
                raise ObjectSpecError(f"object spec {spec!r}: a {shape} needs {key}= "
                                      f"(e.g. {_example(shape)})")
        r = values["r"]
        if shape == "sphere":
            volume = 4.0 / 3.0 * math.pi * r * r * r  # (r ** 3 raises OverflowError)
            spec_out = ObjectSpec("sphere", radius_m=r)
        else:
            volume = math.pi * r * r * values["h"]
            spec_out = ObjectSpec("cylinder", radius_m=r, height_m=values["h"])
    mass = values.get("m", DEFAULT_DENSITY_KG_M3 * volume)
    if not (math.isfinite(mass) and mass > 0.0):  # a solid too large or too small for floats
        raise ObjectSpecError(f"object spec {spec!r}: its dimensions give no usable mass "
                              f"({mass:g} kg); give the mass with m=")
    mu = values.get("mu")
    return ObjectSpec(spec_out.shape, spec_out.radius_m, spec_out.height_m, spec_out.size_m,
                      mass, mu)


def _box_size(part: str, spec: str) -> tuple[float, float, float]:
    edges = [e.strip().lower() for e in part.split("x")]
    if len(edges) != 3 or not all(edges):
        raise ObjectSpecError(f"object spec {spec!r}: {part!r}: a box needs three edges AxBxC")
    unit = next((u for u in sorted(_LENGTH_UNITS, key=len, reverse=True)
                 if edges[-1].endswith(u)), None)
    out = []
    for edge in edges:
        has_unit = any(edge.endswith(u) for u in _LENGTH_UNITS)
        text = edge if has_unit or unit is None else edge + unit
        out.append(_number(part, text, _LENGTH_UNITS, "box edge", spec))
    return out[0], out[1], out[2]


def _example(shape: str) -> str:
    return {"sphere": "sphere:r=30mm", "cylinder": "cylinder:r=20mm,h=80mm",
            "box": "box:40x40x40mm"}[shape]


class Body:
    """Geometry (signed distance, extents) and inertia of an object, SI units."""

    def __init__(self, spec: ObjectSpec) -> None:
        self.spec = spec
        self.shape = spec.shape
        self.mass_kg = spec.mass_kg
        m = spec.mass_kg
        if spec.shape == "sphere":
            r = spec.radius_m
            self.half_m = (r, r, r)
            i = 0.4 * m * r * r
            self.inertia_kg_m2 = (i, i, i)
            self.bounding_radius_m = r
            self.radius_xy_m = r
        elif spec.shape == "cylinder":
            r, hh = spec.radius_m, 0.5 * spec.height_m
            self.half_m = (r, r, hh)
            ixx = m * (3.0 * r * r + spec.height_m ** 2) / 12.0
            self.inertia_kg_m2 = (ixx, ixx, 0.5 * m * r * r)
            self.bounding_radius_m = math.hypot(r, hh)
            self.radius_xy_m = r
        else:
            a, b, c = spec.size_m
            self.half_m = (0.5 * a, 0.5 * b, 0.5 * c)
            self.inertia_kg_m2 = (m * (b * b + c * c) / 12.0, m * (a * a + c * c) / 12.0,
                                  m * (a * a + b * b) / 12.0)
            self.bounding_radius_m = 0.5 * math.sqrt(a * a + b * b + c * c)
            self.radius_xy_m = 0.5 * math.hypot(a, b)

    #: distance from the body z axis that encloses the object, m
    radius_xy_m: float

    def sdf(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        """Signed distance of body-frame point (x, y, z) from the surface, m, and the
        outward unit normal of the nearest surface point (for points inside: of the
        nearest face)."""
        shape = self.shape
        if shape == "sphere":
            d = math.sqrt(x * x + y * y + z * z)
            if d < 1e-12:
                return -self.half_m[0], 0.0, 0.0, 1.0
            return d - self.half_m[0], x / d, y / d, z / d
        if shape == "cylinder":
            r, _, hh = self.half_m
            rho = math.sqrt(x * x + y * y)
            dr = rho - r
            dz = (z if z >= 0.0 else -z) - hh
            sz = 1.0 if z >= 0.0 else -1.0
            if rho > 1e-12:
                ex, ey = x / rho, y / rho
            else:
                ex, ey = 1.0, 0.0
            if dr <= 0.0 and dz <= 0.0:  # inside: the nearer of side and cap
                if dr > dz:
                    return dr, ex, ey, 0.0
                return dz, 0.0, 0.0, sz
            if dz <= 0.0:
                return dr, ex, ey, 0.0
            if dr <= 0.0:
                return dz, 0.0, 0.0, sz
            d = math.sqrt(dr * dr + dz * dz)  # outside the rim
            return d, ex * dr / d, ey * dr / d, sz * dz / d
        hx, hy, hz = self.half_m
        qx = (x if x >= 0.0 else -x) - hx
        qy = (y if y >= 0.0 else -y) - hy
        qz = (z if z >= 0.0 else -z) - hz
        sx = 1.0 if x >= 0.0 else -1.0
        sy = 1.0 if y >= 0.0 else -1.0
        sz = 1.0 if z >= 0.0 else -1.0
        if qx <= 0.0 and qy <= 0.0 and qz <= 0.0:
            if qx >= qy and qx >= qz:
                return qx, sx, 0.0, 0.0
            if qy >= qz:
                return qy, 0.0, sy, 0.0
            return qz, 0.0, 0.0, sz
        ox = qx if qx > 0.0 else 0.0
        oy = qy if qy > 0.0 else 0.0
        oz = qz if qz > 0.0 else 0.0
        d = math.sqrt(ox * ox + oy * oy + oz * oz)
        return d, sx * ox / d, sy * oy / d, sz * oz / d

    def radial_extent_m(self, cx: float, cy: float) -> float:
        """Distance from the body z axis to the surface along the horizontal unit
        direction (cx, cy) in the body frame, m (the cross-section's support)."""
        if self.shape == "box":
            hx, hy, _ = self.half_m
            ax, ay = abs(cx), abs(cy)
            tx = hx / ax if ax > 1e-12 else math.inf
            ty = hy / ay if ay > 1e-12 else math.inf
            return min(tx, ty)
        return self.half_m[0]
