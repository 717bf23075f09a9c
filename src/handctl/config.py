"""Loading configuration (hand profiles, device settings) from TOML.

Profiles are data validated on load: a wrong key, type or value is a
:class:`ConfigError` naming the file, the key path and what is allowed.
Each subsystem declares its own schema as ``msgspec.Struct`` types with
``forbid_unknown_fields=True`` and decodes through :func:`decode`.
"""

from __future__ import annotations

import copy
import re
import tomllib
from pathlib import Path
from typing import Any, TypeVar

import msgspec

from handctl.errors import ConfigError

T = TypeVar("T")


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, turning I/O and syntax errors into :class:`ConfigError`."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError as exc:
        raise ConfigError(str(p), "", "file not found") from exc
    except OSError as exc:
        raise ConfigError(str(p), "", f"cannot read: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(str(p), "", f"not UTF-8 text (byte {exc.object[exc.start]:#04x} at "
                                      f"offset {exc.start}): TOML files are UTF-8") from None
    except ValueError as exc:  # TOMLDecodeError, or an integer of more than 4300 digits
        raise ConfigError(str(p), "", f"not valid TOML: {exc}") from None


def decode(path: str | Path, data: Any, schema: type[T]) -> T:
    """Validate ``data`` (already parsed) against ``schema``.

    msgspec reports the location as ``$.servo[1].id``; it is rewritten as the
    TOML key path ``servo[1].id`` in the :class:`ConfigError`.
    """
    try:
        return msgspec.convert(data, schema, strict=True)
    except msgspec.ValidationError as exc:
        text = str(exc)
        match = re.search(r" - at `?\$\.?([^`]*)`?$", text)
        key = match.group(1) if match else ""
        why = text[: match.start()] if match else text
        if "[...]" in key:
            key = _name_table_keys(data, schema, key)
        raise ConfigError(str(path), key, why) from exc


def _name_table_keys(data: Any, schema: type[Any], key: str) -> str:
    """Replace msgspec's ``[...]`` (a key of a table of tables) by the real key.

    msgspec reports ``bus[...].kind`` for ``[bus.dxl]``; trying each key of that
    table alone finds the one that fails, so the message names ``bus.dxl.kind``.
    """
    head, _, rest = key.partition("[...]")
    node = data
    for part in filter(None, re.split(r"\.|\[(\d+)\]", head)):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return key
    if not isinstance(node, dict):
        return key
    for name in node:
        trial = copy.deepcopy(data)
        target = trial
        for part in filter(None, re.split(r"\.|\[(\d+)\]", head)):
            target = target[int(part)] if isinstance(target, list) else target[part]
        for other in [k for k in target if k != name]:
            del target[other]
        try:
            msgspec.convert(trial, schema, strict=True)
        except msgspec.ValidationError:
            return f"{head}.{name}{_name_table_keys_rest(rest)}"
    return key


def _name_table_keys_rest(rest: str) -> str:
    return rest if not rest or rest.startswith((".", "[")) else f".{rest}"


def load(path: str | Path, schema: type[T]) -> T:
    """Read and validate a TOML file in one step."""
    return decode(path, load_toml(path), schema)
