"""Fault injection shared by the simulated devices.

A fault specification is a comma-separated list of ``key=value`` pairs given on
the command line (``--faults corrupt=0.01,drop=0.001,latency_ms=2,seed=7``).
Each device declares which keys it understands and their types; an unknown key
or a value of the wrong type is refused with a message naming the key and the
allowed ones, so a typo never silently runs a fault-free simulation.

``ByteFaults`` is the byte-level part used by every serial endpoint: it corrupts
or drops outgoing bytes at a given rate and adds latency. Device-level faults
(a servo that stops answering, a hardware error, a dead load cell, stale CAN
frames) are interpreted by the devices themselves from the same parsed spec.
"""

from __future__ import annotations

import math
import random
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


class FaultSpecError(ValueError):
    """A ``--faults`` specification that cannot be understood."""


#: Keys understood by :class:`ByteFaults`; devices add their own to this set.
class Probability(float):
    """Marks a fault value that must lie in [0, 1] (use as a type in ``allowed``)."""


BYTE_FAULT_KEYS: Mapping[str, type] = {
    "corrupt": Probability,  # probability per outgoing byte of flipping one random bit
    "drop": Probability,  # probability per outgoing byte of losing it
    "latency_ms": float,  # extra delay before every reply, ms
    "seed": int,  # random seed, for reproducible fault sequences
}


def parse_fault_spec(spec: str | None, allowed: Mapping[str, type]) -> dict[str, Any]:
    """Parse ``"k=v,k=v"`` into a dict, converting each value with ``allowed[k]``.

    A key given without ``=`` is a flag and becomes ``True`` (allowed type
    ``bool``). Integer-list values (type ``list``) are written with ``+`` or
    ``/`` separators, e.g. ``mute=2+3``; :class:`Probability` values must lie in
    [0, 1].
    """
    result: dict[str, Any] = {}
    if not spec:
        return result
    for raw in spec.split(","):
        item = raw.strip()
        if not item:
            continue
        key, sep, value = item.partition("=")
        key = key.strip()
        if key not in allowed:
            raise FaultSpecError(
                f"unknown fault {key!r} in --faults {spec!r}; allowed: {', '.join(sorted(allowed))}"
            )
        kind = allowed[key]
        try:
            if kind is bool:
                result[key] = (not sep) or value.strip().lower() in ("1", "true", "yes", "on")
            elif not sep:
                raise ValueError("missing '=value'")
            elif kind is list:
                result[key] = [int(v) for v in value.replace("/", "+").split("+") if v.strip()]
            else:
                result[key] = kind(value.strip())
        except ValueError as exc:
            raise FaultSpecError(
                f"bad value for fault {key!r} in --faults {spec!r}: {exc}"
            ) from exc
        if isinstance(result[key], float) and not math.isfinite(result[key]):
            raise FaultSpecError(f"fault {key!r} in --faults {spec!r} must be a finite number; "
                                 f"got {value.strip()!r}")
        if kind is Probability and not 0.0 <= result[key] <= 1.0:
            raise FaultSpecError(f"fault {key!r} is a probability in [0, 1]; got {result[key]}")
    return result


@dataclass
class ByteFaults:
    """Byte-level corruption, loss and latency applied to a device's replies."""

    corrupt: float = 0.0
    drop: float = 0.0
    latency_ms: float = 0.0
    seed: int | None = None
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("corrupt", "drop"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise FaultSpecError(f"fault {name!r} is a probability; got {value}")
        if self.latency_ms < 0:
            raise FaultSpecError(f"latency_ms must be >= 0; got {self.latency_ms}")
        self._rng = random.Random(self.seed)

    @classmethod
    def from_spec(cls, parsed: Mapping[str, Any]) -> ByteFaults:
        """Build from a parsed spec, ignoring keys that are not byte faults."""
        seed = parsed.get("seed")
        return cls(
            corrupt=float(parsed.get("corrupt", 0.0)),
            drop=float(parsed.get("drop", 0.0)),
            latency_ms=float(parsed.get("latency_ms", 0.0)),
            seed=None if seed is None else int(seed),
        )

    @property
    def active(self) -> bool:
        """True if any byte fault can change the traffic."""
        return self.corrupt > 0 or self.drop > 0 or self.latency_ms > 0

    @property
    def latency_s(self) -> float:
        """Extra reply latency in seconds."""
        return self.latency_ms / 1000.0

    def apply(self, data: bytes) -> bytes:
        """Return ``data`` with bytes dropped and bits flipped at the configured rates."""
        if self.corrupt <= 0 and self.drop <= 0:
            return data
        out = bytearray()
        for byte in data:
            if self.drop and self._rng.random() < self.drop:
                continue
            if self.corrupt and self._rng.random() < self.corrupt:
                byte ^= 1 << self._rng.randrange(8)
            out.append(byte)
        return bytes(out)
