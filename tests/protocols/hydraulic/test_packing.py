"""The integer packer agrees with cantools byte for byte and value for value (packing.py).

Both sides use the same DBC messages; cantools is the reference. Values are
drawn over each signal's whole range and a little beyond (where the packer must
decline and leave the verdict to cantools).
"""

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.hydraulic.frames import drive_database
from protocols.hydraulic.packing import SignalPacker

MESSAGES = drive_database().messages


def _value(signal):
    """Physical values of one signal: exact steps, between steps, edges, just outside."""
    conv = signal.conversion
    lo, hi = signal.minimum, signal.maximum
    step = abs(conv.scale)
    exact = st.integers(round((lo - conv.offset) / step) - 2,
                        round((hi - conv.offset) / step) + 2).map(
        lambda r: r * step + conv.offset)
    between = st.floats(lo - 3 * step, hi + 3 * step, allow_nan=False)
    edges = st.sampled_from([lo, hi, lo - step * 1e-7, hi + step * 1e-7, lo - step * 2e-6,
                             hi + step * 2e-6, lo - step, hi + step])
    if conv.is_float or step != 1 or conv.offset != 0:
        return st.one_of(exact, between, edges)
    return st.one_of(exact.map(round), edges.map(round), exact)  # ints, and int-valued floats


def _cantools_encode(message, values):
    try:
        return message.encode(values, scaling=True, strict=True)
    except (cantools.database.EncodeError, ValueError, OverflowError):
        return None


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: m.name)
@settings(max_examples=400, deadline=None)
@given(data=st.data())
def test_encode_agrees_with_cantools(message, data):
    packer = SignalPacker(message)
    values = {s.name: data.draw(_value(s), label=s.name) for s in message.signals}
    fast = packer.encode(values)
    reference = _cantools_encode(message, values)
    if fast is None:
        return  # declined: frames.py then asks cantools, whose verdict stands
    assert reference is not None, f"packer encoded {values} which cantools refuses"
    assert fast == bytes(reference)


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: m.name)
def test_packer_declines_only_outside_the_range(message):
    """Inside every signal's range the fast path always answers (it is the fast path)."""
    packer = SignalPacker(message)
    for pick in (lambda s: s.minimum, lambda s: s.maximum,
                 lambda s: (s.minimum + s.maximum) / 2):
        values = {s.name: pick(s) for s in message.signals}
        if not message.signals[0].conversion.is_float:
            values = {s.name: (round(v) if s.conversion.scale == 1 else v)
                      for s, v in zip(message.signals, values.values(), strict=True)}
        assert packer.encode(values) == bytes(message.encode(values, strict=True))


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: m.name)
@settings(max_examples=400, deadline=None)
@given(data=st.data())
def test_decode_agrees_with_cantools(message, data):
    raw = data.draw(st.binary(min_size=message.length, max_size=message.length))
    assert SignalPacker(message).decode(raw) == dict(
        message.decode(raw, decode_choices=False, scaling=True))


def test_only_plain_little_endian_integer_signals():
    db = cantools.database.load_string(
        'VERSION ""\nBU_: A\nBO_ 1 M: 2 A\n SG_ s : 7|16@0+ (1,0) [0|65535] "" A\n',
        database_format="dbc")
    with pytest.raises(ValueError, match="little-endian"):
        SignalPacker(db.messages[0])
