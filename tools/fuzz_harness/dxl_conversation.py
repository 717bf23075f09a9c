"""The host's sans-I/O Dynamixel conversation (``protocols/dynamixel/conversation.py``).

A case is one request and the bytes a bus returns for it: the servos' correct
replies (the echo first on a half-duplex line), optionally with garbage before
them, a stale reply from a servo not asked, and mutations. The oracle checks
that the conversation never raises, that every reply in the outcome was on the
wire (its status packet is in the received bytes) from a servo that was asked,
with the size asked for (or an error status without data), and that with the
replies intact and only header-free garbage before them nothing awaited is lost.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from typing import Any

from fuzz_harness.common import Report, chunking, exception_text, mutate
from fuzz_harness.common import split as split_chunks
from protocols.dynamixel import packet1 as p1
from protocols.dynamixel import packet2 as p2
from protocols.dynamixel.conversation import Conversation, Outcome
from protocols.dynamixel.requests import Request


@dataclass(frozen=True)
class ConversationCase:
    """One transaction: the request, the bytes received for it, how they were fed."""

    protocol: int
    echo: bool
    request: str  # ping | ping_all | read | write | sync_read | fast_sync_read | bulk_read ...
    ids: tuple[int, ...]
    length: int
    stream: bytes
    chunks: tuple[int, ...]
    #: the replies were left intact and only bytes without a header came before them
    clean: bool
    #: the servos' replies as (id, error, data), in answer order
    replies: tuple[tuple[int, int, bytes], ...]
    garbage: int = 0  # bytes of header-free garbage before the replies (clean cases)


def show_case(case: ConversationCase) -> dict[str, Any]:
    """The case as JSON."""
    return {"protocol": case.protocol, "echo": case.echo, "request": case.request,
            "ids": list(case.ids), "length": case.length, "stream_hex": case.stream.hex(),
            "chunks": list(case.chunks)[:40], "clean": case.clean}


def build_request(conv: Conversation, kind: str, ids: tuple[int, ...], length: int) -> Request:
    """The request named ``kind`` for ``ids`` (address 132, ``length`` bytes)."""
    r = conv.requests
    if kind == "ping":
        return r.ping(ids[0])
    if kind == "ping_all":
        return r.ping(p2.BROADCAST_ID)
    if kind == "read":
        return r.read(ids[0], 132, length)
    if kind == "write":
        return r.write(ids[0], 116, bytes(length))
    if kind in ("sync_read", "fast_sync_read"):
        return r.sync_read(132, length, list(ids), kind.startswith("fast"))
    return r.bulk_read([(i, 132, length) for i in ids], kind.startswith("fast"))


def _wire(protocol: int, replies: tuple[tuple[int, int, bytes], ...], fast: bool) -> bytes:
    if fast:
        return p2.FastStatusPacket(tuple(p2.FastStatusEntry(i, e, d)
                                         for i, e, d in replies)).encode()
    make = p2.StatusPacket if protocol == 2 else p1.StatusPacket1
    return b"".join(make(i, e, d).encode() for i, e, d in replies)


def _garbage_without_header(rng: random.Random, n: int) -> bytes:
    return bytes(b for b in rng.randbytes(n) if b != 0xFF)


def generate_conversation(rng: random.Random) -> ConversationCase:
    """A random request, its correct replies, and (sometimes) damage around them."""
    protocol = 2 if rng.random() < 0.7 else 1
    kinds = (["ping", "ping_all", "read", "write", "sync_read", "fast_sync_read", "bulk_read",
              "fast_bulk_read"] if protocol == 2 else ["ping", "read", "write", "bulk_read"])
    kind = rng.choice(kinds)
    n = rng.randint(2, 6) if kind.endswith(("sync_read", "bulk_read")) or kind == "ping_all" \
        else 1
    ids = tuple(rng.sample(range(1, 30), n))
    length = rng.choice((1, 2, 4, 10))
    echo = rng.random() < 0.2
    conv = Conversation(protocol, echo=echo)
    request = build_request(conv, kind, ids, length)
    fast = request.fast
    # a broadcast PING (expect None): every servo answers with its model
    expect = [(i, 3) for i in ids] if request.expect is None else list(request.expect)
    replies = []
    for servo, size in expect:
        error = 0
        data = rng.randbytes(size)
        if rng.random() < 0.1:  # an error status: no data (except inside a fast reply)
            error = rng.randint(1, 0x7F) if protocol == 1 else rng.randint(1, 7)
            data = data if fast else b""
        replies.append((servo, error, data))
    body = _wire(protocol, tuple(replies), fast)
    head = request.data if echo else b""
    damage = rng.random()
    garbage = 0
    if damage < 0.4:
        garbage_bytes = _garbage_without_header(rng, rng.randint(0, 12)) if damage < 0.2 else b""
        garbage = len(garbage_bytes)
        stream, clean = head + garbage_bytes + body, True
        if echo and garbage:  # garbage after the echo would be an echo mismatch: put it first
            stream, clean = head + body, True
            garbage = 0
    elif damage < 0.55 and not fast:  # a stale reply first (a servo not asked)
        stale = (30 + rng.randint(0, 10), 0, rng.randbytes(length))
        stream, clean = head + _wire(protocol, (stale,), False) + body, True
    else:
        stream, clean = mutate(rng, head + body, rng.randint(1, 4)), False
    return ConversationCase(protocol, echo, kind, ids, length, stream,
                            tuple(chunking(rng, len(stream))), clean, tuple(replies), garbage)


def check_conversation(case: ConversationCase) -> Report:
    """Run the transaction on a fresh conversation; see the module docstring."""
    report = Report()
    try:
        conv = Conversation(case.protocol, echo=case.echo)
        request = build_request(conv, case.request,
                                case.ids, case.length)
        conv.start(request)
        for chunk in split_chunks(case.stream, case.chunks):
            conv.receive_data(chunk)
            if not conv.complete and (conv.bytes_expected() < 1 or conv.bytes_needed() < 1):
                report.problems.append("waits for nothing although not complete")
        outcome = conv.finish()
        conv.reset()
    except Exception as exc:  # the conversation declares no error for bad bytes
        report.exception = exception_text(exc)
        return report
    _check_outcome(case, request, outcome, report)
    return report


def _check_outcome(case: ConversationCase, request: Request, outcome: Outcome,
                   report: Report) -> None:
    asked = dict(request.expect or ())
    for servo, reply in outcome.replies.items():
        if reply.id != servo:
            report.problems.append(f"reply of servo {reply.id} filed under {servo}")
        if request.expect is not None:
            if servo not in asked:
                report.problems.append(f"reply of servo {servo}, which was not asked")
            elif len(reply.data) != asked[servo] and (reply.data or not reply.error):
                report.problems.append(f"servo {servo}: {len(reply.data)} data bytes taken, "
                                       f"{asked[servo]} asked")
        if not _on_wire(case, reply.id, reply.error, reply.data, request.fast):
            report.bad_checksum.append(f"reply of servo {servo} was not on the wire")
    if outcome.missing != [i for i in request.ids if i not in outcome.replies]:
        report.problems.append(f"missing {outcome.missing} disagrees with the replies")
    if not 0 <= outcome.lost_bytes <= len(case.stream):
        report.problems.append(f"lost_bytes {outcome.lost_bytes} of {len(case.stream)}")
    if not case.clean:
        return
    expected = {i: (e, d) for i, e, d in case.replies}
    report.valid_packets += len(expected)
    if case.protocol == 1 and not case.echo and _wire(1, case.replies, False) == request.data:
        # Protocol 1.0's ambiguity: the status of a parameterless instruction (PING, ACTION,
        # FACTORY_RESET) whose ERR byte equals the instruction code is byte for byte the
        # request's echo (PING 1 and "servo 1: input voltage error" are FF FF 01 02 01 FB).
        # The conversation takes it for an undeclared echo; the format allows no better.
        report.collisions += 1
        return
    got = {i: (r.error, r.data) for i, r in outcome.replies.items()}
    for servo, value in expected.items():
        if got.get(servo) != value:
            report.lost.append(f"servo {servo}'s intact reply is not in the outcome")
    if request.expect is not None and not outcome.complete:
        report.problems.append("intact replies but the outcome is not complete")
    if outcome.lost_bytes != case.garbage and not outcome.stale:
        report.problems.append(f"lost_bytes {outcome.lost_bytes}, {case.garbage} bytes of "
                               "garbage were received")


def _on_wire(case: ConversationCase, servo: int, error: int, data: bytes, fast: bool) -> bool:
    if fast:
        return bytes((error, servo)) + data in case.stream
    make = p2.StatusPacket if case.protocol == 2 else p1.StatusPacket1
    return make(servo, error, data).encode() in case.stream
