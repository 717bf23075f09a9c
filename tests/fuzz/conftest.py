"""Make the shared fuzz harnesses (``tools/fuzz_harness``) importable by the tests here.

The harnesses hold the oracles (what each parser promises, checked on one input);
these tests drive them with hypothesis, ``tools/fuzz_parsers.py`` with 10⁶ random
inputs per parser. pytest runs with --import-mode=importlib, which does not put
``tools/`` on sys.path.
"""

import sys
from pathlib import Path

_TOOLS = str(Path(__file__).resolve().parents[2] / "tools")
if _TOOLS not in sys.path:
    sys.path.insert(0, _TOOLS)
