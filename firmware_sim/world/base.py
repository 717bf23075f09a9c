"""What every hand world shares: its coupling shapes, events, realism switches, data files.

Couplings (how a world meets the device simulators):

* :class:`ServoWorld` — Dynamixel hands. The simulated bus steps its servos
  in lock-step (1 ms ticks) and calls ``step(dt_s, angles_rad,
  velocities_rad_s)`` with every servo's output-shaft angle and velocity;
  the world returns the external torque on each output shaft (N·m, positive
  in the direction of increasing angle). The servo's own motor model gives
  stall, current and overload; the world gives only the load.
* :class:`PistonWorld` — the TUM hand. Each drive plant step calls
  ``step(dt_s, pistons)`` with ``{node: (x_F_m, v_F_m_s)}`` and takes back
  ``{node: force_n}``, the external force on each finger piston (N, positive
  resisting extension).

Both give ground truth with ``truth() -> dict`` (JSON-ready: object pose,
contacts, events with simulated times, mechanism joint angles).
"""

from __future__ import annotations

import functools
import math
import threading
import tomllib
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any, Protocol, TypeVar

#: standard gravity, m/s²
G_M_S2 = 9.80665
#: a support (table, operator's hand) lets go of an object over this time, s: the weight
#: comes onto the fingers as a hand opens or an arm lifts, not in one step
RELEASE_S = 0.2


F = TypeVar("F", bound=Callable[..., Any])


def locked(method: F) -> F:
    """Run a world method under the world's ``lock`` (the device thread steps the world
    while the backdoor reads its truth)."""
    @functools.wraps(method)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        with self.lock:
            return method(self, *args, **kwargs)
    return wrapper  # type: ignore[return-value]


def new_lock() -> threading.RLock:
    """The lock a world's :func:`locked` methods share."""
    return threading.RLock()


class WorldConfigError(ValueError):
    """A world data file with a missing, mistyped or inconsistent value (names file and key)."""


class RealismError(ValueError):
    """An unknown realism setting name."""


class ServoWorld(Protocol):
    """A world driven by servo output shafts (see the module docstring)."""

    def step(self, dt_s: float, angles_rad: Mapping[int, float],
             velocities_rad_s: Mapping[int, float]) -> dict[int, float]: ...

    def truth(self) -> dict[str, Any]: ...


class PistonWorld(Protocol):
    """A world driven by hydraulic finger pistons (see the module docstring)."""

    def step(self, dt_s: float,
             pistons: Mapping[int, tuple[float, float]]) -> dict[int, float]: ...

    def truth(self) -> dict[str, Any]: ...


def backdoor_ops(world: Any, release: Callable[[], None]) -> dict[str, Callable[..., Any]]:
    """The world's backdoor operations (for :class:`firmware_sim.backdoor.Backdoor`):
    ``truth`` (the ground truth) and ``release`` (take the object's support away now)."""
    def truth(_request: dict[str, Any]) -> dict[str, Any]:
        """Ground truth: object pose, contacts and forces, events, mechanism."""
        return {"truth": world.truth()}

    def do_release(_request: dict[str, Any]) -> dict[str, Any]:
        """Take the object's support (table, operator's hand) away now."""
        release()
        return {"t_s": world.t_s}

    return {"truth": truth, "release": do_release}


def parse_realism(names: str | Iterable[str] | None, allowed: Mapping[str, str],
                  world: str) -> frozenset[str]:
    """Realism switches from ``"a,b"`` or an iterable; unknown names are refused by name."""
    if names is None:
        return frozenset()
    items = names.split(",") if isinstance(names, str) else list(names)
    out = set()
    for raw in items:
        name = str(raw).strip()
        if not name:
            continue
        if name not in allowed:
            raise RealismError(f"unknown realism setting {name!r} for the {world} world; "
                               f"allowed: {', '.join(sorted(allowed)) or 'none'}")
        out.add(name)
    return frozenset(out)


class EventLog:
    """Slip, contact and drop events with simulated times (bounded: the newest are kept)."""

    def __init__(self, maxlen: int = 500) -> None:
        self._events: deque[dict[str, Any]] = deque(maxlen=maxlen)
        self.counts: dict[str, int] = {}

    def record(self, kind: str, t_s: float, **info: Any) -> None:
        """Add one event (``kind`` e.g. "slip", "contact", "release", "drop")."""
        self._events.append({"kind": kind, "t_s": round(t_s, 6), **info})
        self.counts[kind] = self.counts.get(kind, 0) + 1

    def first(self, kind: str) -> dict[str, Any] | None:
        """The oldest kept event of a kind, or None."""
        return next((e for e in self._events if e["kind"] == kind), None)

    def as_list(self) -> list[dict[str, Any]]:
        """All kept events, oldest first."""
        return [dict(e) for e in self._events]


class Backlash:
    """Gear backlash between a servo output shaft and the joint it drives.

    The joint follows the shaft only when the play is taken up: within a total
    play ``play_rad`` the joint stays where friction holds it and no torque
    passes (the shaft feels no load). Off (``play_rad`` = 0) the joint is the shaft.
    """

    def __init__(self, play_rad: float) -> None:
        if not (math.isfinite(play_rad) and play_rad >= 0.0):
            raise ValueError(f"backlash play must be >= 0 rad, got {play_rad}")
        self.half = 0.5 * play_rad
        self.joint_rad: float | None = None
        self.engaged = True

    def follow(self, shaft_rad: float) -> float:
        """Joint angle for this shaft angle (updates the state)."""
        if self.half == 0.0:
            self.engaged = True
            return shaft_rad
        j = shaft_rad if self.joint_rad is None else self.joint_rad
        if shaft_rad - j > self.half:
            j = shaft_rad - self.half
            self.engaged = True
        elif j - shaft_rad > self.half:
            j = shaft_rad + self.half
            self.engaged = True
        else:
            self.engaged = self.joint_rad is None
        self.joint_rad = j
        return j


def load_world_toml(name: str, path: str | Path | None) -> tuple[dict[str, Any], str]:
    """Read a world's data file (default: the packaged ``NAME.toml``); returns (data, where)."""
    if path is None:
        text = resources.files("firmware_sim.world").joinpath(f"{name}.toml").read_text()
        where = f"firmware_sim/world/{name}.toml"
    else:
        where = str(path)
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise WorldConfigError(f"{where}: cannot read: {exc.strerror}") from exc
    try:
        return tomllib.loads(text), where
    except tomllib.TOMLDecodeError as exc:
        raise WorldConfigError(f"{where}: not valid TOML: {exc}") from exc


class Table:
    """Typed access to one TOML table, every error naming the file and the key."""

    def __init__(self, data: Mapping[str, Any], where: str, prefix: str = "") -> None:
        self.data = data
        self.where = where
        self.prefix = prefix

    def _key(self, key: str) -> str:
        return f"{self.prefix}{key}"

    def _get(self, key: str) -> Any:
        if key not in self.data:
            raise WorldConfigError(f"{self.where}: missing key {self._key(key)!r}")
        return self.data[key]

    def raw(self, key: str) -> Any:
        """The value as stored (missing keys are still an error)."""
        return self._get(key)

    def table(self, key: str) -> Table:
        """A sub-table."""
        value = self._get(key)
        if not isinstance(value, dict):
            raise WorldConfigError(f"{self.where}: {self._key(key)} must be a table")
        return Table(value, self.where, f"{self._key(key)}.")

    def number(self, key: str, lo: float = -math.inf, hi: float = math.inf,
               lo_open: bool = False) -> float:
        """A finite number in [lo, hi] (or (lo, hi] with ``lo_open``)."""
        value = self._get(key)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise WorldConfigError(f"{self.where}: {self._key(key)} = {value!r} must be a number")
        v = float(value)
        ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
        if not ok:
            low = f"({lo:g}" if lo_open else f"[{lo:g}"
            raise WorldConfigError(f"{self.where}: {self._key(key)} = {value!r} must lie in "
                                   f"{low}, {hi:g}]")
        return v

    def positive(self, key: str) -> float:
        """A finite number > 0."""
        return self.number(key, 0.0, lo_open=True)

    def numbers(self, key: str, n: int) -> tuple[float, ...]:
        """A list of exactly ``n`` finite numbers."""
        value = self._get(key)
        if (not isinstance(value, list) or len(value) != n
                or not all(isinstance(v, int | float) and not isinstance(v, bool)
                           and math.isfinite(v) for v in value)):
            raise WorldConfigError(f"{self.where}: {self._key(key)} = {value!r} must be a list "
                                   f"of {n} finite numbers")
        return tuple(float(v) for v in value)

    def string(self, key: str) -> str:
        """A string value."""
        value = self._get(key)
        if not isinstance(value, str):
            raise WorldConfigError(f"{self.where}: {self._key(key)} = {value!r} must be a string")
        return value

    def text(self, key: str, allowed: Iterable[str]) -> str:
        """One of the allowed strings."""
        value = self._get(key)
        options = tuple(allowed)
        if value not in options:
            raise WorldConfigError(f"{self.where}: {self._key(key)} = {value!r}; allowed: "
                                   f"{', '.join(options)}")
        return str(value)
