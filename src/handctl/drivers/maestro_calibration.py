"""Per-servo calibration for hobby servos: pulse width <-> joint angle, and limits.

A hobby servo cannot report its position, and each unit (and each mounting)
maps pulse width to angle a little differently (reference/servo_pwm.md §3:
"send about 120° to get 90°"). A :class:`ServoCalibration` is a measured,
piecewise-linear table of (pulse_us, angle_deg) points plus the pulse range
the mechanism tolerates; every command is checked against it before it is
sent (:class:`handctl.errors.LimitError`).

File format (a calibration file or a section of a hand profile, TOML)::

    [[servo]]
    channel = 0
    name = "thumb"
    points = [[1000.0, -45.0], [1500.0, 0.0], [2000.0, 45.0]]   # [pulse_us, angle_deg]
    min_pulse_us = 1000.0        # optional, default: the extreme points
    max_pulse_us = 2000.0

A hand profile keeps the same keys (``points``, ``min_pulse_us``,
``max_pulse_us``) in the joint table of each servo instead (``[joint.thumb]``
of ``configs/heidari.toml``; :mod:`handctl.drivers.maestro_profile` reads and
writes them). :func:`save_calibration` updates one channel's ``[[servo]]``
table of a calibration file in place (tomlkit, via
:func:`handctl.fileio.edit_toml`): the rest of the file keeps its bytes, and
the result is validated before it atomically replaces the file.
"""

from __future__ import annotations

import bisect
import itertools
import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec
import tomlkit
from tomlkit.items import AoT, Table
from tomlkit.toml_document import TOMLDocument

from handctl.config import decode, load_toml
from handctl.errors import ConfigError, LimitError
from handctl.fileio import atomic_write_text, edit_toml, table_path
from protocols.servo_pwm.mg995 import ServoTiming

#: Pulse widths a Maestro can encode (14 bits of 0.25 µs), µs.
MAESTRO_MAX_PULSE_US = 0x3FFF / 4


class CalibrationError(ValueError):
    """Calibration points or limits that do not make a usable table."""


@dataclass(frozen=True)
class ServoCalibration:
    """Pulse <-> angle map of one servo with its allowed pulse range.

    ``points`` are (pulse_us, angle_deg) sorted by pulse; angles strictly
    monotonic (increasing, or decreasing for a servo mounted the other way).
    Between points the map is linear; between the outer points and the pulse
    limits it extends the end segments.
    """

    points: tuple[tuple[float, float], ...]
    min_pulse_us: float
    max_pulse_us: float
    name: str = ""

    def __post_init__(self) -> None:
        label = self.name or "servo"
        if len(self.points) < 2:
            raise CalibrationError(f"{label}: need at least 2 (pulse_us, angle_deg) points, "
                                   f"got {len(self.points)}")
        for pulse, angle in self.points:
            if not (math.isfinite(pulse) and math.isfinite(angle)):
                raise CalibrationError(f"{label}: point ({pulse}, {angle}) is not finite")
            if not 0 < pulse <= MAESTRO_MAX_PULSE_US:
                raise CalibrationError(f"{label}: pulse {pulse} µs outside (0, "
                                       f"{MAESTRO_MAX_PULSE_US}] µs")
        pulses = [p for p, _ in self.points]
        angles = [a for _, a in self.points]
        if any(b <= a for a, b in itertools.pairwise(pulses)):
            raise CalibrationError(f"{label}: pulse widths must be distinct and sorted, "
                                   f"got {pulses}")
        steps = [b - a for a, b in itertools.pairwise(angles)]
        if not (all(s > 0 for s in steps) or all(s < 0 for s in steps)):
            raise CalibrationError(f"{label}: angles must be strictly monotonic in pulse width, "
                                   f"got {angles}")
        if not 0 < self.min_pulse_us < self.max_pulse_us <= MAESTRO_MAX_PULSE_US:
            raise CalibrationError(f"{label}: need 0 < min_pulse_us < max_pulse_us <= "
                                   f"{MAESTRO_MAX_PULSE_US}, got {self.min_pulse_us}.."
                                   f"{self.max_pulse_us}")

    # -- construction -------------------------------------------------------------
    @classmethod
    def from_points(cls, points: Sequence[tuple[float, float]] | str, *,
                    min_pulse_us: float | None = None, max_pulse_us: float | None = None,
                    name: str = "") -> ServoCalibration:
        """From measured (pulse_us, angle_deg) points, or text ``"1000:-45,1500:0,2000:45"``.

        The pulse limits default to the outermost points.
        """
        pts = parse_points(points) if isinstance(points, str) else [
            (float(p), float(a)) for p, a in points]
        pts.sort()
        lo = pts[0][0] if min_pulse_us is None else float(min_pulse_us)
        hi = pts[-1][0] if max_pulse_us is None else float(max_pulse_us)
        return cls(tuple(pts), lo, hi, name)

    @classmethod
    def from_timing(cls, timing: ServoTiming | None = None, name: str = "") -> ServoCalibration:
        """The nominal linear map of a servo model (MG995 default: 11.1 µs/°, 500-2500 µs)."""
        t = timing or ServoTiming()
        return cls(((t.min_pulse_us, t.min_angle_deg), (t.max_pulse_us, t.max_angle_deg)),
                   t.min_pulse_us, t.max_pulse_us, name)

    # -- limits ---------------------------------------------------------------------
    @property
    def min_angle_deg(self) -> float:
        """Smallest angle reachable within the pulse limits, degrees."""
        return min(self.pulse_to_angle_deg(self.min_pulse_us),
                   self.pulse_to_angle_deg(self.max_pulse_us))

    @property
    def max_angle_deg(self) -> float:
        """Largest angle reachable within the pulse limits, degrees."""
        return max(self.pulse_to_angle_deg(self.min_pulse_us),
                   self.pulse_to_angle_deg(self.max_pulse_us))

    def check_pulse_us(self, pulse_us: float, where: str = "") -> float:
        """Return ``pulse_us`` if within limits, else raise :class:`LimitError`."""
        if not (math.isfinite(pulse_us) and self.min_pulse_us <= pulse_us <= self.max_pulse_us):
            raise LimitError(f"{where or self.name or 'servo'}: pulse {pulse_us:g} µs outside "
                             f"the calibrated range {self.min_pulse_us:g}-{self.max_pulse_us:g} µs")
        return pulse_us

    # -- conversions ----------------------------------------------------------------
    def pulse_to_angle_deg(self, pulse_us: float) -> float:
        """Angle for ``pulse_us`` by the table (extending the end segments), degrees."""
        pulses = [p for p, _ in self.points]
        i = min(max(bisect.bisect_right(pulses, pulse_us) - 1, 0), len(pulses) - 2)
        (p0, a0), (p1, a1) = self.points[i], self.points[i + 1]
        return a0 + (a1 - a0) * (pulse_us - p0) / (p1 - p0)

    def angle_to_pulse_us(self, angle_deg: float, where: str = "") -> float:
        """Pulse for ``angle_deg``; :class:`LimitError` outside the calibrated angle range."""
        label = where or self.name or "servo"
        if not (math.isfinite(angle_deg)
                and self.min_angle_deg - 1e-9 <= angle_deg <= self.max_angle_deg + 1e-9):
            raise LimitError(f"{label}: angle {angle_deg:g}° outside the calibrated range "
                             f"{self.min_angle_deg:g}° to {self.max_angle_deg:g}°")
        pts = self.points if self.points[-1][1] > self.points[0][1] else self.points[::-1]
        angles = [a for _, a in pts]
        i = min(max(bisect.bisect_right(angles, angle_deg) - 1, 0), len(angles) - 2)
        (p0, a0), (p1, a1) = pts[i], pts[i + 1]
        pulse = p0 + (p1 - p0) * (angle_deg - a0) / (a1 - a0)
        return min(max(pulse, self.min_pulse_us), self.max_pulse_us)  # rounding at the ends


def parse_points(text: str) -> list[tuple[float, float]]:
    """``"1000:-45,1500:0,2000:45"`` -> [(1000.0, -45.0), ...] (pulse_us:angle_deg)."""
    out: list[tuple[float, float]] = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        pulse, sep, angle = item.partition(":")
        try:
            if not sep:
                raise ValueError("missing ':'")
            out.append((float(pulse), float(angle)))
        except ValueError as exc:
            raise CalibrationError(f"bad calibration point {item!r} (want PULSE_US:ANGLE_DEG, "
                                   f"e.g. 1500:0): {exc}") from None
    return out


# -- files ------------------------------------------------------------------------
class ServoEntry(msgspec.Struct, forbid_unknown_fields=True):
    """One ``[[servo]]`` table of a calibration file."""

    channel: int
    points: list[tuple[float, float]]
    name: str = ""
    min_pulse_us: float | None = None
    max_pulse_us: float | None = None


class CalibrationFile(msgspec.Struct, forbid_unknown_fields=False):
    """A file holding ``[[servo]]`` tables (other top-level keys are left to their owners)."""

    servo: list[ServoEntry] = []


def calibrations_from_data(path: str | Path, data: Mapping[str, Any],
                           section: str = "") -> dict[int, ServoCalibration]:
    """Validate the ``[[servo]]`` tables at ``section`` (dotted, "" = top level) of parsed TOML."""
    node: Any = data
    prefix = ""
    for key in filter(None, section.split(".")):
        if not isinstance(node, Mapping) or key not in node:
            raise ConfigError(str(path), prefix + key, "missing section")
        node = node[key]
        prefix += key + "."
    parsed = decode(path, node, CalibrationFile)
    out: dict[int, ServoCalibration] = {}
    for i, entry in enumerate(parsed.servo):
        key = f"{prefix}servo[{i}]"
        if not 0 <= entry.channel <= 23:
            raise ConfigError(str(path), f"{key}.channel", f"{entry.channel} is not a Maestro "
                              "channel (0-23)")
        if entry.channel in out:
            raise ConfigError(str(path), f"{key}.channel", f"channel {entry.channel} is "
                              "calibrated twice")
        try:
            out[entry.channel] = ServoCalibration.from_points(
                entry.points, min_pulse_us=entry.min_pulse_us, max_pulse_us=entry.max_pulse_us,
                name=entry.name or f"channel {entry.channel}")
        except CalibrationError as exc:
            raise ConfigError(str(path), f"{key}", str(exc)) from None
    return out


def load_calibrations(path: str | Path, section: str = "") -> dict[int, ServoCalibration]:
    """Read a calibration file; ``section`` is where its ``[[servo]]`` tables live."""
    return calibrations_from_data(path, load_toml(path), section)


def calibration_table(channel: int, cal: ServoCalibration) -> Table:
    """One ``[[servo]]`` table (tomlkit) for ``cal`` on ``channel``."""
    table = tomlkit.table()
    _fill_table(table, channel, cal)
    return table


def _fill_table(table: Table, channel: int, cal: ServoCalibration) -> None:
    """Set the keys of one ``[[servo]]`` table in place (others keep their text)."""
    table["channel"] = channel
    if cal.name:
        table["name"] = cal.name
    points = tomlkit.array()
    for pulse, angle in cal.points:
        points.append([round(pulse, 2), round(angle, 3)])
    table["points"] = points
    table["min_pulse_us"] = round(cal.min_pulse_us, 2)
    table["max_pulse_us"] = round(cal.max_pulse_us, 2)


def calibration_section(doc: Mapping[str, Any]) -> str:
    """Where a calibration file keeps its ``[[servo]]`` tables: ``""`` (top level).

    (A hand profile keeps its calibrations in its joint tables instead:
    :func:`handctl.drivers.maestro_profile.save_joint_calibration`.)
    """
    return ""


def save_calibration(path: str | Path, channel: int, cal: ServoCalibration, *,
                     section: str | None = None, header: str = "",
                     check: Callable[[str], Any] | None = None) -> str:
    """Put ``cal`` for ``channel`` into the file at ``path``; nothing else changes.

    An existing file (a calibration file or a hand profile) is edited in place
    with :func:`handctl.fileio.edit_toml`: the ``[[servo]]`` table of that
    channel at ``section`` (default: found from the file's layout, see
    :func:`calibration_section`) gets the new points and limits, or a table is
    appended; every other table, key and comment keeps its bytes. The new
    text is validated (every ``[[servo]]`` table, then ``check``) before the
    file is replaced atomically. A missing file is created with ``header`` as
    comments. Returns the section written.
    """
    p = Path(path)
    if not p.exists():
        where = section or ""
        doc = tomlkit.document()
        for line in header.splitlines():
            doc.add(tomlkit.comment(line) if line else tomlkit.nl())
        if header:
            doc.add(tomlkit.nl())
        node: Any = table_path(doc, where) if where else doc
        aot = tomlkit.aot()
        aot.append(calibration_table(channel, cal))
        node.append("servo", aot)
        text = tomlkit.dumps(doc)
        _check(p, text, where, check)
        atomic_write_text(p, text)
        return where
    chosen: list[str] = []

    def change(doc: TOMLDocument) -> None:
        where = calibration_section(doc) if section is None else section
        chosen.append(where)
        try:
            node = table_path(doc, where, create=False) if where else doc
        except KeyError:
            raise ConfigError(str(p), where, "missing section") from None
        tables = node.get("servo")
        if tables is None:
            aot = tomlkit.aot()
            aot.append(calibration_table(channel, cal))
            node.append("servo", aot)
            return
        key = f"{where}.servo" if where else "servo"
        if not isinstance(tables, AoT):
            raise ConfigError(str(p), key, "is not an array of [[servo]] tables")
        for table in tables:
            if table.get("channel") == channel:
                _fill_table(table, channel, cal)
                return
        new = calibration_table(channel, cal)
        new.add(tomlkit.nl())  # keep a blank line before whatever table follows
        tables.append(new)

    edit_toml(p, change, check=lambda text: _check(p, text, chosen[-1], check))
    return chosen[-1]


def _check(path: Path, text: str, section: str, check: Callable[[str], Any] | None) -> None:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:  # a bug here, never the user's file
        raise ConfigError(str(path), section, f"edit produced invalid TOML: {exc}") from None
    calibrations_from_data(path, data, section)
    if check is not None:
        check(text)


def write_calibrations(path: str | Path, calibrations: Mapping[int, ServoCalibration],
                       header: str = "") -> None:
    """Write a new calibration file of ``[[servo]]`` tables (atomically; replaces ``path``)."""
    doc = tomlkit.document()
    for line in header.splitlines():
        doc.add(tomlkit.comment(line) if line else tomlkit.nl())
    if header:
        doc.add(tomlkit.nl())
    aot = tomlkit.aot()
    for channel, cal in sorted(calibrations.items()):
        aot.append(calibration_table(channel, cal))
    doc.append("servo", aot)
    atomic_write_text(path, tomlkit.dumps(doc))
