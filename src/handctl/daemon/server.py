"""The local API: JSON-RPC 2.0 on a Unix domain socket only its owner can use.

One JSON text per line each way (newline framing: compact JSON never holds a
raw newline, and ``socat - UNIX-CONNECT:...`` is a usable client). The server
runs an asyncio loop on its own thread; the control loop never waits for it.
Requests go through :class:`~handctl.daemon.methods.Dispatcher` (the one
validation every transport shares) and each client's requests are answered
in order.

Access: the socket is created with mode 0600 in a directory the daemon
creates 0700 (or systemd's ``RuntimeDirectory=``), and every connection's
peer is checked with ``SO_PEERCRED``: only the daemon's own user (or root)
is served.

**The loop first.** The API thread keeps to a share of the CPU
(:class:`CpuBudget`, 25 % of a core by default): a flood of requests waits in
the socket rather than taking the interpreter lock from the loop.

**Slow clients.** Nothing a client does can stall the control loop (which
only publishes snapshots) or other clients (each has its own task). Per
client, the bytes waiting to be written are bounded by ``high_water``:

* above it, subscription ticks for that client are skipped: its deltas are
  computed against what it was last *sent*, so the next one carries every
  change (intermediate values coalesced, counted in ``coalesced``) and
  events are kept in the event ring until it catches up (``events_lost`` if
  it falls further behind than the ring);
* above it, the server also stops reading that client's requests, so replies
  cannot pile up either;
* a client whose buffer stays above ``high_water`` for ``stall_s`` is
  disconnected (logged; counted in ``dropped_slow``).
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import os
import socket
import stat
import struct
import threading
import time
from concurrent.futures import Future
from pathlib import Path
from typing import Any

from handctl.daemon.board import ENCODER
from handctl.daemon.methods import TOPICS, Dispatcher
from handctl.daemon.rpc import (
    INTERNAL_ERROR,
    INVALID_REQUEST,
    MAX_REQUEST_BYTES,
    Request,
    RpcError,
    error_reply,
    notification,
    parse,
    result_reply,
)
from handctl.daemon.subscriptions import STATE_TOPICS, Subscription
from handctl.errors import HandctlError

log = logging.getLogger(__name__)


class SocketInUse(HandctlError):
    """Another daemon answers on the socket path, or the path is not a socket."""


class CpuBudget:
    """Keeps the API thread's CPU time to ``share`` of each ``window_s`` of wall time.

    Python threads share one interpreter lock and have no priorities: an API
    thread busy with a flood of requests would take the lock from the control
    loop and its bus threads (a fuzz of 2500 requests/s made the feedback go
    stale). Past its share the API thread sleeps (releasing the lock) until the
    window ends; the requests wait in the socket meanwhile. ``time.thread_time``
    measures this thread's CPU time only.
    """

    def __init__(self, share: float = 0.25, window_s: float = 0.02) -> None:
        self.share = share
        self.window_s = window_s
        self._t0 = time.monotonic()
        self._cpu0 = time.thread_time()
        self.throttled_s = 0.0

    async def spend(self) -> None:
        """Call after each piece of work; sleeps when the window's share is used up."""
        now = time.monotonic()
        if now - self._t0 >= self.window_s:
            self._t0, self._cpu0 = now, time.thread_time()
            return
        if time.thread_time() - self._cpu0 > self.share * self.window_s:
            pause = self._t0 + self.window_s - now
            self.throttled_s += pause
            await asyncio.sleep(pause)
            self._t0, self._cpu0 = time.monotonic(), time.thread_time()


class _Client:
    def __init__(self, name: str, writer: asyncio.StreamWriter) -> None:
        self.name = name
        self.writer = writer
        self.subscription: Subscription | None = None
        self.over_since: float | None = None

    @property
    def buffered(self) -> int:
        return self.writer.transport.get_write_buffer_size()

    def send(self, obj: Any) -> None:
        self.writer.write(ENCODER.encode(obj) + b"\n")


class ApiServer:
    """The socket server thread (see the module docstring)."""

    def __init__(self, path: str | Path, dispatcher: Dispatcher, *, max_clients: int = 32,
                 high_water: int = 256 * 1024, stall_s: float = 10.0,
                 cpu_share: float = 0.25) -> None:
        self.path = Path(path)
        self.dispatcher = dispatcher
        self.max_clients = max_clients
        self.high_water = high_water
        self.stall_s = stall_s
        self.clients: set[_Client] = set()
        self.served = 0
        self.refused = 0
        self.dropped_slow = 0
        self._aloop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready: Future[None] = Future()
        self._stop: asyncio.Event | None = None
        self.budget = CpuBudget(cpu_share)

    # -- life ----------------------------------------------------------------------------------
    def start(self) -> None:
        """Bind the socket (SocketInUse if a daemon already answers there) and serve."""
        sock = self._bind()
        self._thread = threading.Thread(target=self._thread_main, args=(sock,),
                                        name="api", daemon=True)
        self._thread.start()
        self._ready.result(timeout=10)

    def _bind(self) -> socket.socket:
        directory = self.path.parent
        if not directory.exists():
            directory.mkdir(mode=0o700, parents=True)
        if self.path.exists() or self.path.is_symlink():
            mode = self.path.lstat().st_mode
            if not stat.S_ISSOCK(mode):
                raise SocketInUse(f"{self.path} exists and is not a socket; not touching it")
            probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                probe.connect(str(self.path))
            except OSError as exc:
                if exc.errno not in (errno.ECONNREFUSED, errno.ENOENT):
                    raise SocketInUse(f"{self.path}: {exc}") from None
                self.path.unlink()  # left behind by a daemon that died
            else:
                raise SocketInUse(f"a daemon already listens on {self.path}")
            finally:
                probe.close()
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        old = os.umask(0o177)
        try:
            sock.bind(str(self.path))
        finally:
            os.umask(old)
        os.chmod(self.path, 0o600)
        sock.listen(16)
        sock.setblocking(False)
        return sock

    def _thread_main(self, sock: socket.socket) -> None:
        try:
            asyncio.run(self._main(sock))
        except Exception:
            log.exception("API server stopped")

    async def _main(self, sock: socket.socket) -> None:
        self._aloop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        server = await asyncio.start_unix_server(self._serve, sock=sock,
                                                 limit=MAX_REQUEST_BYTES * 2)
        fanout = asyncio.create_task(self._fanout())
        self._ready.set_result(None)
        try:
            await self._stop.wait()
        finally:
            fanout.cancel()
            server.close()
            for c in list(self.clients):
                c.writer.close()
            with contextlib.suppress(Exception):
                await server.wait_closed()

    def close(self) -> None:
        """Stop serving and remove the socket file (idempotent)."""
        aloop, self._aloop = self._aloop, None
        if aloop is not None and self._stop is not None:
            with contextlib.suppress(RuntimeError):  # its loop already ended
                aloop.call_soon_threadsafe(self._stop.set)
        if self._thread is not None:
            self._thread.join(5.0)
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    # -- one client ----------------------------------------------------------------------------
    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        sock = writer.get_extra_info("socket")
        pid, uid = _peer(sock)
        if uid is not None and uid not in (os.getuid(), 0):
            self.refused += 1
            log.warning("refused API connection from uid %s (pid %s)", uid, pid)
            writer.close()
            return
        if len(self.clients) >= self.max_clients:
            self.refused += 1
            writer.write(ENCODER.encode(error_reply(None, RpcError(
                INVALID_REQUEST, f"too many clients (max {self.max_clients})"))) + b"\n")
            writer.close()
            return
        client = _Client(f"pid {pid}" if pid else "client", writer)
        self.clients.add(client)
        try:
            await self._requests(reader, client)
        except (ConnectionError, asyncio.IncompleteReadError, asyncio.CancelledError):
            pass  # the client left, or the server is closing
        finally:
            self.clients.discard(client)
            writer.close()
            with contextlib.suppress(Exception):
                await writer.wait_closed()

    async def _requests(self, reader: asyncio.StreamReader, client: _Client) -> None:
        buffer = b""
        discarding = False
        while True:
            while client.buffered > self.high_water:  # do not read while it does not read
                if client.writer.is_closing():
                    return
                await asyncio.sleep(0.05)
            chunk = await reader.read(65536)
            if not chunk:
                return
            buffer += chunk
            while True:
                line, sep, rest = buffer.partition(b"\n")
                if not sep:
                    if len(buffer) > MAX_REQUEST_BYTES:
                        if not discarding:
                            client.send(error_reply(None, RpcError(
                                INVALID_REQUEST, f"request longer than {MAX_REQUEST_BYTES} "
                                "bytes; discarded up to the next newline")))
                        discarding = True
                        buffer = b""
                    break
                buffer = rest
                if discarding:
                    discarding = False
                    continue
                if line.strip():
                    await self._line(line, client)
                    await self.budget.spend()

    async def _line(self, line: bytes, client: _Client) -> None:
        items, batch = parse(line)
        replies = []
        for item in items:
            if isinstance(item, Request):
                reply = await self._one(item, client)
            else:
                rid, err = item
                reply = error_reply(rid, err)
            if reply is not None:
                replies.append(reply)
        self.served += 1
        if not replies:
            return
        client.send(replies if batch else replies[0])

    async def _one(self, req: Request, client: _Client) -> dict[str, Any] | None:
        d = self.dispatcher
        try:
            out = d.submit(req.method, req.params, client=client.name)
            if req.method == "subscribe":
                out = self._subscribe(client, req.params)
            elif req.method == "unsubscribe":
                out = {"subscribed": client.subscription is not None}
                client.subscription = None
            elif isinstance(out, Future):
                try:
                    # shield: a timeout here must not cancel the loop's future
                    await asyncio.wait_for(asyncio.shield(asyncio.wrap_future(out)),
                                           d.timeout_s(req.method))
                except TimeoutError:
                    raise d.timed_out(req.method) from None
                except Exception:
                    pass  # settle() maps the error
                out = d.settle(req.method, out)
        except RpcError as err:
            return None if req.notification else error_reply(req.id, err)
        except Exception as exc:
            log.exception("API method %s", req.method)
            internal = RpcError(INTERNAL_ERROR, f"{req.method}: internal error: "
                                f"{type(exc).__name__}: {exc}")
            return None if req.notification else error_reply(req.id, internal)
        return None if req.notification else result_reply(req.id, out)

    def _subscribe(self, client: _Client, params: dict[str, Any]) -> dict[str, Any]:
        topics = list(params.get("topics") or TOPICS)
        rate = float(params.get("rate_hz") or 10.0)
        sub = Subscription(topics, rate, self.dispatcher.loop.board.events)
        client.subscription = sub
        current = self._current(set(topics))
        first = sub.delta(time.monotonic(), current) or {}
        return {"topics": topics, "rate_hz": rate, "initial": first.get("changes", {})}

    # -- streaming -----------------------------------------------------------------------------
    def _current(self, topics: set[str]) -> dict[str, Any]:
        sections = [t for t in STATE_TOPICS if t in topics]
        return self.dispatcher.status(sections) if sections else {}

    async def _fanout(self) -> None:
        while True:
            subs = [c for c in self.clients if c.subscription is not None]
            period = min((c.subscription.period_s for c in subs if c.subscription),
                         default=0.1)
            await asyncio.sleep(min(period, 0.1))
            now = time.monotonic()
            due = []
            for c in subs:
                sub = c.subscription
                if sub is None or not sub.due(now) or c.writer.is_closing():
                    continue
                if c.buffered > self.high_water:
                    # not reading: skip its tick before any work is done for it
                    sub.skip(now)
                    if c.over_since is None:
                        c.over_since = now
                    elif now - c.over_since > self.stall_s:
                        self.dropped_slow += 1
                        log.warning("API client %s has not read for %.0f s; disconnected",
                                    c.name, self.stall_s)
                        c.writer.transport.abort()
                    continue
                c.over_since = None
                due.append(c)
            if not due:
                continue
            wanted: set[str] = set()
            for c in due:
                assert c.subscription is not None
                wanted.update(c.subscription.topics)
            try:
                current = self._current(wanted)
            except Exception:
                log.exception("subscription status")
                continue
            for c in due:
                sub = c.subscription
                assert sub is not None
                params = sub.delta(now, current)
                if params is not None:
                    c.send(notification("notify", params))
            await self.budget.spend()

    def as_dict(self) -> dict[str, Any]:
        """For ``status``."""
        return {"socket": str(self.path), "clients": len(self.clients),
                "subscribers": sum(1 for c in self.clients if c.subscription is not None),
                "lines_served": self.served, "refused": self.refused,
                "coalesced": sum(c.subscription.coalesced for c in self.clients
                                 if c.subscription is not None),
                "dropped_slow": self.dropped_slow, "high_water_bytes": self.high_water,
                "max_buffered_bytes": max((c.buffered for c in self.clients), default=0),
                "cpu_share": self.budget.share, "throttled_s": self.budget.throttled_s}


def _peer(sock: socket.socket | None) -> tuple[int | None, int | None]:
    """(pid, uid) of a Unix-socket peer (SO_PEERCRED), or (None, None) if unknown."""
    if sock is None or not hasattr(socket, "SO_PEERCRED"):
        return None, None
    try:
        creds = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    except OSError:
        return None, None
    pid, uid, _gid = struct.unpack("3i", creds)
    return pid, uid
