"""The other Dynamixel decoders: the whole-hand group layout (``group_layout.py``), the
device-side parameter decoders (``protocol1.py``, ``protocol2.py``) and servo ID lists
(``ids.py``)."""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fuzz_harness.common import Report, exception_text, mutate
from fuzz_harness.dxl_stream import crc_holds
from protocols.dynamixel import packet2 as p2
from protocols.dynamixel import protocol1 as proto1
from protocols.dynamixel import protocol2 as proto2
from protocols.dynamixel.errors import ProtocolError
from protocols.dynamixel.group_layout import Field, SyncReadLayout
from protocols.dynamixel.ids import MAX_SERVO_ID, parse_ids
from protocols.dynamixel.parser2 import Protocol2Parser

ADDRESS = 132


# -- group layout -----------------------------------------------------------------------------
@dataclass(frozen=True)
class LayoutCase:
    """A whole-hand SYNC_READ / FAST_SYNC_READ reply as received (maybe damaged)."""

    ids: tuple[int, ...]
    sizes: tuple[int, ...]  # field sizes (bytes), back to back from ADDRESS
    signed: tuple[bool, ...]
    fast: bool
    echo: bool
    stream: bytes
    intact: bool  # the stream is exactly the correct reply (echo first if echo)

    @property
    def length(self) -> int:
        return sum(self.sizes)


def layout_for(case: LayoutCase) -> SyncReadLayout:
    """The layout the driver would build for the case's request."""
    fields, offset = [], 0
    for size, signed in zip(case.sizes, case.signed, strict=True):
        fields.append(Field(offset, size, signed))
        offset += size
    build = proto2.fast_sync_read if case.fast else proto2.sync_read
    prefix = len(build(ADDRESS, case.length, case.ids).encode()) if case.echo else 0
    return SyncReadLayout(case.ids, ADDRESS, case.length, fields, fast=case.fast, prefix=prefix)


def correct_reply(ids: tuple[int, ...], data: list[bytes], errors: list[int],
                  fast: bool) -> bytes:
    """The servos' reply to the group read, as on the wire."""
    if fast:
        return p2.FastStatusPacket(tuple(p2.FastStatusEntry(i, e, d) for i, e, d
                                         in zip(ids, errors, data, strict=True))).encode()
    return b"".join(p2.StatusPacket(i, e, d).encode()
                    for i, e, d in zip(ids, errors, data, strict=True))


def generate_layout(rng: random.Random) -> LayoutCase:
    """A random layout and its reply, intact or mutated."""
    n = rng.randint(1, 8)
    ids = tuple(rng.sample(range(0, 40), n))
    sizes = tuple(rng.choice((1, 2, 4)) for _ in range(rng.randint(1, 4)))
    signed = tuple(rng.random() < 0.5 for _ in sizes)
    fast = rng.random() < 0.5
    echo = rng.random() < 0.2
    length = sum(sizes)
    data = [rng.randbytes(length) for _ in ids]
    errors = [0 if rng.random() < 0.9 else rng.randrange(256) for _ in ids]
    build = proto2.fast_sync_read if fast else proto2.sync_read
    head = build(ADDRESS, length, ids).encode() if echo else b""
    stream = head + correct_reply(ids, data, errors, fast)
    intact = rng.random() < 0.4
    if not intact:
        stream = mutate(rng, stream, rng.randint(1, 3))
    return LayoutCase(ids, sizes, signed, fast, echo, stream, intact)


def check_layout(case: LayoutCase) -> Report:
    """check() may accept only what the general parser accepts, and decode it alike."""
    report = Report()
    try:
        layout = layout_for(case)
        buffer = bytearray(max(layout.reply_length, len(case.stream)))
        buffer[:len(case.stream)] = case.stream
        bound = layout.bind(buffer)
        accepted = bound.check(len(case.stream))
        raw = bound.raw() if accepted else None
        if accepted:
            n = len(case.ids)
            values = [np.zeros(n) for _ in case.sizes]
            errors = np.zeros(n, np.uint8)
            bound.decode([np.ones(n) for _ in case.sizes], None, values, errors)
    except Exception as exc:  # check/decode declare no error
        report.exception = exception_text(exc)
        return report
    stuffed = not case.fast and p2.STUFF_PATTERN in case.stream[layout.prefix:]
    if case.intact:
        report.valid_packets += 1
        if not accepted and not stuffed:
            report.lost.append("the correct, unstuffed reply was not accepted")
    if not accepted:
        return report
    assert raw is not None
    reply = case.stream[layout.prefix:]
    parser = Protocol2Parser()
    if case.fast:
        parser.expect_fast([case.length] * len(case.ids))
    events = parser.feed(reply)
    fast = [e for e in events if isinstance(e, p2.FastStatusPacket)]
    statuses = [e for e in events if isinstance(e, p2.StatusPacket)]
    if case.fast:
        good = len(events) == len(fast) == 1 and crc_holds(reply)
        entries = [(e.id, e.error, e.data) for e in fast[0].entries] if good else []
    else:
        good = len(events) == len(statuses) == len(case.ids)
        entries = [(e.id, e.error, e.params) for e in statuses] if good else []
    if not good or [e[0] for e in entries] != list(case.ids) or any(
            len(d) != case.length for _, _, d in entries):
        report.bad_checksum.append(f"check() accepted a reply the parser does not: "
                                   f"{[type(e).__name__ for e in events]}")
        return report
    for k, (_, err, data) in enumerate(entries):
        offset = 0
        for j, (size, signed) in enumerate(zip(case.sizes, case.signed, strict=True)):
            want = int.from_bytes(data[offset:offset + size], "little", signed=signed)
            if raw[j][k] != want or values[j][k] != want:
                report.problems.append(f"servo {case.ids[k]} field {j}: decoded {raw[j][k]}, "
                                       f"the bytes say {want}")
            offset += size
        if errors[k] != err:
            report.problems.append(f"servo {case.ids[k]}: error byte {errors[k]}, sent {err}")
    return report


# -- parameter decoders (device side) ------------------------------------------------------------
#: decoder name -> (decoder, re-encoder from the decoded value to parameter bytes, or None)
DECODERS: dict[str, tuple[Callable[[bytes], Any], Callable[[Any], bytes] | None]] = {
    "p2.read": (proto2.decode_read, lambda v: proto2.read(1, *v).params),
    "p2.write": (proto2.decode_write, lambda v: proto2.write(1, *v).params),
    "p2.sync_read": (proto2.decode_sync_read, lambda v: proto2.sync_read(*v).params),
    "p2.sync_write": (proto2.decode_sync_write, lambda v: proto2.sync_write(*v).params),
    "p2.bulk_read": (proto2.decode_bulk_read, lambda v: proto2.bulk_read(v).params),
    "p2.bulk_write": (proto2.decode_bulk_write, lambda v: proto2.bulk_write(v).params),
    "p2.factory_reset": (proto2.decode_factory_reset,
                         lambda v: proto2.factory_reset(1, v).params),
    "p2.clear": (proto2.decode_clear, None),
    "p2.backup": (proto2.decode_backup, lambda v: proto2.control_table_backup(1, v).params),
    "p2.ping_status": (proto2.decode_ping_status, None),
    "p1.read": (proto1.decode_read, lambda v: proto1.read(1, *v).params),
    "p1.write": (proto1.decode_write, lambda v: proto1.write(1, *v).params),
    "p1.sync_write": (proto1.decode_sync_write, lambda v: proto1.sync_write(*v).params),
    "p1.bulk_read": (proto1.decode_bulk_read, lambda v: proto1.bulk_read(v).params),
    "p1.ping_status": (proto1.decode_ping_status, None),
}

_VALID_PARAMS: dict[str, Callable[[random.Random], bytes]] = {
    "p2.sync_write": lambda r: proto2.sync_write(r.randrange(700), 2, {
        i: r.randbytes(2) for i in r.sample(range(1, 20), r.randint(1, 4))}).params,
    "p2.bulk_read": lambda r: proto2.bulk_read([(i, r.randrange(700), r.randint(1, 8))
                                                for i in r.sample(range(1, 20), 3)]).params,
    "p2.bulk_write": lambda r: proto2.bulk_write([(i, r.randrange(700), r.randbytes(2))
                                                  for i in r.sample(range(1, 20), 2)]).params,
    "p1.sync_write": lambda r: proto1.sync_write(r.randrange(50), 2, {
        i: r.randbytes(2) for i in r.sample(range(1, 20), r.randint(1, 4))}).params,
    "p1.bulk_read": lambda r: proto1.bulk_read([(i, r.randrange(50), r.randint(1, 8))
                                                for i in r.sample(range(1, 20), 3)]).params,
}


@dataclass(frozen=True)
class ParamsCase:
    decoder: str
    params: bytes


def generate_params(rng: random.Random) -> ParamsCase:
    """Random parameter bytes, or valid ones mutated, for a random decoder."""
    name = rng.choice(list(DECODERS))
    valid = _VALID_PARAMS.get(name)
    if valid is not None and rng.random() < 0.6:
        params = valid(rng)
        if rng.random() < 0.5:
            params = mutate(rng, params, rng.randint(1, 2))
    else:
        params = rng.randbytes(rng.randint(0, 24))
    return ParamsCase(name, params)


def check_params(case: ParamsCase) -> Report:
    """Only ProtocolError for bad parameters; what decodes re-encodes to the same bytes."""
    report = Report()
    decode, encode = DECODERS[case.decoder]
    try:
        value = decode(case.params)
    except ProtocolError:
        return report
    except Exception as exc:
        report.exception = exception_text(exc)
        return report
    if encode is None:
        return report
    try:
        again = encode(value)
    except ProtocolError:
        return report  # decoded values a host would never send (an ID out of range)
    except Exception as exc:
        report.exception = f"re-encoding: {exception_text(exc)}"
        return report
    if again != case.params:
        report.problems.append(f"{case.decoder}: decoded {value!r}, re-encoded {again.hex()}")
    return report


# -- servo ID lists -------------------------------------------------------------------------------
def generate_ids(rng: random.Random) -> str:
    """Text like people type it, mangled, with huge numbers and ranges now and then."""
    parts = []
    for _ in range(rng.randint(0, 5)):
        kind = rng.random()
        if kind < 0.4:
            parts.append(str(rng.randint(-3, 260)))
        elif kind < 0.7:
            a = rng.randint(-3, 260)
            parts.append(f"{a}-{a + rng.randint(-3, 40)}")
        elif kind < 0.8:
            parts.append(f"{rng.randint(0, 5)}-{10 ** rng.randint(3, 15)}")
        else:
            parts.append("".join(rng.choice("0123456789-, x+_.") for _ in range(rng.randint(
                0, 6))))
    return rng.choice((",", ", ", ",,")).join(parts)


def check_ids(text: str) -> Report:
    """Only ValueError; a result is 1..n distinct IDs 0..252 that print and parse again."""
    report = Report()
    try:
        ids = parse_ids(text)
    except ValueError:
        return report
    except Exception as exc:
        report.exception = exception_text(exc)
        return report
    if not ids or len(set(ids)) != len(ids) or not all(0 <= i <= MAX_SERVO_ID for i in ids):
        report.problems.append(f"parse_ids({text!r}) -> {ids}")
    elif parse_ids(",".join(map(str, ids))) != ids:
        report.problems.append(f"parse_ids({text!r}) does not round trip")
    return report
