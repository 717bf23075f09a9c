"""Start the firmware simulator as a child process, as one starts hardware.

handctl never imports ``firmware_sim`` (DESIGN.md): where it needs a
simulator (``handctl demo``, ``handctl calibrate oil --sim``) it runs
``python -m firmware_sim ...`` and connects to the endpoints announced on the
child's first stdout line, ``READY {json}``, exactly as a user would connect to
real ports.
"""

from __future__ import annotations

import signal
from collections import deque
from collections.abc import Sequence
from typing import Any

from handctl.children import ChildFailed, ReadyChild, module_argv
from handctl.errors import SimulatorError


class SimulatorProcess:
    """``python -m firmware_sim ARGS`` running in the background.

    Use as a context manager; :attr:`endpoints` holds the decoded READY object
    (e.g. ``{"dynamixel": "/dev/pts/5"}``). The child is a
    :class:`~handctl.children.ReadyChild` (own session, dies with its parent,
    stderr drained into a bounded tail); a child that does not come up is a
    :class:`~handctl.errors.SimulatorError` naming the command and its last stderr.
    """

    def __init__(self, args: Sequence[str], *, ready_timeout_s: float = 30.0) -> None:
        self.args = list(args)
        self.ready_timeout_s = ready_timeout_s
        self.endpoints: dict[str, Any] = {}
        self.child = ReadyChild("simulator", module_argv("firmware_sim", *self.args),
                                tail_lines=200)

    def start(self) -> dict[str, Any]:
        """Launch the child and wait for its READY line; returns the endpoints."""
        try:
            self.endpoints = self.child.start(self.ready_timeout_s)
        except ChildFailed as exc:
            shown = " ".join(["firmware_sim", *self.args])
            tail = exc.stderr_tail.strip()
            raise SimulatorError(f"simulator `{shown}` failed to start: {exc.why}"
                                 + (f"\n{tail}" if tail else "")) from None
        return self.endpoints

    @property
    def stderr_tail(self) -> deque[str]:
        """The child's last stderr lines, newest last."""
        return self.child.tail

    @property
    def pid(self) -> int | None:
        """The child's process id (None before :meth:`start`)."""
        return self.child.pid

    @property
    def running(self) -> bool:
        """True while the child is alive."""
        return self.child.alive

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """Ask the child to stop (SIGINT), kill it if it does not; returns its exit code."""
        return self.child.stop(signal.SIGINT, timeout_s)

    def __enter__(self) -> SimulatorProcess:
        if self.child.proc is None:
            self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
