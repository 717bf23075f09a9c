"""Make cli_cases.py (the cases of test_cli_bad_input.py and test_cli_docs.py's command
list) importable here: pytest runs with --import-mode=importlib, which does not put test
folders on sys.path."""

import sys
from pathlib import Path

_HERE = str(Path(__file__).parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)
