"""Fuzz harnesses for every parser and decoder of handctl, shared by the property tests
(``tests/fuzz/``, hypothesis) and ``tools/fuzz_parsers.py`` (10⁶ inputs per parser).

A harness has two halves:

* a **generator** of cases from a :class:`random.Random` (mutations of valid traffic,
  random bytes or text, the adversarial byte-by-byte cases of issue 9 item 5); the
  property tests build the same case types with hypothesis strategies instead;
* an **oracle**, ``check(case) -> Report``, that runs the parser on the case and
  states what went wrong: an exception outside the parser's declared error types,
  a packet accepted whose CRC/checksum does not hold on the bytes received, a valid
  packet of the input that never came out, a round trip that did not return its
  input, or any other broken promise of the parser's docstring.

The oracles know the wire formats from their specifications, written again here
(CRC-16 from its polynomial, the Protocol 1.0 checksum, CRC-7, slcan's line
format), not imported from the code under test, so a parser that skipped a check
cannot also fool its oracle.
"""

from __future__ import annotations

from fuzz_harness.common import Harness, Report, Tally

__all__ = ["Harness", "Report", "Tally"]
