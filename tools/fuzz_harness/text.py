"""Text parsers: endpoints (``protocols/endpoint.py``), fault specs
(``firmware_sim/faults.parse_fault_spec``), the backdoor's JSON lines
(``firmware_sim/backdoor.py``) and object specs (``firmware_sim/world/objects.py``).

Each either returns a value that keeps the parser's promises (in range, finite,
printing and parsing back to itself) or raises its declared error.
"""

from __future__ import annotations

import contextlib
import json
import math
import random
from dataclasses import dataclass
from typing import Any

from firmware_sim.backdoor import Backdoor, BackdoorError, flag, integer, number
from firmware_sim.faults import BYTE_FAULT_KEYS, FaultSpecError, Probability, parse_fault_spec
from firmware_sim.world.objects import MU_MAX, SHAPES, ObjectSpecError, parse_object_spec
from fuzz_harness.common import Report, exception_text
from protocols.endpoint import SCHEMES, Endpoint, EndpointError

_CHARS = "abc/:?=&%._-~+@ 019#\t\u00e9\u00b2\u0663\udcff\x00,"


def _text(rng: random.Random, n: int, alphabet: str = _CHARS) -> str:
    return "".join(rng.choice(alphabet) for _ in range(n))


def _mangle(rng: random.Random, text: str) -> str:
    chars = list(text)
    for _ in range(rng.randint(1, 3)):
        kind = rng.random()
        where = rng.randrange(len(chars) + 1)
        if kind < 0.4 or not chars:
            chars.insert(where, rng.choice(_CHARS))
        elif kind < 0.7:
            del chars[min(where, len(chars) - 1)]
        else:
            chars[min(where, len(chars) - 1)] = rng.choice(_CHARS)
    return "".join(chars)


# -- endpoints -----------------------------------------------------------------------------------
def generate_endpoint(rng: random.Random) -> str:
    """Endpoints as printed by simulators and typed by users, and mangled ones."""
    scheme = rng.choice([*SCHEMES, "loop", "socket", "usb", "", "SERIAL"])
    if scheme == "tcp":
        body = f"//{rng.choice(('127.0.0.1', 'localhost', '', '[::1]'))}:" + rng.choice(
            (str(rng.randint(-5, 70000)), "", "²", "5020x", "0"))
    elif scheme in ("loop", "socket"):
        body = "//" + _text(rng, rng.randint(0, 8))
    else:
        body = rng.choice(("/dev/pts/", "/tmp/", "", "can", "hil-")) + _text(rng, rng.randint(
            0, 10))
    text = f"{scheme}:{body}" if scheme or rng.random() < 0.5 else body
    if rng.random() < 0.5:
        pairs = [f"{_text(rng, rng.randint(0, 4))}={_text(rng, rng.randint(0, 4))}"
                 for _ in range(rng.randint(1, 3))]
        text += "?" + "&".join(pairs)
    if rng.random() < 0.3:
        text = _mangle(rng, text)
    if rng.random() < 0.1:
        text = "/" + _text(rng, rng.randint(0, 12))  # a bare path
    return text


def check_endpoint(text: str) -> Report:
    """Only EndpointError; what parses prints and parses back to the same endpoint."""
    report = Report()
    try:
        endpoint = Endpoint.parse(text)
    except EndpointError:
        return report
    except Exception as exc:
        report.exception = exception_text(exc)
        return report
    if endpoint.scheme not in SCHEMES or not endpoint.address:
        report.problems.append(f"parsed {text!r} as {endpoint!r}")
    try:
        printed = str(endpoint)
        again = Endpoint.parse(printed)
        if endpoint.scheme == "tcp":
            endpoint.host_port  # noqa: B018 - must not raise for a parsed tcp endpoint
        for key in endpoint.params:
            with contextlib.suppress(EndpointError):
                endpoint.int_param(key)
    except EndpointError as exc:
        report.problems.append(f"{text!r} parsed as {endpoint!r}, but {exc}")
        return report
    except Exception as exc:
        report.exception = f"printing or using {endpoint!r}: {exception_text(exc)}"
        return report
    if again != endpoint:
        report.problems.append(f"{text!r} -> {endpoint!r} -> {printed!r} -> {again!r}")
    return report


# -- fault specs ----------------------------------------------------------------------------------
FAULT_TABLES: dict[str, dict[str, type]] = {
    "bytes": dict(BYTE_FAULT_KEYS),
    "dynamixel": {**BYTE_FAULT_KEYS, "mute": list, "overload": list, "collisions": bool},
    "maestro": {**BYTE_FAULT_KEYS, "mute": bool, "dead": list, "jitter_us": float},
    "loadcell": {"dead": bool, "exception": int, "over_range": bool},
}
_VALUES = ("0", "1", "-1", "0.5", "1.5", "nan", "inf", "-inf", "1e999", "2+3", "2/3", "1+x",
           "true", "off", "", "x", " 7 ", "1_000", "\u0663", "99999999999999999999")


@dataclass(frozen=True)
class FaultCase:
    table: str
    spec: str


def generate_fault_spec(rng: random.Random) -> FaultCase:
    """Comma lists of known and unknown keys with good and bad values."""
    table = rng.choice(list(FAULT_TABLES))
    keys = [*FAULT_TABLES[table], "bogus", "Drop", ""]
    items = []
    for _ in range(rng.randint(0, 5)):
        key = rng.choice(keys)
        if rng.random() < 0.15:
            items.append(key)
        else:
            items.append(f"{key}={rng.choice(_VALUES)}")
    spec = rng.choice((",", ", ", ",,")).join(items)
    return FaultCase(table, _mangle(rng, spec) if rng.random() < 0.2 else spec)


def check_fault_spec(case: FaultCase) -> Report:
    """Only FaultSpecError; values of the declared types, probabilities in [0, 1], finite."""
    report = Report()
    allowed = FAULT_TABLES[case.table]
    try:
        parsed = parse_fault_spec(case.spec, allowed)
    except FaultSpecError:
        return report
    except Exception as exc:
        report.exception = exception_text(exc)
        return report
    for key, value in parsed.items():
        kind = allowed.get(key)
        if kind is None:
            report.problems.append(f"unknown key {key!r} accepted")
        elif kind is list:
            if not (isinstance(value, list) and all(type(v) is int for v in value)):
                report.problems.append(f"{key}={value!r} is not a list of integers")
        elif kind is bool:
            if type(value) is not bool:
                report.problems.append(f"{key}={value!r} is not a flag")
        elif not isinstance(value, kind):
            report.problems.append(f"{key}={value!r} is not a {kind.__name__}")
        elif isinstance(value, float) and not math.isfinite(value):
            report.bad_checksum.append(f"{key}={value!r} accepted in {case.spec!r}")
        elif isinstance(value, Probability) and not 0.0 <= value <= 1.0:
            report.bad_checksum.append(f"{key}={value!r} is not a probability")
    return report


# -- the backdoor's JSON lines ---------------------------------------------------------------------
def _op_set(request: dict[str, Any]) -> dict[str, Any]:
    """A parameterised operation, as the simulators write them."""
    return {"x": number(request, "x", minimum=0.0), "on": flag(request, "on"),
            "n": integer(request, "n", allowed=range(0, 10))}


def _op_truth(request: dict[str, Any]) -> dict[str, Any]:
    """A truth reply with values JSON cannot carry (NaN: not measured)."""
    return {"value": math.nan, "list": [1.0, math.inf], "pair": (1, 2)}


def _op_broken(request: dict[str, Any]) -> dict[str, Any]:
    """A simulator bug: the backdoor must survive it."""
    raise RuntimeError("bug")


BACKDOOR = Backdoor({"set": _op_set, "truth": _op_truth, "broken": _op_broken})
_GOOD = [b'{"op": "set", "x": 1.5, "on": true, "n": 3}', b'{"op": "truth"}', b'{"op": "ops"}',
         b'{"op": "broken"}']


def generate_backdoor_line(rng: random.Random) -> bytes:
    """Good requests, mangled ones, random bytes, deep nesting and huge numbers."""
    kind = rng.random()
    if kind < 0.4:
        line = bytearray(rng.choice(_GOOD))
        for _ in range(rng.randint(0, 3)):
            where = rng.randrange(len(line))
            line[where] = rng.choice(b'{}[]":,0123456789.eE-+ntfaNI\\\xff\xc3') if rng.random(
            ) < 0.8 else rng.randrange(256)
        return bytes(line)
    if kind < 0.55:
        value = rng.choice(("NaN", "Infinity", "-Infinity", "1e999", "9" * rng.randint(1, 6000),
                            '"x"', "null", "[]", "{}", "true", "-0", "1.5"))
        key = rng.choice(("x", "on", "n", "op"))
        return b'{"op": "set", "%s": %s}' % (key.encode(), value.encode())
    if kind < 0.65:
        depth = rng.choice((10, 1000, 30000))
        return b"[" * depth + b"]" * rng.choice((0, depth))
    return rng.randbytes(rng.randint(0, 60))


def check_backdoor_line(line: bytes) -> Report:
    """handle_line never raises and answers one JSON line with ok true or false."""
    report = Report()
    try:
        reply = BACKDOOR.handle_line(line)
    except Exception as exc:
        report.exception = exception_text(exc)
        return report
    if not reply.endswith(b"\n") or reply.count(b"\n") != 1:
        report.problems.append(f"reply is not one line: {reply[:80]!r}")
        return report

    def no_constants(name: str) -> Any:
        raise ValueError(f"{name} in a reply")
    try:
        decoded = json.loads(reply, parse_constant=no_constants)
    except ValueError as exc:
        report.problems.append(f"reply is not strict JSON ({exc}): {reply[:80]!r}")
        return report
    if not isinstance(decoded, dict) or not isinstance(decoded.get("ok"), bool):
        report.problems.append(f"reply without ok: {reply[:80]!r}")
    elif not decoded["ok"] and not isinstance(decoded.get("error"), str):
        report.problems.append(f"error reply without a message: {reply[:80]!r}")
    return report


# -- object specs ---------------------------------------------------------------------------
_NUMBERS = ("30", "0", "-1", "1e-320", "1e300", "1e200", "nan", "inf", "1e5", "0.5", "x", "",
            "1_0", "2e-5")


def generate_object_spec(rng: random.Random) -> str:
    """Specs of every shape with good and bad numbers, units and keys."""
    shape = rng.choice((*SHAPES, "SPHERE", "cone", ""))

    def length() -> str:
        return rng.choice(_NUMBERS) + rng.choice(("mm", "cm", "m", "", "kg", "MM"))
    if shape.lower() == "box":
        dims = "x".join(length() for _ in range(rng.choice((3, 3, 2, 4))))
    else:
        dims = ",".join(f"{k}={length()}" for k in rng.sample(("r", "h", "q"), rng.randint(0, 2)))
    extras = []
    if rng.random() < 0.5:
        extras.append(f"m={rng.choice(_NUMBERS)}{rng.choice(('kg', 'g', 'mm', ''))}")
    if rng.random() < 0.4:
        extras.append(f"mu={rng.choice((*_NUMBERS, '5', '5.1'))}")
    spec = f"{shape}:{','.join([dims, *extras])}"
    return _mangle(rng, spec) if rng.random() < 0.2 else spec


def check_object_spec(spec: str) -> Report:
    """Only ObjectSpecError; dimensions and mass positive and finite; text parses back."""
    report = Report()
    try:
        parsed = parse_object_spec(spec)
    except ObjectSpecError:
        return report
    except Exception as exc:
        report.exception = exception_text(exc)
        return report
    sizes = {"sphere": (parsed.radius_m,), "cylinder": (parsed.radius_m, parsed.height_m),
             "box": parsed.size_m}[parsed.shape]
    values = (*sizes, parsed.mass_kg)
    if not all(math.isfinite(v) and v > 0 for v in values):
        report.bad_checksum.append(f"{spec!r} accepted as {parsed}")
        return report
    if parsed.mu is not None and not 0 <= parsed.mu <= MU_MAX:
        report.bad_checksum.append(f"{spec!r}: mu {parsed.mu}")
    try:
        again = parse_object_spec(parsed.text)
    except Exception as exc:
        report.problems.append(f"{spec!r} -> {parsed.text!r}, which fails: {exception_text(exc)}")
        return report
    fields = ((parsed.radius_m, again.radius_m), (parsed.height_m, again.height_m),
              (parsed.mass_kg, again.mass_kg), *zip(parsed.size_m, again.size_m, strict=True))
    if again.shape != parsed.shape or any(not math.isclose(a, b, rel_tol=1e-9)
                                          for a, b in fields):
        report.problems.append(f"{spec!r} -> {parsed.text!r} -> {again}")
    return report


__all__ = ["BACKDOOR", "FAULT_TABLES", "BackdoorError", "FaultCase", "check_backdoor_line",
           "check_endpoint", "check_fault_spec", "check_object_spec", "generate_backdoor_line",
           "generate_endpoint", "generate_fault_spec", "generate_object_spec"]
