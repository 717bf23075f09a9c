"""Per-profile HIL tests: every hand (ruth, srrs, heidari, tum) through the daemon, and
the lock-step rigs ``srrs`` and ``tum`` (:class:`lockstep.Lockstep`: the real hand
class against the simulated hand in one process, stepped tick by tick).

The helpers of this directory (:mod:`lockstep`, :mod:`profile_rig`) are imported by
name: this directory is put on ``sys.path`` here (``hil_tests`` itself is on pytest's
``pythonpath``; with ``--import-mode=importlib`` a test directory is not).
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

HERE = str(Path(__file__).resolve().parent)
if HERE not in sys.path:
    sys.path.insert(0, HERE)

from lockstep import Lockstep  # noqa: E402  (found through the path set just above)


def _lockstep(profile: str) -> Iterator[Lockstep]:
    rig = Lockstep(profile)
    try:
        yield rig
    finally:
        rig.close()


@pytest.fixture
def srrs() -> Iterator[Lockstep]:
    """The srrs hand in lock-step with its simulated hand (test_srrs_*lockstep.py)."""
    yield from _lockstep("srrs")


@pytest.fixture
def tum() -> Iterator[Lockstep]:
    """The tum hand in lock-step with its simulated hand (test_tum_lockstep.py)."""
    yield from _lockstep("tum")
