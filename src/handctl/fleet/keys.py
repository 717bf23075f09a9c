"""Key expressions of the fleet bridge, in one place for the bridge and its clients.

Every hand is ``hands/<name>``; under it:

==========================  ===========================================================
``hands/<name>/state``      the loop's state, decimated (publisher, congestion: drop)
``hands/<name>/events``     supervisor transitions, faults, lifecycle (reliable, block)
``hands/<name>/alive``      liveliness token while the daemon runs
``hands/<name>/rpc/<m>``    queryable: the daemon's API method ``m``
==========================  ===========================================================

``<name>`` is one key chunk: letters, digits, ``_`` and ``-`` (no ``/`` and none of
zenoh's wildcard or verbatim characters ``* $ # ?``), so a name can never widen a
subscription or a query to other hands.
"""

from __future__ import annotations

import re

ROOT = "hands"
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]{0,63}")


def check_name(name: str) -> str:
    """``name`` if it is a valid hand name (one key chunk), else ValueError saying why."""
    if not _NAME.fullmatch(name):
        raise ValueError(f"hand name {name!r}: use 1-64 letters, digits, '_' or '-' "
                         "(one zenoh key chunk, no wildcards)")
    return name


def prefix(name: str) -> str:
    return f"{ROOT}/{check_name(name)}"


def state(name: str) -> str:
    return f"{prefix(name)}/state"


def events(name: str) -> str:
    return f"{prefix(name)}/events"


def alive(name: str) -> str:
    return f"{prefix(name)}/alive"


def rpc(name: str, method: str) -> str:
    return f"{prefix(name)}/rpc/{method}"


def rpc_all(name: str) -> str:
    """What one hand's queryable serves: every method."""
    return f"{prefix(name)}/rpc/*"


#: every hand's state / events / liveliness (for planners and viewers)
ALL_STATES = f"{ROOT}/*/state"
ALL_EVENTS = f"{ROOT}/*/events"
ALL_ALIVE = f"{ROOT}/*/alive"


def hand_of(key: str) -> str:
    """The hand name in a key under ``hands/<name>/...`` (ValueError otherwise)."""
    parts = key.split("/")
    if len(parts) < 3 or parts[0] != ROOT:
        raise ValueError(f"not a hand key: {key!r}")
    return parts[1]


def method_of(key: str) -> str:
    """The method in ``hands/<name>/rpc/<method>`` (ValueError otherwise)."""
    parts = key.split("/")
    if len(parts) != 4 or parts[0] != ROOT or parts[2] != "rpc" or not parts[3]:
        raise ValueError(f"not an rpc key: {key!r}")
    return parts[3]


def parse_target(text: str) -> str:
    """``hands/<name>`` (or a bare ``<name>``) as given to ``handctl ctl --zenoh``: the
    hand name."""
    parts = text.strip("/").split("/")
    if len(parts) == 2 and parts[0] == ROOT:
        return check_name(parts[1])
    if len(parts) == 1:
        return check_name(parts[0])
    raise ValueError(f"expected hands/<name>, got {text!r}")
