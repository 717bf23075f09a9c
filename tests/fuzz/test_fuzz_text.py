"""Property tests of the text parsers: endpoints, fault specs, the backdoor's JSON lines
and object specs.

Beyond tests/protocols/test_endpoint.py, tests/firmware_sim/test_faults.py,
test_backdoor.py and world/test_objects.py (named good and bad examples): any text
parses to a value that keeps the parser's promises (printing and parsing back to
itself, finite, in range) or raises the declared error; any request line gets one
line of strict JSON back.
"""

from __future__ import annotations

import json

import pytest
from fuzz_harness.text import (
    FAULT_TABLES,
    FaultCase,
    check_backdoor_line,
    check_endpoint,
    check_fault_spec,
    check_object_spec,
    generate_backdoor_line,
    generate_endpoint,
    generate_fault_spec,
    generate_object_spec,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_sim.backdoor import Backdoor
from firmware_sim.faults import BYTE_FAULT_KEYS, FaultSpecError, parse_fault_spec
from firmware_sim.world.objects import ObjectSpecError, parse_object_spec
from protocols.endpoint import Endpoint, EndpointError, format_endpoint

randoms = st.randoms(use_true_random=False)
ENDPOINT_CHARS = "abc/:?=&%._-~+@ 019#\t\u00e9\u00b2\u0663\udcff"


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet=ENDPOINT_CHARS, max_size=30) | randoms.map(generate_endpoint))
def test_endpoints_parse_or_are_endpoint_errors_and_print_back(text: str) -> None:
    assert check_endpoint(text).ok, check_endpoint(text).summary()


@pytest.mark.parametrize("path", ["/tmp/my dir/backdoor.sock", "/tmp/100%/x", "/tmp/a?b&c=d",
                                  "/tmp/\udcff/raw-bytes"])
def test_an_endpoint_with_syntax_characters_in_its_path_round_trips(path: str) -> None:
    """Found by the fuzz run: str() percent-encoded the address but parse() did not
    decode it (a socket in a directory with a space was not found), and a path from a
    non-UTF-8 command line made str() raise UnicodeEncodeError."""
    text = format_endpoint("unix", path)
    assert Endpoint.parse(text) == Endpoint("unix", path)


def test_a_non_ascii_digit_port_is_an_endpoint_error() -> None:
    """Found by the fuzz run: '²'.isdigit() is True but int('²') raises ValueError."""
    with pytest.raises(EndpointError, match="PORT 1-65535"):
        Endpoint.parse("tcp://127.0.0.1:²")


@settings(max_examples=300, deadline=None)
@given(randoms.map(generate_fault_spec) | st.builds(
    FaultCase, st.sampled_from(sorted(FAULT_TABLES)), st.text(max_size=30)))
def test_fault_specs_parse_to_typed_finite_values_or_are_fault_spec_errors(
        case: FaultCase) -> None:
    assert check_fault_spec(case).ok, check_fault_spec(case).summary()


@pytest.mark.parametrize("spec", ["latency_ms=nan", "latency_ms=inf", "latency_ms=-inf",
                                  "latency_ms=1e999"])
def test_a_non_finite_fault_value_is_refused(spec: str) -> None:
    """Found by the fuzz run: float('nan') passed for latency_ms (ByteFaults' >= 0 check
    cannot see a NaN)."""
    with pytest.raises(FaultSpecError, match="finite"):
        parse_fault_spec(spec, BYTE_FAULT_KEYS)


@settings(max_examples=300, deadline=None)
@given(randoms.map(generate_backdoor_line) | st.binary(max_size=80))
def test_every_backdoor_line_gets_one_strict_json_reply(line: bytes) -> None:
    assert check_backdoor_line(line).ok, check_backdoor_line(line).summary()


@pytest.mark.parametrize("line", [b"[" * 60000, b'{"op": "x", "n": ' + b"9" * 5000 + b"}"])
def test_deep_nesting_and_huge_integers_are_refused_not_raised(line: bytes) -> None:
    """Found by the fuzz run: json.loads raised RecursionError (deep nesting) and a plain
    ValueError (an integer of more than 4300 digits) out of handle_line, which killed the
    socket connection's thread without a reply."""
    reply = json.loads(Backdoor({"x": lambda r: {}}).handle_line(line))
    assert reply["ok"] is False and "not a JSON line" in reply["error"]


@settings(max_examples=300, deadline=None)
@given(randoms.map(generate_object_spec) | st.text(alphabet="sphereboxcylindr:=,.0123456789"
                                                    "xmkgu- ", max_size=30))
def test_object_specs_parse_to_a_usable_object_or_are_object_spec_errors(spec: str) -> None:
    assert check_object_spec(spec).ok, check_object_spec(spec).summary()


@pytest.mark.parametrize("spec", ["sphere:r=1e200m", "sphere:r=1e-320mm", "box:1e200x1e200x1e-5m"])
def test_an_object_too_large_or_too_small_for_a_mass_is_refused(spec: str) -> None:
    """Found by the fuzz run: r ** 3 raised OverflowError; a tiny radius gave mass 0."""
    with pytest.raises(ObjectSpecError, match="no usable mass"):
        parse_object_spec(spec)
    assert parse_object_spec(spec + ",m=0.1kg").mass_kg == 0.1


def test_a_bare_path_containing_a_url_scheme_round_trips() -> None:
    """Found by the 10⁶ run: ``/socket://x?k=`` parsed its ``?k=`` as parameters, but
    printed as a pyserial URL (``serial:...://...``), which keeps its own query: the
    parameters were lost on the way back. Now the whole text is the port's name."""
    from protocols.endpoint import Endpoint

    for text in ("/socket://9\xe9/.+:./??\x00=&%\xb2\xb2=", "/dev/x://y?baud=9600"):
        endpoint = Endpoint.parse(text)
        assert endpoint.scheme == "serial" and endpoint.address == text
        assert Endpoint.parse(str(endpoint)) == endpoint
