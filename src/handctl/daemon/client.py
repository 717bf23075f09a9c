"""A client of the daemon's local API (``handctl ctl``, the demo, tests, benchmarks).

One JSON-RPC 2.0 request per line over the daemon's Unix socket; replies
and ``notify`` messages come back one per line. :class:`DaemonClient` is
blocking and keeps notifications that arrive while it waits for a reply in
:attr:`DaemonClient.notifications` (a bounded deque).

:func:`default_socket` is where the daemon listens unless told otherwise,
the same rule for both sides: ``$HANDCTL_SOCKET``; else systemd's
``$RUNTIME_DIRECTORY`` (``RuntimeDirectory=handctl`` in the unit); else
``$XDG_RUNTIME_DIR/handctl/``; else ``/tmp/handctl-<uid>/`` (a directory
only its owner can enter); the file is ``handctl.sock``. A client with none
of its own finds the system daemon's ``/run/handctl/handctl.sock``.
"""

from __future__ import annotations

import itertools
import json
import os
import socket
import time
from collections import deque
from pathlib import Path
from typing import Any

from handctl.errors import HandctlError

#: where the example systemd unit's daemon listens (RuntimeDirectory=handctl)
SYSTEM_SOCKET = Path("/run/handctl/handctl.sock")


def default_socket(*, client: bool = False) -> Path:
    """The socket path the daemon listens on by default (see the module docstring).

    ``client=True`` (``handctl ctl``): the same rule, except that when no variable
    names a socket and the user's own does not exist, the system daemon's
    (:data:`SYSTEM_SOCKET`) is used if it exists.
    """
    if os.environ.get("HANDCTL_SOCKET"):
        return Path(os.environ["HANDCTL_SOCKET"])
    base = os.environ.get("RUNTIME_DIRECTORY")
    if base:
        # RUNTIME_DIRECTORY may list several directories separated by ':'
        return Path(base.split(":")[0]) / "handctl.sock"
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    own = (Path(xdg) / "handctl" if xdg else Path(f"/tmp/handctl-{os.getuid()}")) \
        / "handctl.sock"
    if client and not own.exists() and SYSTEM_SOCKET.exists():
        return SYSTEM_SOCKET
    return own


class ApiError(HandctlError):
    """The daemon answered with a JSON-RPC error."""

    def __init__(self, method: str, error: dict[str, Any]) -> None:
        self.method = method
        self.code = int(error.get("code", 0))
        self.error_message = str(error.get("message", ""))
        self.data: dict[str, Any] = error.get("data") or {}
        super().__init__(self.error_message or f"{method}: error {self.code}")

    @property
    def field(self) -> str | None:
        """The bad parameter, when the daemon named one."""
        value = self.data.get("field")
        return value if isinstance(value, str) else None


class ConnectionFailed(HandctlError):
    """No daemon listens on the socket, or it went away."""


class DaemonClient:
    """A blocking connection to the daemon's socket."""

    def __init__(self, path: str | Path | None = None, timeout_s: float = 35.0) -> None:
        self.path = Path(path) if path is not None else default_socket(client=True)
        self.timeout_s = timeout_s
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            self._sock.connect(str(self.path))
        except OSError as exc:
            self._sock.close()
            raise ConnectionFailed(f"cannot connect to the daemon at {self.path}: "
                                   f"{exc.strerror or exc} (is `handctl daemon` running?)"
                                   ) from None
        self._buffer = b""
        self._ids = itertools.count(1)
        self.notifications: deque[dict[str, Any]] = deque(maxlen=10000)

    def send_raw(self, data: bytes) -> None:
        """Send bytes as they are (tests of malformed input)."""
        try:
            self._sock.sendall(data)
        except OSError as exc:
            raise ConnectionFailed(f"daemon at {self.path}: {exc}") from None

    def read_message(self, timeout_s: float | None = None) -> dict[str, Any]:
        """The next line from the daemon, decoded."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while b"\n" not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"no message from the daemon within "
                                   f"{self.timeout_s if timeout_s is None else timeout_s:.1f} s")
            self._sock.settimeout(remaining)
            try:
                chunk = self._sock.recv(65536)
            except TimeoutError:
                continue
            except OSError as exc:
                raise ConnectionFailed(f"daemon at {self.path}: {exc}") from None
            if not chunk:
                raise ConnectionFailed(f"the daemon at {self.path} closed the connection")
            self._buffer += chunk
        line, _, self._buffer = self._buffer.partition(b"\n")
        msg: dict[str, Any] = json.loads(line)
        return msg

    def reply_to(self, rid: Any, timeout_s: float | None = None) -> dict[str, Any]:
        """Wait for the reply with id ``rid`` (notifications are kept aside)."""
        while True:
            msg = self.read_message(timeout_s)
            if "id" not in msg and msg.get("method"):
                self.notifications.append(msg)
                continue
            if msg.get("id") == rid or msg.get("id") is None:
                return msg

    def request(self, method: str, params: dict[str, Any] | None = None,
                timeout_s: float | None = None) -> dict[str, Any]:
        """Send a request and return the whole reply object (result or error)."""
        rid = next(self._ids)
        msg: dict[str, Any] = {"jsonrpc": "2.0", "id": rid, "method": method}
        if params is not None:
            msg["params"] = params
        self.send_raw(json.dumps(msg).encode() + b"\n")
        return self.reply_to(rid, timeout_s)

    def call(self, method: str, params: dict[str, Any] | None = None,
             timeout_s: float | None = None) -> Any:
        """The result of ``method``; :class:`ApiError` on a JSON-RPC error."""
        reply = self.request(method, params, timeout_s)
        if "error" in reply:
            raise ApiError(method, reply["error"])
        return reply.get("result")

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> DaemonClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
