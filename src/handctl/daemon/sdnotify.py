"""systemd notification (``sd_notify``) and a watchdog fed only by a healthy loop.

The protocol is one datagram of ``KEY=VALUE`` lines to the Unix socket named
by ``$NOTIFY_SOCKET`` (a path, or ``@name`` for the abstract namespace);
systemd documents it as a stable interface (sd_notify(3)), so it is
implemented here in a few lines rather than depending on a package (the
``sdnotify`` package has no watchdog support, ``systemd-watchdog`` feeds from
a timer). Without ``$NOTIFY_SOCKET`` (not started by systemd) every call is a
no-op.

``WatchdogSec=`` in the unit makes systemd pass ``$WATCHDOG_USEC`` (and
``$WATCHDOG_PID``); systemd kills and restarts the service if no
``WATCHDOG=1`` arrives within that interval. The daemon sends it **from the
control loop's own thread**, at most every half interval and only while
:meth:`Notifier.loop_tick` is told the loop is healthy: a stalled loop, a
bus thread stuck in a driver, or deadlines missed over and over stop the
pings, and systemd restarts the daemon. A timer thread would keep pinging
through all of these, which is why there is none.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
from collections.abc import Mapping
from typing import Any

log = logging.getLogger(__name__)


class Notifier:
    """``sd_notify`` over ``$NOTIFY_SOCKET``, plus the loop-gated watchdog."""

    def __init__(self, env: Mapping[str, str] | None = None) -> None:
        env = os.environ if env is None else env
        self.address: str | None = env.get("NOTIFY_SOCKET") or None
        self.watchdog_s: float | None = None
        usec = env.get("WATCHDOG_USEC")
        pid = env.get("WATCHDOG_PID")
        if usec:
            try:
                interval = int(usec) / 1e6
            except ValueError:
                log.warning("ignoring WATCHDOG_USEC=%r: not an integer", usec)
            else:
                # WATCHDOG_PID names the process the watchdog is meant for; a child
                # that inherited the environment must not feed its parent's watchdog.
                if interval > 0 and (not pid or pid == str(os.getpid())):
                    self.watchdog_s = interval
        self._sock: socket.socket | None = None
        self._lock = threading.Lock()
        self.is_ready = False
        self.last_ping_s: float | None = None
        self.pings = 0
        self.withheld = 0
        self.last_unhealthy: str | None = None
        self.sent = 0
        self.errors = 0

    @property
    def enabled(self) -> bool:
        """True when started by systemd with a notify socket."""
        return self.address is not None

    def notify(self, **fields: Any) -> bool:
        """Send ``KEY=VALUE`` lines (``ready=1`` -> ``READY=1``); True if sent."""
        if self.address is None:
            return False
        payload = "\n".join(f"{k.upper()}={v}" for k, v in fields.items()).encode()
        addr = self.address
        if addr.startswith("@"):
            addr = "\0" + addr[1:]
        with self._lock:
            try:
                if self._sock is None:
                    self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                    self._sock.setblocking(False)
                self._sock.sendto(payload, addr)
            except OSError as exc:
                self.errors += 1
                if self.errors == 1:
                    log.warning("sd_notify to %s failed: %s", self.address, exc)
                return False
        self.sent += 1
        return True

    def ready(self, status: str) -> bool:
        """The service is up (``Type=notify`` start-up is complete); the watchdog is fed
        from now on."""
        self.is_ready = True
        return self.notify(ready=1, status=status)

    def status(self, text: str) -> bool:
        """One line for ``systemctl status``."""
        return self.notify(status=text.replace("\n", " "))

    def stopping(self, status: str = "stopping") -> bool:
        return self.notify(stopping=1, status=status)

    def loop_tick(self, now_s: float, healthy: bool, why: str) -> None:
        """Called by the loop every cycle: feed the watchdog if healthy and due."""
        if self.watchdog_s is None or not self.is_ready:
            return
        if not healthy:
            self.withheld += 1
            if why != self.last_unhealthy:
                log.warning("systemd watchdog not fed: %s", why)
            self.last_unhealthy = why
            return
        self.last_unhealthy = None
        if self.last_ping_s is None or now_s - self.last_ping_s >= self.watchdog_s / 2:
            if self.notify(watchdog=1):
                self.pings += 1
            self.last_ping_s = now_s

    def as_dict(self) -> dict[str, Any]:
        """For ``status``."""
        age = None if self.last_ping_s is None else time.monotonic() - self.last_ping_s
        return {"notify_socket": self.address, "watchdog_s": self.watchdog_s,
                "watchdog_pings": self.pings, "last_ping_age_s": age,
                "not_fed_because": self.last_unhealthy, "errors": self.errors}

    def close(self) -> None:
        with self._lock:
            if self._sock is not None:
                self._sock.close()
                self._sock = None
