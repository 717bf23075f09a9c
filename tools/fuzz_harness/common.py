"""What every harness shares: reports, per-parser tallies, mutations, chunking.

Vocabulary of a :class:`Report` (the JSON keys of ``tools/fuzz_parsers.py``):

``exception``
    the parser raised something outside its declared error types (a bug);
``bad_checksum``
    a packet came out whose CRC/checksum does not hold on the bytes it was made of,
    or a value was accepted that the format forbids;
``lost``
    a valid packet of the input never came out, though nothing accepted overlapped it
    and bytes followed it (a parser bug: issue 9 item 3's kind);
``collisions``
    a valid packet was covered by another packet whose CRC/checksum matched by chance
    (1 in 2^16 for CRC-16, 1 in 2^8 for Protocol 1.0's checksum): what the format
    allows, counted, not a bug;
``withheld``
    a valid packet still held back when the input ended, because an earlier
    corrupt length made the parser wait for more (it comes out once enough bytes
    follow, or is flushed at a timeout);
``problems``
    any other broken promise (accounting of bytes, a round trip, a wrong reply).
"""

from __future__ import annotations

import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

C = TypeVar("C")


@dataclass
class Report:
    """The verdict of one input (see the module docstring for each field)."""

    exception: str | None = None
    bad_checksum: list[str] = field(default_factory=list)
    lost: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    collisions: int = 0
    withheld: int = 0
    valid_packets: int = 0

    @property
    def ok(self) -> bool:
        """No bug found (collisions and withheld packets are the format's, not bugs)."""
        return self.exception is None and not (self.bad_checksum or self.lost or self.problems)

    def summary(self) -> str:
        """One line saying what failed (for assertion messages)."""
        parts = []
        if self.exception:
            parts.append(f"raised {self.exception}")
        parts += [f"bad checksum accepted: {t}" for t in self.bad_checksum]
        parts += [f"lost: {t}" for t in self.lost]
        parts += self.problems
        return "; ".join(parts) or "ok"


def exception_text(exc: BaseException) -> str:
    """``TypeName: message`` on one line, shortened."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:200]}"


@dataclass
class Harness(Generic[C]):
    """One parser under fuzz: a name, what it covers, a generator and an oracle."""

    name: str
    covers: str
    generate: Callable[[random.Random], C]
    check: Callable[[C], Report]
    #: the case as text for the JSON report (bytes -> hex)
    show: Callable[[C], Any]


def show_bytes(data: bytes | bytearray, limit: int = 400) -> str:
    """Hex of ``data``, shortened to ``limit`` bytes."""
    text = bytes(data[:limit]).hex()
    return text + (f"...(+{len(data) - limit} bytes)" if len(data) > limit else "")


@dataclass
class Tally:
    """Counts over many inputs of one parser (one entry of the tool's JSON output)."""

    name: str
    inputs: int = 0
    uncaught_exceptions: int = 0
    first_exception: dict[str, Any] | None = None
    bad_checksum_accepted: int = 0
    first_bad_checksum: dict[str, Any] | None = None
    valid_packets: int = 0
    valid_packets_lost: int = 0
    first_lost: dict[str, Any] | None = None
    other_problems: int = 0
    first_problem: dict[str, Any] | None = None
    checksum_collisions: int = 0
    withheld_at_end: int = 0
    hangs: int = 0
    worst_s: float = 0.0
    worst_input: Any = None
    total_s: float = 0.0

    def add(self, report: Report, seconds: float, shown: Callable[[], Any]) -> None:
        """Count one input's report and its time."""
        self.inputs += 1
        self.total_s += seconds
        self.valid_packets += report.valid_packets
        self.checksum_collisions += report.collisions
        self.withheld_at_end += report.withheld
        if report.exception is not None:
            self.uncaught_exceptions += 1
            if self.first_exception is None:
                self.first_exception = {"error": report.exception, "input": shown()}
        if report.bad_checksum:
            self.bad_checksum_accepted += len(report.bad_checksum)
            if self.first_bad_checksum is None:
                self.first_bad_checksum = {"what": report.bad_checksum[0], "input": shown()}
        if report.lost:
            self.valid_packets_lost += len(report.lost)
            if self.first_lost is None:
                self.first_lost = {"what": report.lost[0], "input": shown()}
        if report.problems:
            self.other_problems += len(report.problems)
            if self.first_problem is None:
                self.first_problem = {"what": report.problems[0], "input": shown()}
        if seconds > self.worst_s:
            self.worst_s = seconds
            self.worst_input = shown()

    def as_dict(self) -> dict[str, Any]:
        """The JSON entry; seconds as µs/ms where that reads better."""
        out: dict[str, Any] = {
            "inputs": self.inputs,
            "uncaught_exceptions": self.uncaught_exceptions,
            "bad_checksum_accepted": self.bad_checksum_accepted,
            "valid_packets": self.valid_packets,
            "valid_packets_lost": self.valid_packets_lost,
            "other_problems": self.other_problems,
            "checksum_collisions": self.checksum_collisions,
            "withheld_at_end": self.withheld_at_end,
            "hangs": self.hangs,
            "mean_us_per_input": round(1e6 * self.total_s / max(1, self.inputs), 2),
            "worst_ms_per_input": round(1e3 * self.worst_s, 3),
            "worst_input": self.worst_input,
        }
        for key in ("first_exception", "first_bad_checksum", "first_lost", "first_problem"):
            value = getattr(self, key)
            if value is not None:
                out[key] = value
        return out


# -- mutations of valid traffic -------------------------------------------------------------
#: Bytes that start or continue a Dynamixel header: mutations favour them so that false
#: headers (the hard case for resynchronisation) are frequent.
HEADER_BYTES = (0xFF, 0xFF, 0xFD, 0x00, 0xFE)


def random_bytes(rng: random.Random, n: int, biased: Sequence[int] = HEADER_BYTES) -> bytes:
    """``n`` random bytes, about a third of them from ``biased`` (header-like bytes)."""
    data = bytearray(rng.randbytes(n))
    for _ in range(n // 3):
        data[rng.randrange(n)] = rng.choice(biased)
    return bytes(data)


@dataclass(frozen=True)
class Piece:
    """A span of a built stream: its bytes and, for an untouched valid packet, the packet."""

    data: bytes
    packet: Any = None  # the valid packet these bytes encode (None: garbage or damaged)


def mutate(rng: random.Random, data: bytes, count: int) -> bytes:
    """``data`` with ``count`` random edits: bit flips, byte sets, drops, inserts, repeats."""
    buf = bytearray(data)
    for _ in range(count):
        if not buf:
            buf += random_bytes(rng, rng.randint(1, 4))
            continue
        where = rng.randrange(len(buf))
        kind = rng.random()
        if kind < 0.3:
            buf[where] ^= 1 << rng.randrange(8)
        elif kind < 0.5:
            buf[where] = rng.choice(HEADER_BYTES) if rng.random() < 0.5 else rng.randrange(256)
        elif kind < 0.7:
            del buf[where:where + rng.randint(1, 3)]
        elif kind < 0.85:
            buf[where:where] = random_bytes(rng, rng.randint(1, 4))
        else:
            span = bytes(buf[where:where + rng.randint(1, 8)])
            buf[where:where] = span
    return bytes(buf)


def chunking(rng: random.Random, n: int) -> list[int]:
    """How ``n`` bytes are fed: at once, byte by byte, or in random chunks."""
    kind = rng.random()
    if kind < 0.35:
        return [n]
    if kind < 0.5:
        return [1] * n
    sizes = []
    left = n
    while left > 0:
        size = min(left, rng.choice((1, 2, 3, 5, 8, 13, 40, 100)))
        sizes.append(size)
        left -= size
    return sizes


def split(data: bytes, sizes: Sequence[int]) -> list[bytes]:
    """``data`` cut into chunks of ``sizes`` (the rest as a last chunk)."""
    out = []
    pos = 0
    for size in sizes:
        out.append(data[pos:pos + size])
        pos += size
    if pos < len(data):
        out.append(data[pos:])
    return out
