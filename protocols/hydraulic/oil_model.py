"""The oil model of the TUM hydraulic finger with stiction hysteresis (seeds/004 §6.3.2).

Equation (6.4) of seeds/004, with the sign convention written out:

    F_K = k1·x_A + k2·p + offset − F_R(p)·s        (characteristics 1 and 3)
    x_F = k3·x_A + k4·p
    F_R(p) = max(0, F_R0 + c·p)

``s = sgn(ẋ_F)``: +1 while the finger piston extends (oil pushed in, pressure
rising, characteristic 1), −1 while it retracts (characteristic 3). Seal
friction opposes the motion, so it *reduces* the contact force while extending
and adds to it while retracting; the seed writes ``+F_r·sgn(ẋ_F)``, which is
the same equation with ẋ_F counted positive on retraction. ``offset`` is the
constant the derivation needs (−F_s0, the return-spring preload, unless the
x_A zero absorbs it; reference/hydraulic_can_modbus.md §2.1).

Units: x_A, x_F in m; p in bar; forces in N. So k1 is N/m, k2 N/bar, k3 is
m/m (the area ratio A_A/A_F), k4 m/bar (−C/A_F), F_R0 and offset N, c N/bar.

Stiction (characteristics 2 and 4) is a play operator between the two moving
branches F1 = base − F_R (char. 1) and F3 = base + F_R (char. 3), with
base = k1·x_A + k2·p + offset:

    F_K ← min(F3, max(F1, F_K))

While F1 < F_K < F3 the piston sticks: x_F and F_K are held. It slides again
when a moving branch crosses the held value: F1 rising above it -> char. 1,
F3 falling below it -> char. 3. The motor direction (the seed: "the sign of
ẋ_F is given with the angular speed of the motor") only breaks ties: while
the motor still drives in the direction of the current moving branch, a
momentary retreat of the prediction (sensor noise) keeps the branch label
instead of chattering into a stick state; a stopped or reversed motor lets the
piston stick at once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from enum import IntEnum
from typing import Any

#: A float or a numpy array of floats (the branch functions broadcast).
ArrayOrFloat = Any


class CoefficientError(ValueError):
    """Oil-model coefficients that cannot be used; names the key and why."""

    def __init__(self, key: str, why: str) -> None:
        self.key = key
        self.why = why
        super().__init__(f"oil coefficient {key!r}: {why}")


class Characteristic(IntEnum):
    """The four characteristics of Fig. 6.7 (seeds/004)."""

    RISING = 1  # moving, pressure rising, piston extending (s = +1)
    STUCK_AFTER_RISE = 2  # dp/dt changed sign: x_F, F_K held
    FALLING = 3  # moving, pressure falling, piston retracting (s = −1)
    STUCK_AFTER_FALL = 4  # dp/dt changed sign again: x_F, F_K held

    @property
    def moving(self) -> bool:
        """True on characteristics 1 and 3."""
        return self in (Characteristic.RISING, Characteristic.FALLING)


@dataclass(frozen=True)
class OilCoefficients:
    """Coefficients of eq. (6.4) for one drive (x in m, p in bar, F in N).

    ``k1_n_per_m`` stiffness term of x_A; ``k2_n_per_bar`` pressure-to-force;
    ``k3`` x_A-to-x_F ratio (dimensionless); ``k4_m_per_bar`` pressure-to-x_F
    (negative: the hose swells); ``f_r0_n`` seal friction at zero pressure;
    ``c_n_per_bar`` pressure growth of the friction; ``offset_n`` constant
    force term (spring preload).
    """

    k1_n_per_m: float
    k2_n_per_bar: float
    k3: float
    k4_m_per_bar: float
    f_r0_n: float
    c_n_per_bar: float
    offset_n: float = 0.0

    def __post_init__(self) -> None:
        for key, value in asdict(self).items():
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise CoefficientError(key, f"must be a number, got {value!r}")
            if not math.isfinite(value):
                raise CoefficientError(key, f"must be finite, got {value}")
        if self.f_r0_n < 0:
            raise CoefficientError("f_r0_n", f"friction at zero pressure must be >= 0 N, "
                                   f"got {self.f_r0_n}")

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The mapping keys (same as the field names)."""
        return tuple(cls.__dataclass_fields__)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> OilCoefficients:
        """Build from a TOML table; missing, unknown or non-numeric keys raise CoefficientError.

        ``offset_n`` may be omitted (0 N).
        """
        known = set(cls.field_names())
        for key in data:
            if key not in known:
                allowed = ", ".join(cls.field_names())
                raise CoefficientError(str(key), f"unknown key; allowed: {allowed}")
        values: dict[str, float] = {}
        for key in cls.field_names():
            if key not in data:
                if key == "offset_n":
                    continue
                raise CoefficientError(key, "missing")
            value = data[key]
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise CoefficientError(key, f"must be a number, got {value!r}")
            try:
                values[key] = float(value)
            except OverflowError:  # a TOML integer of hundreds of digits
                raise CoefficientError(key, f"must be finite, got an integer of "
                                       f"{int(value).bit_length()} bits") from None
        return cls(**values)

    def to_mapping(self) -> dict[str, float]:
        """Plain dict for writing a TOML table (inverse of from_mapping)."""
        return {key: float(value) for key, value in asdict(self).items()}

    @classmethod
    def from_geometry(
        cls,
        *,
        rack_area_m2: float,
        finger_area_m2: float,
        compliance_m3_per_bar: float,
        spring_n_per_m: float,
        spring_preload_n: float,
        f_r0_n: float,
        c_n_per_bar: float,
    ) -> OilCoefficients:
        """Coefficients from the quasi-static physics (reference §2.1), a starting guess for a fit.

        k3 = A_A/A_F, k4 = −C/A_F, k1 = −k_s·k3, k2 = A_F − k_s·k4 (A_F in m²·bar
        -> N/bar: 1 bar = 1e5 Pa), offset = −F_s0.
        """
        if finger_area_m2 <= 0 or rack_area_m2 <= 0:
            raise CoefficientError("finger_area_m2", "areas must be positive")
        k3 = rack_area_m2 / finger_area_m2
        k4 = -compliance_m3_per_bar / finger_area_m2
        return cls(
            k1_n_per_m=-spring_n_per_m * k3,
            k2_n_per_bar=finger_area_m2 * 1e5 - spring_n_per_m * k4,
            k3=k3,
            k4_m_per_bar=k4,
            f_r0_n=f_r0_n,
            c_n_per_bar=c_n_per_bar,
            offset_n=-spring_preload_n,
        )

    # -- the moving branches; work on floats and on numpy arrays alike --------
    def friction_n(self, p_bar: ArrayOrFloat) -> ArrayOrFloat:
        """F_R(p) = F_R0 + c·p in N (not clipped; the estimator clips at 0)."""
        return self.f_r0_n + self.c_n_per_bar * p_bar

    def base_force_n(self, x_a_m: ArrayOrFloat, p_bar: ArrayOrFloat) -> ArrayOrFloat:
        """k1·x_A + k2·p + offset in N: the force without friction."""
        return (self.k1_n_per_m * x_a_m
                + self.k2_n_per_bar * p_bar + self.offset_n)

    def branch_force_n(self, x_a_m: ArrayOrFloat, p_bar: ArrayOrFloat,
                       direction: ArrayOrFloat) -> ArrayOrFloat:
        """Moving-branch F_K in N for s = ``direction`` (+1 char. 1, −1 char. 3)."""
        return (self.base_force_n(x_a_m, p_bar)
                - self.friction_n(p_bar) * direction)

    def position_m(self, x_a_m: ArrayOrFloat, p_bar: ArrayOrFloat) -> ArrayOrFloat:
        """x_F = k3·x_A + k4·p in m (the moving-branch finger position)."""
        return self.k3 * x_a_m + self.k4_m_per_bar * p_bar


@dataclass(frozen=True)
class OilEstimate:
    """One estimator output: finger position x_F (m), contact force F_K (N), characteristic."""

    x_f_m: float
    f_k_n: float
    characteristic: Characteristic


class OilModelEstimator:
    """Sample-by-sample oil model: (x_A m, p bar, motor direction) -> OilEstimate.

    Keeps no clock: the hysteresis depends on the order of samples only.
    The first sample initialises the state: motor +1 -> characteristic 1,
    −1 -> characteristic 3, 0 -> stuck after falling (4) on the falling branch
    (a finger at rest was last pulled back by its return spring).
    """

    def __init__(self, coeffs: OilCoefficients) -> None:
        self.coeffs = coeffs
        self._state: Characteristic | None = None
        self._f_k_n = 0.0
        self._x_f_m = 0.0

    @property
    def characteristic(self) -> Characteristic | None:
        """Current characteristic (None before the first sample)."""
        return self._state

    def reset(self) -> None:
        """Forget the history; the next sample initialises the state again."""
        self._state = None
        self._f_k_n = 0.0
        self._x_f_m = 0.0

    def step(self, x_a_m: float, p_bar: float, motor_direction: int) -> OilEstimate:
        """Advance by one sample and return the estimate (eq. 6.4 + play operator)."""
        if motor_direction not in (-1, 0, 1):
            raise ValueError(f"motor_direction must be -1, 0 or +1, got {motor_direction!r}")
        if not (math.isfinite(x_a_m) and math.isfinite(p_bar)):
            raise ValueError(f"oil model input not finite: x_a_m={x_a_m}, p_bar={p_bar}")
        k = self.coeffs
        base = k.base_force_n(x_a_m, p_bar)
        friction = max(0.0, k.friction_n(p_bar))
        f1 = base - friction  # characteristic 1 prediction
        f3 = base + friction  # characteristic 3 prediction
        x_model = k.position_m(x_a_m, p_bar)
        state = self._state
        if state is None:
            if motor_direction > 0:
                state, self._f_k_n = Characteristic.RISING, f1
            elif motor_direction < 0:
                state, self._f_k_n = Characteristic.FALLING, f3
            else:
                state, self._f_k_n = Characteristic.STUCK_AFTER_FALL, f3
            self._x_f_m = x_model
        else:
            state = self._transition(state, f1, f3, x_model, motor_direction)
        self._state = state
        return OilEstimate(self._x_f_m, self._f_k_n, state)

    def _transition(self, state: Characteristic, f1: float, f3: float, x_model: float,
                    motor_direction: int) -> Characteristic:
        held = self._f_k_n
        # A moving branch that crosses the held value drags the piston along.
        if f1 > held or (f1 == held and state is Characteristic.RISING and motor_direction > 0):
            self._f_k_n, self._x_f_m = f1, x_model
            return Characteristic.RISING
        if f3 < held or (f3 == held and state is Characteristic.FALLING and motor_direction < 0):
            self._f_k_n, self._x_f_m = f3, x_model
            return Characteristic.FALLING
        # Inside the play band: the piston sticks unless the motor still drives
        # along the current branch (then the retreat is noise: keep the label).
        if state is Characteristic.RISING:
            if motor_direction > 0:
                self._x_f_m = x_model
                return state
            return Characteristic.STUCK_AFTER_RISE
        if state is Characteristic.FALLING:
            if motor_direction < 0:
                self._x_f_m = x_model
                return state
            return Characteristic.STUCK_AFTER_FALL
        return state
