"""Writing calibrated oil-model coefficients into the TUM hand profile, atomically.

The profile's schema and validation live in :mod:`handctl.hands.tum_profile`
(re-exported here for the calibration's callers). :func:`write_coefficients`
replaces exactly one drive's ``[joint.<drive>.coefficients]``,
``[joint.<drive>.hose_loss]`` and ``[joint.<drive>.calibration]`` tables (the
drive's calibration lives in its joint table) with the format-preserving TOML editor
(:func:`handctl.fileio.edit_toml`: comments and the rest of the file stay as
written), checks that the new text validates and round-trips, and only then
swaps it in atomically (temporary file, fsync, rename): an interrupted or
failed write never leaves a half-written or invalid profile behind.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import msgspec

from handctl.errors import ConfigError
from handctl.fileio import edit_toml, table_path
from handctl.hands.tum_profile import CalibrationInfo, TumProfile, load_profile, validate
from protocols.hydraulic.oil_model import OilCoefficients

__all__ = ["CalibrationInfo", "TumProfile", "load_profile", "write_coefficients"]


def _set_table(doc: Any, dotted: str, values: dict[str, Any]) -> None:
    table = table_path(doc, dotted)
    for key in list(table.keys()):
        if key not in values:
            del table[key]
    for key, value in values.items():
        table[key] = value


def write_coefficients(path: str | Path, drive: str, coefficients: OilCoefficients,
                       info: CalibrationInfo, *, hose_bar_s_per_m: float = 0.0) -> TumProfile:
    """Write one drive's coefficients + calibration info atomically; returns the new profile.

    The profile must already be valid and name ``drive``; the new text is
    validated (and must give back exactly ``coefficients``) before it replaces
    the file.
    """
    p = Path(path)
    old = load_profile(p)
    old.drive_named(drive, str(p))
    info_map = {k: v for k, v in msgspec.structs.asdict(info).items()
                if not (isinstance(v, float) and math.isnan(v))}
    result: list[TumProfile] = []

    def change(doc: Any) -> None:
        _set_table(doc, f"joint.{drive}.coefficients", coefficients.to_mapping())
        _set_table(doc, f"joint.{drive}.hose_loss", {"bar_s_per_m": float(hose_bar_s_per_m)})
        _set_table(doc, f"joint.{drive}.calibration", info_map)

    def check(text: str) -> None:
        new = validate(str(p), tomllib.loads(text))
        if new.coefficients_for(drive) != coefficients:
            raise ConfigError(str(p), f"joint.{drive}.coefficients", "rewrite did not "
                                                                     "round-trip")
        result.append(new)

    edit_toml(p, change, check=check)
    return result[0]
