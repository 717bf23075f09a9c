"""``module.ATTR=literal,...``: module constants a benchmark or trace sets before it runs
(a variant to compare in one run, e.g. ``firmware_sim.transports.pty_serial.RX_SPIN_S=0``)."""

from __future__ import annotations

import ast
import importlib


class SettingError(ValueError):
    """A setting names no module constant or its value is not a Python literal."""


def apply(spec: str) -> None:
    """Set every ``module.ATTR=literal`` of the comma-separated ``spec``."""
    for item in filter(None, (part.strip() for part in spec.split(","))):
        target, eq, literal = item.partition("=")
        module, _, attr = target.rpartition(".")
        if not eq or not module:
            raise SettingError(f"{item!r} is not module.ATTR=value")
        try:
            mod = importlib.import_module(module)
        except ImportError as exc:
            raise SettingError(f"{item!r}: no module {module!r} ({exc})") from None
        if not hasattr(mod, attr):
            raise SettingError(f"{item!r}: {module} has no {attr}")
        try:
            value = ast.literal_eval(literal)
        except (ValueError, SyntaxError):
            raise SettingError(f"{item!r}: {literal!r} is not a Python literal") from None
        setattr(mod, attr, value)
