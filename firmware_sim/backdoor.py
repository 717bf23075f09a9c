"""The simulator's backdoor: ground truth and fault injection, one JSON protocol for all.

Every simulator exposes a table of *operations* (``{"truth": fn, "faults":
fn, ...}``); :class:`Backdoor` runs them in-process (tests call
:meth:`Backdoor.call`) and :class:`BackdoorServer` serves the same table to
another process on a Unix domain socket, owner-only (the socket sits in a
fresh 0700 directory and is itself 0600: no network, no other user).

Protocol (JSON lines, UTF-8, one request per line, one reply per line, in order):

* request: ``{"op": "NAME", ...parameters}``
* reply: ``{"ok": true, ...results}`` or ``{"ok": false, "error": "one line"}``
* ``{"op": "ops"}`` lists the operations with a one-line description each.

An operation is a callable ``fn(request: dict) -> dict``; it raises
:class:`BackdoorError` (or ``ValueError``/``TypeError``/``KeyError``) for a bad
request, which becomes ``ok: false`` with the message; nothing else in the
simulator is disturbed. Lines longer than :data:`MAX_LINE` are refused.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import shutil
import socket
import tempfile
import threading
from collections.abc import Callable, Mapping
from typing import Any

log = logging.getLogger(__name__)

#: Longest request line accepted, bytes.
MAX_LINE = 65536

Operation = Callable[[dict[str, Any]], dict[str, Any]]


class BackdoorError(ValueError):
    """A backdoor request that cannot be executed (bad op, bad parameter)."""


class Backdoor:
    """A table of operations, callable in-process; :meth:`handle` never raises."""

    def __init__(self, ops: Mapping[str, Operation] | None = None) -> None:
        self._ops: dict[str, Operation] = {}
        for name, fn in (ops or {}).items():
            self.add(name, fn)

    def add(self, name: str, fn: Operation) -> None:
        """Register operation ``name`` (a later registration of the same name is an error)."""
        if name in self._ops or name == "ops":
            raise ValueError(f"backdoor operation {name!r} is registered twice")
        self._ops[name] = fn

    def extend(self, ops: Mapping[str, Operation], prefix: str = "") -> None:
        """Register several operations, optionally as ``prefix.name``."""
        for name, fn in ops.items():
            self.add(f"{prefix}.{name}" if prefix else name, fn)

    @property
    def names(self) -> list[str]:
        """Registered operation names, sorted."""
        return sorted(self._ops)

    def call(self, op: str, **params: Any) -> dict[str, Any]:
        """Run ``op`` in-process; raises :class:`BackdoorError` where the socket says ok: false."""
        reply = self.handle({"op": op, **params})
        if not reply.get("ok"):
            raise BackdoorError(str(reply.get("error")))
        reply.pop("ok")
        return reply

    def handle(self, request: Any) -> dict[str, Any]:
        """Execute one decoded request; returns the reply object."""
        try:
            if not isinstance(request, dict):
                raise BackdoorError("a request is a JSON object with an 'op' key")
            op = request.get("op")
            if op == "ops":
                return {"ok": True, "ops": {n: _doc(fn) for n, fn in sorted(self._ops.items())}}
            fn = self._ops.get(op) if isinstance(op, str) else None
            if fn is None:
                raise BackdoorError(f"unknown op {op!r}; known: {', '.join(self.names)}")
            result = fn(request)
            return {"ok": True, **result}
        except (BackdoorError, ValueError, TypeError, KeyError) as exc:
            return {"ok": False, "error": _one_line(exc)}
        except Exception as exc:  # a simulator bug must not kill the backdoor
            log.exception("backdoor op failed")
            return {"ok": False, "error": f"internal error: {_one_line(exc)}"}

    def handle_line(self, line: bytes | str) -> bytes:
        """One request line in, one reply line out (with the newline)."""
        try:
            text = line.decode("utf-8") if isinstance(line, bytes) else line
            request = json.loads(text)
        except (ValueError, RecursionError) as exc:
            # JSONDecodeError and UnicodeDecodeError are ValueErrors; so is an integer of
            # more than 4300 digits; deep nesting ("[[[[...") exhausts the recursion limit.
            why = "nested too deeply" if isinstance(exc, RecursionError) else _one_line(exc)
            reply: dict[str, Any] = {"ok": False, "error": f"not a JSON line: {why}"}
        else:
            reply = self.handle(request)
        try:
            text = json.dumps(reply, default=_jsonable, allow_nan=False)
        except ValueError:  # NaN or infinity in a result: JSON has no such numbers
            text = json.dumps(_finite(reply), default=_jsonable, allow_nan=False)
        except TypeError as exc:
            text = json.dumps({"ok": False, "error": f"internal error: {_one_line(exc)}"})
        return (text + "\n").encode("utf-8")


class BackdoorServer:
    """Serves a :class:`Backdoor` on a Unix domain socket (owner-only) until closed.

    ``endpoint`` is ``unix:/path/backdoor.sock``, the form printed on READY lines.
    """

    def __init__(self, backdoor: Backdoor, path: str | None = None) -> None:
        self.backdoor = backdoor
        self._dir: str | None = None
        if path is None:
            self._dir = tempfile.mkdtemp(prefix="handctl-sim-")  # mode 0700
            path = os.path.join(self._dir, "backdoor.sock")
        self.path = path
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        old = os.umask(0o177)
        try:
            self._sock.bind(path)
        finally:
            os.umask(old)
        os.chmod(path, 0o600)
        self._sock.listen(8)
        self._closed = threading.Event()
        self._conns: set[socket.socket] = set()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._accept_loop, name=f"backdoor {path}",
                                        daemon=True)
        self._thread.start()

    @property
    def endpoint(self) -> str:
        """``unix:PATH``."""
        return f"unix:{self.path}"

    def _accept_loop(self) -> None:
        while not self._closed.is_set():
            try:
                conn, _ = self._sock.accept()
            except OSError:
                return
            with self._lock:
                self._conns.add(conn)
            threading.Thread(target=self._serve, args=(conn,), daemon=True,
                             name=f"backdoor-conn {self.path}").start()

    def _serve(self, conn: socket.socket) -> None:
        buffer = b""
        try:
            while not self._closed.is_set():
                chunk = conn.recv(65536)
                if not chunk:
                    return
                buffer += chunk
                while b"\n" in buffer:
                    line, buffer = buffer.split(b"\n", 1)
                    if line.strip():
                        conn.sendall(self.backdoor.handle_line(line))
                if len(buffer) > MAX_LINE:
                    buffer = b""
                    conn.sendall(b'{"ok": false, "error": "request line too long"}\n')
        except OSError:
            return
        finally:
            with self._lock:
                self._conns.discard(conn)
            with contextlib.suppress(OSError):
                conn.close()

    def close(self) -> None:
        """Stop serving and remove the socket (idempotent)."""
        if self._closed.is_set():
            return
        self._closed.set()
        with contextlib.suppress(OSError):
            self._sock.shutdown(socket.SHUT_RDWR)
        with contextlib.suppress(OSError):
            self._sock.close()
        with self._lock:
            for conn in list(self._conns):
                with contextlib.suppress(OSError):
                    conn.shutdown(socket.SHUT_RDWR)
        self._thread.join(timeout=2.0)
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> BackdoorServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- helpers for operations ---------------------------------------------------------------
def number(request: Mapping[str, Any], key: str, *, minimum: float | None = None,
           default: float | None = None) -> float:
    """Parameter ``key`` as a finite number (optionally >= ``minimum``), or ``default``."""
    if key not in request:
        if default is None:
            raise BackdoorError(f"missing parameter {key!r}")
        return default
    value = request[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise BackdoorError(f"{key!r} must be a finite number, got {value!r}")
    if minimum is not None and value < minimum:
        raise BackdoorError(f"{key!r} must be >= {minimum:g}, got {value!r}")
    return float(value)


def flag(request: Mapping[str, Any], key: str) -> bool:
    """Parameter ``key`` as a boolean."""
    value = request.get(key)
    if not isinstance(value, bool):
        raise BackdoorError(f"{key!r} must be true or false, got {value!r}")
    return value


def integer(request: Mapping[str, Any], key: str, allowed: Any = None) -> int:
    """Parameter ``key`` as an integer, optionally one of ``allowed``."""
    value = request.get(key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise BackdoorError(f"{key!r} must be an integer, got {value!r}")
    if allowed is not None and value not in allowed:
        raise BackdoorError(f"{key!r} must be one of {sorted(allowed)}, got {value!r}")
    return value


def _doc(fn: Operation) -> str:
    text = (getattr(fn, "__doc__", None) or "").strip()
    return text.splitlines()[0] if text else ""


def _one_line(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    if isinstance(exc, KeyError) and exc.args:
        text = f"missing or unknown key {exc.args[0]!r}"
    return " ".join(text.split())


def _finite(value: Any) -> Any:
    """``value`` with every NaN/infinite float replaced by None (JSON null)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if hasattr(value, "tolist"):
        return _finite(value.tolist())
    return value


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, set | frozenset | tuple):
        return list(value)
    if hasattr(value, "__dataclass_fields__"):
        import dataclasses

        return dataclasses.asdict(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
