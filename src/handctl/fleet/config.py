"""Loading a zenoh configuration for the bridge or a client, with the project's rules.

zenoh's defaults are made for discovery: multicast scouting on, and a peer listens on
``tcp/[::]:0`` (every interface). A hand that can be moved over the network must not be
found or reached by accident, so a config used by handctl has to say both things
itself (:func:`load`): ``scouting.multicast.enabled: false`` and an explicit
``listen.endpoints`` (``[]`` for a client that only connects). A lab that opens a hand
to its network writes those endpoints (``tls/...``) on purpose; see docs/fleet.md.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from handctl.errors import ConfigError


def _get(config: Any, key: str) -> Any:
    return json.loads(config.get_json(key))


def check(config: Any, where: str) -> None:
    """ConfigError unless ``config`` turns multicast scouting off and names its listen
    endpoints (module docstring)."""
    if _get(config, "scouting/multicast/enabled") is not False:
        raise ConfigError(where, "scouting.multicast.enabled",
                          "must be false: handctl names its peers explicitly (connect / "
                          "listen endpoints), it never announces a hand by multicast")
    import zenoh

    # left out, the value is zenoh's per-mode default (a peer on tcp/[::]:0)
    if _get(config, "listen/endpoints") in (None, _get(zenoh.Config(), "listen/endpoints")):
        raise ConfigError(where, "listen.endpoints",
                          "must be given (zenoh's default listens on every interface); "
                          'e.g. ["tcp/127.0.0.1:7447"], or [] to only connect')


def load(path: str | Path, *, listen: list[str] | None = None,
         connect: list[str] | None = None) -> Any:
    """The ``zenoh.Config`` in ``path`` (JSON5), checked; ``listen`` / ``connect``
    replace its endpoints (the fleet simulation gives every daemon its own port)."""
    import zenoh

    where = str(path)
    try:
        config = zenoh.Config.from_file(str(path))
    except Exception as exc:  # zenoh raises ZError with the parser's message
        if not Path(path).is_file():
            raise ConfigError(where, "", "no such file") from None
        raise ConfigError(where, "", f"not a valid zenoh config: {exc}") from None
    if listen is not None:
        config.insert_json5("listen/endpoints", json.dumps(listen))
    if connect is not None:
        config.insert_json5("connect/endpoints", json.dumps(connect))
    check(config, where)
    return config


def endpoints(config: Any, what: str = "listen") -> list[str]:
    """The config's ``listen`` or ``connect`` endpoints (plain list of strings)."""
    value = _get(config, f"{what}/endpoints")
    if isinstance(value, dict):  # per-mode form {"peer": [...], "router": [...]}
        mode = _get(config, "mode") or "peer"
        value = value.get(mode, [])
    return [str(v) for v in value or []]
