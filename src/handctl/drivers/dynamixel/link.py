"""The I/O half of a Dynamixel bus: one port, one conversation, deadlines and retries.

The conversation (:mod:`protocols.dynamixel.conversation`) knows what a
request awaits and what each received byte means; this module owns what a
sans-I/O layer cannot: the port, the clock and the policy.

* **Deadlines from wire time**: request and reply bytes at the baud rate, one
  Return Delay Time per replying servo, plus ``host_latency_s`` (USB adapters
  buffer replies: an FTDI chip at its default 16 ms latency timer needs
  >= 0.02 s; at 1 ms, 0.002 s). No fixed 34 ms as in ROBOTIS's SDK.
* **The wait** (:func:`handctl.transports.transaction.transact`): the thread
  sleeps in the kernel until the whole expected reply is there; one wake-up
  per transaction, no busy waiting.
* **Retries** where a retry is safe (reads, and answered writes), after
  letting the line go quiet so a late reply is not taken for the next one.
* **Typed errors** from the outcome: timeout (silence, or bytes lost), corrupt
  reply, echo problems; each names the servo and carries the replies that did
  arrive (``.partial``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from handctl.errors import EchoError
from handctl.transports.serial_port import SerialPort
from handctl.transports.transaction import Ended, transact
from protocols.dynamixel.conversation import Conversation, Outcome, Reply
from protocols.dynamixel.requests import Request
from protocols.dynamixel.status import alert_mask
from protocols.dynamixel.stream import Discarded

from .errors import CorruptPacketError, DynamixelError, DynamixelTimeout, ReplyCutError

#: At least this long after the wire-time end of a reply the port keeps waiting for
#: all of it at once; a reply still short then (an error status carries no data, a
#: servo slower than modelled) is collected packet by packet until the deadline.
#: The wait grows with how late replies have been coming (twice the recent mean
#: lateness, never beyond ``host_latency_s``): a USB adapter's latency timer or a
#: loaded host then costs one wake-up per reply, not three.
REPLY_GRACE_S = 0.001
#: Weight of the newest transaction in the mean lateness.
LATENESS_WEIGHT = 0.1
#: Inside a packet, bytes follow one another a character time apart: once a reply's
#: wire-time end has passed, a packet under way that brings no byte for this many
#: character times plus the gap allowance has lost its rest (a byte dropped on the
#: line), and the wait ends then instead of at the reply window.
GAP_CHARS = 4
#: Default allowance on top of GAP_CHARS, s (never more than ``host_latency_s``): a USB
#: adapter delivers in bursts up to its latency timer apart (FTDI: 1 ms when set as
#: docs/dynamixel.md says; at its 16 ms default pass ``gap_allowance_s=0.02``), and the
#: simulator paces a long reply in bursts at most 1 ms apart from a thread of a shared,
#: loaded machine (3 ms was seen exceeded at a load of 5 on 2 cores).
GAP_ALLOWANCE_S = 0.005


@dataclass
class BusStats:
    """Counters for diagnostics and benchmarks."""

    transactions: int = 0
    timeouts: int = 0
    #: timeouts that ended early on the inter-byte bound (a reply cut mid-packet)
    cut_replies: int = 0
    corrupt: int = 0
    retries: int = 0
    #: replies that did not belong to the request they arrived after
    stale: int = 0
    discarded_bytes: int = 0
    last_discarded: list[Discarded] = field(default_factory=list)
    #: complete replies timed against their wire-time end, and how late they came in
    #: all (the servos' or the simulator's share of a cycle, with the OS's wake-up)
    replies_timed: int = 0
    late_s_total: float = 0.0


class Link:
    """Transactions on one Dynamixel bus (the bus's I/O; :class:`DynamixelBus` uses it)."""

    def __init__(self, port: SerialPort, conversation: Conversation, *,
                 host_latency_s: float, return_delay_s: float, retries: int,
                 gap_allowance_s: float | None = None) -> None:
        if host_latency_s < 0 or return_delay_s < 0 or retries < 0:
            raise ValueError("host_latency_s, return_delay_s and retries must be >= 0")
        if gap_allowance_s is not None and not gap_allowance_s >= 0:
            raise ValueError(f"gap_allowance_s must be >= 0, got {gap_allowance_s!r}")
        #: allowance of the inter-byte bound beyond GAP_CHARS character times, s (None:
        #: min(host_latency_s, GAP_ALLOWANCE_S)); see :attr:`gap_s`
        self.gap_allowance_s = gap_allowance_s
        self.port = port
        self.conversation = conversation
        self.host_latency_s = host_latency_s
        #: Return Delay Time assumed for timeouts (the servo default is 500 µs).
        self.return_delay_s = return_delay_s
        self.retries = retries
        self.stats = BusStats()
        #: servos whose last reply carried the hardware alert
        self.alerts: set[int] = set()
        self.device = f"Dynamixel bus {port.port_name}"
        # An unanswered write still occupies the wire after os.write returns: the
        # next request's reply comes that much later.
        self._line_free = 0.0
        self._expected_end = 0.0
        self._alert_mask = alert_mask(conversation.protocol)
        #: mean delay of complete replies after their wire-time end, s
        self.lateness_s = 0.0
        self._last_rx: float | None = None  # when read_whole last got bytes
        # After a reply cut mid-packet the line has already been seen quiet for the
        # inter-byte bound: the resync then waits only that long for stray bytes.
        self._quiet_s: float | None = None

    @property
    def gap_s(self) -> float:
        """The inter-byte bound, s: how long a packet under way may bring no byte, once
        its reply's wire-time end has passed, before it is taken as cut
        (:class:`ReplyCutError`): GAP_CHARS character times plus the allowance."""
        allowance = self.gap_allowance_s
        if allowance is None:
            allowance = min(self.host_latency_s, GAP_ALLOWANCE_S)
        return GAP_CHARS * self.port.byte_time_s + allowance

    # ------------------------------------------------------------ timing
    def timeout_s(self, request_len: int, reply_lengths: list[int] | tuple[int, ...]) -> float:
        """Time to wait for ``reply_lengths`` status packets after sending ``request_len`` bytes."""
        wire = (request_len + sum(reply_lengths)) * self.port.byte_time_s
        return wire + len(reply_lengths) * self.return_delay_s + self.host_latency_s

    def _times(self, request: Request, start: float) -> tuple[float, float, float]:
        """(due, deadline, timeout) of ``request`` written at ``start``; ``due`` is when the
        reply should have ended plus the grace (see :data:`REPLY_GRACE_S`)."""
        start = max(start, self._line_free)
        bt = self.port.byte_time_s
        wire = (len(request.data) + request.reply_bytes) * bt
        end = start + wire + request.turnarounds * self.return_delay_s
        n_replies = len(request.expect or ())
        waited = wire + n_replies * self.return_delay_s + self.host_latency_s
        grace = min(self.host_latency_s, max(REPLY_GRACE_S, 2.0 * self.lateness_s))
        self._expected_end = end
        return end + grace, start + waited, waited

    def note_arrival(self) -> None:
        """A reply came complete just now: update the mean lateness (see :meth:`_times`)."""
        late = max(time.monotonic() - self._expected_end, 0.0)
        self.lateness_s += LATENESS_WEIGHT * (late - self.lateness_s)
        stats = self.stats
        stats.replies_timed += 1
        stats.late_s_total += late

    # ------------------------------------------------------------ transactions
    def exchange(self, request: Request, *, safe_to_retry: bool = True) -> list[Reply]:
        """Send ``request``; return its replies in answer order or raise a typed error."""
        attempts = 1 + (self.retries if safe_to_retry and request.expect else 0)
        for attempt in range(attempts):
            try:
                return self._once(request)
            except (DynamixelTimeout, CorruptPacketError):
                if attempt + 1 == attempts:
                    raise
                self.stats.retries += 1
        raise AssertionError("unreachable")

    def collect(self, request: Request, wait_s: float) -> Outcome:
        """Send an open request (a broadcast PING) and collect answers for ``wait_s``."""
        self.resync_if_needed()
        conv = self.conversation
        data = conv.start(request)
        self.stats.transactions += 1
        transact(self.port, data, conv, deadline=time.monotonic() + wait_s)
        outcome = conv.finish()
        self._account(outcome)
        return outcome

    def send_unanswered(self, data: bytes | bytearray, what: str) -> None:
        """Write a packet nobody answers (SYNC_WRITE, broadcast); with echo, check the echo."""
        if self.conversation.echo:
            self.exchange(Request(bytes(data), what), safe_to_retry=False)
            return
        if self.conversation.needs_resync:
            self.resync_if_needed()
        self.stats.transactions += 1
        start = max(time.monotonic(), self._line_free)
        self.port.write(data)
        self._line_free = start + len(data) * self.port.byte_time_s

    def read_whole(self, request: Request, data: bytes, reply_length: int
                   ) -> tuple[int, float, float, float]:
        """Write ``data`` (the bytes of ``request``) and wait for ``reply_length`` bytes at once.

        For a caller that decodes the expected reply itself (:mod:`.fast`): returns
        (bytes read into ``port.rx_view``, due, deadline, timeout). If fewer or
        other bytes came, :meth:`finish_general` explains them.
        """
        self.resync_if_needed()
        self.stats.transactions += 1
        port = self.port
        due, deadline, waited = self._times(request, time.monotonic())
        port.write(data)
        view = port.rx_view
        got = 0
        last_rx: float | None = None
        gap = self.gap_s
        while got < reply_length:
            now = time.monotonic()
            if now < due:
                until = due
            elif not request.fast and got:
                # A chain short at its due time: an error status carries no data, so
                # it may be complete already; the conversation can tell.
                break
            elif got:
                # A fast reply has one length whatever its entries say (an error entry
                # carries zeros): late is only late, so wait on for all of it -- while it
                # is under way, only as long as its bytes keep coming.
                until = min(deadline, (last_rx or now) + gap)
            else:
                # Nothing yet (a late reply, or silence): wait for all of it, looking
                # again every gap_s whether it has begun (and stopped mid-packet).
                until = min(deadline, now + gap)
            n = port.read_into(view[got:], reply_length - got, until)
            if n:
                got += n
                last_rx = time.monotonic()
            elif until >= deadline or (got and now >= due):
                break  # the window is over, or the reply stopped mid-packet
        self._last_rx = last_rx
        if got == reply_length:
            self.note_arrival()
        return got, due, deadline, waited

    def finish_general(self, request: Request, got: int, due: float, deadline: float,
                       waited: float) -> list[Reply]:
        """Hand what :meth:`read_whole` read to the conversation and finish the general way."""
        conv = self.conversation
        conv.start(request)  # already written
        if got:
            conv.receive_data(self.port.rx_view[:got])
        ended = transact(self.port, None, conv, deadline=deadline, due=due, gap_s=self.gap_s,
                         last_rx=self._last_rx if got else None)
        outcome = conv.finish()
        self._account(outcome)
        if not outcome.complete:
            raise self._failure(outcome, waited, ended, deadline - waited)
        self.note_alerts(outcome.ordered())
        return outcome.ordered()

    def note_alerts(self, replies: list[Reply]) -> None:
        """Track which servos' last reply carried the hardware alert."""
        alerts = self.alerts
        mask = self._alert_mask
        for reply in replies:
            if reply.error & mask:
                alerts.add(reply.id)
            elif alerts:
                alerts.discard(reply.id)

    def resync_if_needed(self) -> None:
        """After a failed transaction: drop what is buffered and wait for a quiet line.

        Late or partial replies may still be in flight; status packets carry no
        sequence number, so a late reply of the right size would pass for the
        answer to the next request.
        """
        conv = self.conversation
        if not conv.needs_resync:
            return
        port = self.port
        port.reset_input()
        quiet_s = self._quiet_s or max(0.002, self.host_latency_s / 2)
        self._quiet_s = None
        while port.read_some(time.monotonic() + quiet_s):
            pass
        conv.reset()

    def _once(self, request: Request) -> list[Reply]:
        conv = self.conversation
        if not request.expect and not conv.echo:
            # No reply and no echo: nothing for the conversation to match.
            self.send_unanswered(request.data, request.what)
            return []
        if conv.needs_resync:
            self.resync_if_needed()
        self.stats.transactions += 1
        data = conv.start(request)
        due, deadline, waited = self._times(request, time.monotonic())
        ended = transact(self.port, data, conv, deadline=deadline, due=due, gap_s=self.gap_s)
        if ended:
            self.note_arrival()
        outcome = conv.finish()
        self._account(outcome)
        if not outcome.complete:
            raise self._failure(outcome, waited, ended, deadline - waited)
        replies = outcome.ordered()
        self.note_alerts(replies)
        return replies

    def _account(self, outcome: Outcome) -> None:
        stats = self.stats
        stats.stale += outcome.stale
        if outcome.discarded:
            stats.discarded_bytes += sum(len(d.data) for d in outcome.discarded)
            stats.last_discarded = outcome.discarded

    def _failure(self, outcome: Outcome, waited: float, ended: Ended = Ended.DEADLINE,
                 start: float = 0.0) -> Exception:
        """The error a failed transaction raises (its replies in ``.partial``); ``ended``
        says how the wait ended, ``start`` when the request went out (monotonic s)."""
        # the resync before the next request: shorter after a cut (see __init__)
        self._quiet_s = self.gap_s if ended is Ended.STALLED else None
        request = outcome.request
        what = request.what
        if outcome.echo_mismatch is not None:
            sent, heard = outcome.echo_mismatch.sent, outcome.echo_mismatch.heard
            return EchoError(f"{self.port.port_name}: half-duplex echo mismatch: sent "
                             f"{sent.hex(' ')}, heard {heard.hex(' ') or 'nothing'} (a "
                             "collision, or echo set but the adapter does not echo)")
        if outcome.echo_heard:
            return DynamixelError(None, f"heard our own {what} request back: this adapter "
                                        "echoes (half-duplex); open the bus with echo=True",
                                  device=self.device)
        missing = outcome.missing[0]
        err: DynamixelError
        if outcome.corrupt is not None:
            self.stats.corrupt += 1
            corrupt = outcome.corrupt
            err = CorruptPacketError(missing, f"corrupt reply to {what}: {corrupt.reason} "
                                              f"({corrupt.data[:24].hex(' ')})",
                                     device=self.device)
        elif ended is Ended.STALLED:
            self.stats.timeouts += 1
            self.stats.cut_replies += 1
            err = ReplyCutError(missing, what, time.monotonic() - start, self.port.port_name,
                                outcome.lost_bytes, self.gap_s, waited, device=self.device)
        else:
            self.stats.timeouts += 1
            err = DynamixelTimeout(missing, what, waited, self.port.port_name,
                                   outcome.lost_bytes, device=self.device)
        after = outcome.missing[1:]
        if after and isinstance(err, DynamixelTimeout):
            err.args = (f"{err.args[0]}; servos {after} after it did not answer either "
                        "(sync/bulk replies stop at the first silent servo)",)
        err.partial = dict(outcome.replies)
        return err
