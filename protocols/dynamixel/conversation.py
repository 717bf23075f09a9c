"""The host's side of a Dynamixel bus as a sans-I/O conversation.

Modelled on h11's ``Connection``: no port, no clock. The driver asks for the
bytes of a :class:`~.requests.Request` (:meth:`Conversation.start`), writes
them, and hands whatever it reads to :meth:`Conversation.receive_data`, which
returns events; :attr:`Conversation.complete` says when nothing more is
awaited, and :meth:`Conversation.finish` (on completion or at the deadline)
gives the :class:`Outcome`: the replies that belong to the request, the
servos that did not answer, and why.

What lives here, so that every driver (and test) gets it the same way:

* **Expected replies**: a status counts only if it comes from a servo the
  request asked, with the parameter count asked for (an error status carries
  none), once. Anything else is a :class:`Stale` reply (a late answer to an
  earlier request: status packets carry no sequence number).
* **Partial chains**: sync/bulk replies stop at the first silent servo; the
  outcome lists the servos that answered and, in order, those that did not.
  A fast reply cut at a silent servo yields its intact entries (running CRCs).
* **Echo**: on a half-duplex line whose adapter hears its own transmitter
  (``echo=True``) the request comes back first; it is checked and stripped
  here (:class:`EchoMismatch` if it differs: a collision). Without
  ``echo=True`` an echo that arrives anyway is recognised (Protocol 1.0's
  echo looks like a valid status packet) and reported, never taken for a reply.
* **Lost bytes**: bytes that arrived and formed no awaited reply (a packet
  cut by a dropped byte, garbage) are counted, so a timeout can say "bytes
  were lost" rather than "nobody answered".
* **Resynchronisation**: after a failed transaction late bytes may still be
  in flight; :attr:`needs_resync` tells the driver to let the line go quiet
  and :meth:`reset` the parser before the next request.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .packet1 import StatusPacket1
from .packet2 import FastStatusPacket, InstructionPacket, StatusPacket
from .parser1 import Protocol1Parser
from .parser2 import Protocol2Parser
from .requests import Request, RequestBuilder, requests_for
from .stream import Discarded, DiscardReason, Echo
from .wire import status_packet_length


@dataclass(frozen=True, slots=True)
class Reply:
    """One servo's status: its ID, raw ERR byte and parameter bytes."""

    id: int
    error: int
    data: bytes


@dataclass(frozen=True, slots=True)
class Stale:
    """A valid status that does not answer the request in flight (late, unasked, repeated)."""

    reply: Reply
    why: str


@dataclass(frozen=True, slots=True)
class EchoMismatch:
    """The half-duplex echo differed from what was sent (a collision on the line)."""

    sent: bytes
    heard: bytes


Event = Reply | Stale | Echo | EchoMismatch | Discarded


@dataclass
class Outcome:
    """How a transaction ended (see :meth:`Conversation.finish`)."""

    request: Request
    #: awaited replies received, by servo ID in answer order (every reply for open requests)
    replies: dict[int, Reply]
    #: awaited servos that did not answer, in answer order
    missing: list[int]
    stale: int = 0
    discarded: list[Discarded] = field(default_factory=list)
    #: bytes that arrived and formed no reply (a packet cut short, garbage)
    lost_bytes: int = 0
    #: the first complete packet that failed its CRC/checksum, if any
    corrupt: Discarded | None = None
    #: our own request came back though ``echo`` was not declared
    echo_heard: bool = False
    echo_mismatch: EchoMismatch | None = None

    @property
    def complete(self) -> bool:
        """Every awaited reply arrived and the echo (if any) was right."""
        return not self.missing and not self.echo_heard and self.echo_mismatch is None

    def ordered(self) -> list[Reply]:
        """The replies in answer order."""
        return list(self.replies.values())


_MIN_STATUS = {2: status_packet_length(0, 2), 1: status_packet_length(0, 1)}


class Conversation:
    """One Dynamixel bus seen from the host: requests out, replies matched. Pure."""

    def __init__(self, protocol: int = 2, *, echo: bool = False, max_length: int = 1024,
                 status_return_level: int = 2) -> None:
        self.requests: RequestBuilder = requests_for(protocol, status_return_level)
        self.protocol = protocol
        #: the adapter echoes what we send (half-duplex without a tristate buffer)
        self.echo = echo
        # Replies are short; a low LEN bound resynchronises faster after a corrupt LEN.
        self._parser: Protocol2Parser | Protocol1Parser = (
            Protocol2Parser(max_length) if protocol == 2 else Protocol1Parser("status"))
        self._request: Request | None = None
        self._awaited: dict[int, int] = {}
        self._waiting = 0  # awaited replies not in yet
        self._status_size = 0
        self._got: dict[int, Reply] = {}
        self._echo_left = b""
        self._echo_heard_bytes = bytearray()
        self._echo_heard = False
        self._mismatch: EchoMismatch | None = None
        self._partial_taken = 0
        self._received = 0
        self._expected_total = 0
        self._stale = 0
        self._discarded: list[Discarded] = []
        #: a transaction failed: let the line go quiet and :meth:`reset` before the next
        self.needs_resync = False

    # ------------------------------------------------------------ a transaction
    def start(self, request: Request) -> bytes:
        """Begin ``request`` (ending any unfinished one); returns the bytes to write."""
        self._request = request
        self._awaited = awaited = dict(request.expect or ())
        self._waiting = len(awaited)
        # one status's bytes when a chain's statuses are all alike (0: a fast reply or
        # not alike); bytes_expected waits for them half by half
        size = request.reply_bytes // len(awaited) if awaited and not request.fast else 0
        self._status_size = size if size * len(awaited) == request.reply_bytes else 0
        self._got = {}
        self._received = 0
        self._stale = 0
        self._discarded = []
        self._echo_heard = False
        self._mismatch = None
        self._partial_taken = 0
        self._echo_heard_bytes.clear()
        data = request.data
        self._echo_left = data if self.echo else b""
        self._expected_total = (len(data) if self.echo else 0) + request.reply_bytes
        parser = self._parser
        if isinstance(parser, Protocol2Parser):
            if request.fast and request.expect:
                parser.expect_fast([n for _, n in request.expect])
        elif not self.echo:
            # An echo nobody declared parses as a valid 1.0 status: arm its detection.
            parser.expect_echo(data)
        return data

    @property
    def complete(self) -> bool:
        """Nothing more to wait for: every reply is in, or the echo already failed.

        Never true for an open request (a broadcast PING): it runs to its deadline.
        """
        request = self._request
        if request is None or self._echo_heard or self._mismatch is not None:
            return True
        if request.expect is None:
            return False
        return not self._waiting and not self._echo_left

    def bytes_expected(self) -> int:
        """What to wait for before looking next, if every awaited servo answers with its
        data (>= 1 unless complete).

        For one reply, all of it. For a chain of status packets (SYNC/BULK READ),
        the first half of what is left, to a packet boundary: the host parses those
        packets while the rest is still on the wire, so only the last one's parsing
        follows the end of the chain, in about log2(N) wake-ups. (Measured on the
        N = 3, 6, 12 chains of tools/bench_dynamixel.py: waiting for the whole chain
        at once saved CPU but lost up to ~10 % of the rate to parsing after the
        last byte; docs/dynamixel.md.)
        """
        if self.complete:
            return 0
        left = self._expected_total - self._received
        waiting = self._waiting
        size = self._status_size
        if waiting > 1 and size and not self._echo_left:
            half = ((waiting + 1) // 2) * size - self._parser.pending
            if 0 < half < left:
                return half
        return max(1, left)

    @property
    def mid_packet(self) -> bool:
        """True while the parser holds the start of a packet whose rest has not come: a
        reply under way (or cut short), as opposed to silence between packets."""
        return self._parser.pending > 0

    def bytes_needed(self) -> int:
        """A lower bound of the bytes before :attr:`complete` can be true (error statuses
        are shorter than data replies): what to wait for once the optimistic wait is over."""
        if self.complete:
            return 0
        request = self._request
        assert request is not None
        if request.expect is None:
            return 1
        need = len(self._echo_left)
        parser = self._parser
        pending = parser.pending
        if request.fast:
            return need + max(1, request.reply_bytes - pending)
        left = self._waiting
        current = parser.pending_length  # the packet under way, once its LEN is in
        if current is None:
            return need + max(1, left * _MIN_STATUS[self.protocol] - pending)
        return need + max(1, current - pending) + max(0, left - 1) * _MIN_STATUS[self.protocol]

    def receive_data(self, data: bytes | bytearray | memoryview) -> list[Event]:
        """Bytes read from the port → events, in stream order."""
        self._received += len(data)
        events: list[Event] = []
        if self._echo_left:
            data = self._strip_echo(data, events)
            if not data:
                return events
        for event in self._parser.feed(data):
            if isinstance(event, StatusPacket | StatusPacket1):
                self._match(Reply(event.id, event.error, event.params), events)
            elif isinstance(event, FastStatusPacket):
                for entry in event.entries:
                    self._match(Reply(entry.id, entry.error, entry.data), events)
            elif isinstance(event, InstructionPacket | Echo):
                # Our own request read back on a line nobody said echoes.
                self._echo_heard = True
                events.append(event if isinstance(event, Echo) else Echo(event.encode()))
            elif isinstance(event, Discarded):
                self._discarded.append(event)
                events.append(event)
        return events

    def finish(self) -> Outcome:
        """End the transaction (complete, or given up at the deadline) and say how it went."""
        request = self._request
        if request is None:
            raise RuntimeError("finish() without a request in flight")
        self._request = None
        got = self._got
        discarded = self._discarded
        pending = self._parser.pending
        if (request.expect and not self._waiting and not discarded
                and not pending and not self._echo_left and not self._echo_heard
                and self._mismatch is None and tuple(got) == request.ids):
            # The common case: every reply in, in answer order, and nothing else.
            return Outcome(request, got, [], self._stale)
        if request.fast and len(got) < len(self._awaited):
            self._take_partial_fast()
        missing = [i for i in request.ids if i not in got]
        lost = pending - self._partial_taken + sum(len(d.data) for d in discarded)
        corrupt = next((d for d in discarded
                        if d.reason in (DiscardReason.CRC, DiscardReason.CHECKSUM)), None)
        order = request.ids if request.expect is not None else tuple(got)
        outcome = Outcome(request, {i: got[i] for i in order if i in got}, missing,
                          self._stale, discarded, lost, corrupt, self._echo_heard,
                          self._mismatch)
        if not outcome.complete or self._echo_left or pending:
            self.needs_resync = True
        return outcome

    def reset(self) -> list[Discarded]:
        """Drop buffered bytes (after a failure, once the line is quiet)."""
        self.needs_resync = False
        self._echo_left = b""
        return self._parser.reset()

    @property
    def pending(self) -> int:
        """Bytes held back by the parser (a packet not complete yet)."""
        return self._parser.pending

    # ------------------------------------------------------------ internals
    def _strip_echo(self, data: bytes | bytearray | memoryview, events: list[Event]
                    ) -> bytes | bytearray | memoryview:
        left = self._echo_left
        n = min(len(left), len(data))
        heard = bytes(data[:n])
        if heard != left[:n]:
            assert self._request is not None
            self._mismatch = EchoMismatch(self._request.data,
                                          bytes(self._echo_heard_bytes) + heard)
            self._echo_left = b""
            events.append(self._mismatch)
            return data[n:]
        self._echo_heard_bytes += heard
        self._echo_left = left[n:]
        if not self._echo_left:
            events.append(Echo(bytes(self._echo_heard_bytes)))
        return data[n:]

    def _match(self, reply: Reply, events: list[Event]) -> None:
        request = self._request
        if request is not None and request.expect is None:
            if reply.id not in self._got:  # open request: the first answer of each servo
                self._got[reply.id] = reply
                events.append(reply)
                return
            why = "second answer"
        else:
            size = self._awaited.get(reply.id)
            if size is None:
                why = "servo not asked"
            elif reply.id in self._got:
                why = "second answer"
            elif len(reply.data) == size or (not reply.data and reply.error):
                # Error statuses carry no data.
                self._got[reply.id] = reply
                self._waiting -= 1
                events.append(reply)
                return
            else:
                why = f"{len(reply.data)} data bytes, {size} asked (a late answer)"
        self._stale += 1
        events.append(Stale(reply, why))

    def _take_partial_fast(self) -> None:
        parser = self._parser
        if not isinstance(parser, Protocol2Parser):
            return
        entries = parser.partial_fast()
        # The intact entries (and the header before them) are not lost bytes.
        self._partial_taken = 8 + sum(len(e.data) + 4 for e in entries) if entries else 0
        for entry in entries:
            if self._awaited.get(entry.id) == len(entry.data) and entry.id not in self._got:
                self._got[entry.id] = Reply(entry.id, entry.error, entry.data)
                self._waiting -= 1
