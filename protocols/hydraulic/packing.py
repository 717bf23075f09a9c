"""Integer packing of the drive-node frames: the DBC's layout, without cantools' per-call work.

The simulated TUM hand encodes 2400 DriveStatus frames and decodes 2400
DriveCommand frames per simulated second; cantools' ``Message.encode`` with
``strict=True`` / ``decode`` cost 10-25 µs each (signal lookup, range check
and bitstruct per call), a tenth of the whole simulator's CPU. A
:class:`SignalPacker` takes the layout from the cantools message once (start
bit, length, signedness, minimum/maximum and the signal's own conversion
object: the DBC stays the one place of the layout) and packs with integer
arithmetic.

The fast path covers what the drive-node DBC uses: little-endian integer
signals. It answers only when it is sure to give cantools' result: a value
outside the signal's range (with cantools' tolerance of 1e-6 of a step) or a
raw value that does not fit its bits returns None, and the caller then asks
cantools, which raises its own error (or, for a named value, accepts it).
tests/protocols/hydraulic/test_packing.py checks byte-for-byte and
value-for-value agreement with cantools over random and edge values.
"""

from __future__ import annotations

from typing import Any

from cantools.database.can import Message

#: (name, start bit, mask, sign bit or 0, conversion, lowest, highest value, raw lo, raw hi,
#: scale, offset, how to scale: 0 = round(v), 1 = round((v - offset) / scale), 2 = conversion)
_Field = tuple[str, int, int, int, Any, float, float, int, int, Any, Any, int]


def _linear(conversion: Any) -> tuple[Any, Any, int]:
    """(scale, offset, kind) of a conversion, the arithmetic cantools itself does."""
    inner = getattr(conversion, "_conversion", conversion)  # a named-value table wraps one
    name = type(inner).__name__
    scale, offset = inner.scale, inner.offset
    if name == "IdentityConversion" or (name == "LinearConversion" and scale == 1
                                        and offset == 0):
        return scale, offset, 0
    if name == "LinearConversion":
        return scale, offset, 1
    return scale, offset, 2  # e.g. LinearIntegerConversion: its own divmod arithmetic


class SignalPacker:
    """Pack and unpack one DBC message's signals as one little-endian integer."""

    def __init__(self, message: Message) -> None:
        self.name = message.name
        self.length = message.length
        fields: list[_Field] = []
        for s in message.signals:
            if (s.byte_order != "little_endian" or s.conversion.is_float
                    or s.multiplexer_ids or s.is_multiplexer):
                raise ValueError(f"{message.name}.{s.name}: only plain little-endian integer "
                                 "signals are packed here")
            tol = abs(s.conversion.scale) * 1e-6  # cantools' range-check tolerance
            lo = -float("inf") if s.minimum is None else s.minimum - tol
            hi = float("inf") if s.maximum is None else s.maximum + tol
            if s.is_signed:
                raw_lo, raw_hi, sign = -(1 << (s.length - 1)), (1 << (s.length - 1)) - 1, \
                    1 << (s.length - 1)
            else:
                raw_lo, raw_hi, sign = 0, (1 << s.length) - 1, 0
            fields.append((s.name, s.start, (1 << s.length) - 1, sign, s.conversion,
                           lo, hi, raw_lo, raw_hi, *_linear(s.conversion)))
        self._fields = tuple(fields)
        self.signal_names = frozenset(f[0] for f in fields)

    def encode(self, values: dict[str, Any]) -> bytes | None:
        """The frame's data bytes, or None when cantools must decide (module docstring).

        ``values`` must name exactly this message's signals with int/float values
        (the caller checks types and finiteness first).
        """
        word = 0
        for (name, start, mask, _sign, conv, lo, hi, raw_lo, raw_hi, scale, offset,
             kind) in self._fields:
            value = values[name]
            if not lo <= value <= hi:
                return None
            if kind == 0:
                raw = round(value)
            elif kind == 1:
                raw = round((value - offset) / scale)
            else:
                raw = conv.numeric_scaled_to_raw(value)
            if not raw_lo <= raw <= raw_hi:
                return None
            word |= (raw & mask) << start
        return word.to_bytes(self.length, "little")

    def decode(self, data: bytes) -> dict[str, Any]:
        """Scaled signal values of ``data`` (exactly :attr:`length` bytes), no named choices."""
        word = int.from_bytes(data, "little")
        out: dict[str, Any] = {}
        for name, start, mask, sign, *_, scale, offset, _kind in self._fields:
            raw = (word >> start) & mask
            if sign and raw & sign:
                raw -= sign << 1
            out[name] = raw * scale + offset  # cantools' raw_to_scaled of every kind here
        return out
