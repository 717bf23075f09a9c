"""A child process that announces itself with ``READY {json}`` on its first stdout line.

Both children of a hand session (``python -m firmware_sim hand`` and
``handctl daemon``) follow the same convention, so one class starts, watches
and stops them: :class:`ReadyChild`. What it guarantees:

* the child runs in its own session (``start_new_session``), so a Ctrl-C at the
  terminal reaches only the parent, which then stops its children in order
  (daemon first: it puts the hand in its safe state while the devices still
  answer; then the simulator) instead of both dying at once;
* on Linux the child also gets ``PR_SET_PDEATHSIG`` = SIGTERM: if the parent is
  killed outright (``kill -9``), the kernel stops the child, so no process is
  left behind whatever happens to the parent;
* its stderr is drained continuously into a bounded tail (a chatty child never
  blocks on a full pipe), and every failure is one line naming the child, with
  the last lines of its stderr after it (:class:`ChildFailed`).
"""

from __future__ import annotations

import collections
import ctypes
import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from handctl.errors import HandctlError


class ChildFailed(HandctlError):
    """A child process did not start, did not announce READY, or died.

    ``str()`` is one line; :attr:`stderr_tail` holds the child's last stderr lines
    (also appended to the message after `` | last stderr: ``).
    """

    def __init__(self, what: str, why: str, stderr_tail: str = "") -> None:
        self.what = what
        self.why = why
        self.stderr_tail = stderr_tail
        last = " | ".join(line.strip() for line in stderr_tail.splitlines()[-3:]
                          if line.strip())
        super().__init__(f"{what}: {why}" + (f" | last stderr: {last}" if last else ""))


def parse_ready(line: str) -> dict[str, Any]:
    """The JSON object of a ``READY {...}`` line; ValueError if the line is not one."""
    text = line.strip()
    if not text.startswith("READY "):
        raise ValueError(f"expected 'READY {{json}}', got {text[:120]!r}")
    value = json.loads(text[len("READY "):])
    if not isinstance(value, dict):
        raise ValueError(f"READY carries {type(value).__name__}, expected an object")
    return value


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class ReadyChild:
    """One child process started with ``argv`` that prints ``READY {json}`` when up.

    ``what`` names it in errors ("simulator", "daemon"). Use :meth:`start` (returns
    the READY object), :meth:`check` (raises :class:`ChildFailed` once it has died),
    :meth:`stop`.
    """

    def __init__(self, what: str, argv: Sequence[str], *, tail_lines: int = 2000,
                 env: dict[str, str] | None = None) -> None:
        self.what = what
        self.argv = list(argv)
        self.env = env
        self.ready: dict[str, Any] = {}
        self.proc: subprocess.Popen[str] | None = None
        #: the child's stderr lines, newest last (bounded)
        self.tail: collections.deque[str] = collections.deque(maxlen=tail_lines)
        self._drainer: threading.Thread | None = None

    def start(self, ready_timeout_s: float = 30.0) -> dict[str, Any]:
        """Launch the child and wait for its READY line (at most ``ready_timeout_s``)."""
        env = dict(os.environ, PYTHONUNBUFFERED="1", **(self.env or {}))
        try:
            self.proc = subprocess.Popen(
                self.argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                stderr=subprocess.PIPE, text=True, env=env, start_new_session=True,
                preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
        except OSError as exc:
            raise ChildFailed(self.what, f"cannot run {self.argv[0]}: {exc}") from None
        assert self.proc.stdout is not None and self.proc.stderr is not None
        self._drainer = threading.Thread(target=self._drain, args=(self.proc.stderr,),
                                         name=f"{self.what}-stderr", daemon=True)
        self._drainer.start()
        deadline = time.monotonic() + ready_timeout_s
        line = ""
        while time.monotonic() < deadline:
            readable, _, _ = select.select([self.proc.stdout], [], [], 0.1)
            if readable:
                line = self.proc.stdout.readline()
                break
            if self.proc.poll() is not None:
                break
        try:
            self.ready = parse_ready(line)
        except ValueError as exc:
            self.stop(timeout_s=3.0)
            if not line and self.proc.returncode not in (None, -signal.SIGTERM):
                why = f"exited with status {self.proc.returncode} before READY"
            elif not line:
                why = f"did not announce READY within {ready_timeout_s:g} s"
            else:
                why = f"bad READY line ({exc})"
            raise ChildFailed(self.what, why, self.stderr_text()) from None
        # anything the child prints after READY goes to the tail too: a full stdout
        # pipe would block it
        threading.Thread(target=self._drain, args=(self.proc.stdout,),
                         name=f"{self.what}-stdout", daemon=True).start()
        return self.ready

    def _drain(self, stream: IO[str]) -> None:
        try:
            for line in stream:
                self.tail.append(line.rstrip("\n"))
        except (OSError, ValueError):  # the pipe closed under us at stop()
            pass

    @property
    def pid(self) -> int | None:
        """The child's process id (None before start)."""
        return None if self.proc is None else self.proc.pid

    @property
    def alive(self) -> bool:
        """True while the child runs."""
        return self.proc is not None and self.proc.poll() is None

    def check(self) -> None:
        """Raise :class:`ChildFailed` (with its stderr tail) if the child has exited."""
        if self.proc is not None and self.proc.poll() is not None:
            if self._drainer is not None:
                self._drainer.join(timeout=1.0)
            raise ChildFailed(self.what, f"exited unexpectedly with status "
                                         f"{self.proc.returncode}", self.stderr_text())

    def stderr_text(self, lines: int | None = None) -> str:
        """The last ``lines`` (default: all kept) lines of the child's stderr."""
        kept = list(self.tail)
        return "\n".join(kept if lines is None else kept[-lines:])

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 10.0) -> int | None:
        """Send ``sig``, wait up to ``timeout_s``, then SIGKILL; returns the exit status.

        Safe to call more than once and on a child that already exited.
        """
        proc = self.proc
        if proc is None:
            return None
        if proc.poll() is None:
            try:
                proc.send_signal(sig)
                proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5.0)
            except ProcessLookupError:
                proc.wait(5.0)
        if self._drainer is not None:
            self._drainer.join(timeout=2.0)
        for stream in (proc.stdout, proc.stderr):
            if stream is not None and not stream.closed:
                stream.close()
        return proc.returncode


def module_argv(module: str, *args: str | Path) -> list[str]:
    """``[sys.executable, "-m", module, *args]``: a Python child in this interpreter."""
    return [sys.executable, "-m", module, *(str(a) for a in args)]
