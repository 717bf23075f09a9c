"""Per-profile HIL tests: every hand (ruth, srrs, heidari, tum) through the daemon.

The helpers of this directory (:mod:`lockstep`, :mod:`profile_rig`) are imported by
name: this directory is put on ``sys.path`` here (``hil_tests`` itself is on pytest's
``pythonpath``; with ``--import-mode=importlib`` a test directory is not).
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = str(Path(__file__).resolve().parent)
if HERE not in sys.path:
    sys.path.insert(0, HERE)
