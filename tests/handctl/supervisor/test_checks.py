"""StagedCheck: one test per cycle in step(), or the remaining tests on a worker thread."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from handctl.supervisor.checks import StagedCheck


def _tests(log: list[str], gate: threading.Event | None = None,
           second: tuple[bool, Any] = (True, 2)) -> list[Any]:
    def first() -> tuple[bool, Any]:
        if gate is not None:
            gate.wait(5.0)
        log.append(threading.current_thread().name)
        return True, 1

    def then() -> tuple[bool, Any]:
        log.append(threading.current_thread().name)
        return second

    def never() -> tuple[bool, Any]:
        log.append("never")
        return True, 3

    return [("a", first), ("b", then), ("c", never)]


def test_without_a_worker_one_test_runs_per_advance_in_the_callers_thread() -> None:
    log: list[str] = []
    check = StagedCheck(_tests(log))
    check.advance()
    assert list(check.results) == ["a"] and not check.done
    check.advance()
    check.advance()
    assert check.done and check.passed
    assert log == [threading.current_thread().name] * 2 + ["never"]


def test_with_a_worker_results_appear_only_once_the_worker_finished() -> None:
    log: list[str] = []
    gate = threading.Event()
    check = StagedCheck(_tests(log, gate, second=(False, "too weak")))
    with ThreadPoolExecutor(1, thread_name_prefix="slow-work") as worker:
        check.advance(worker)  # starts the tests, returns at once
        check.advance(worker)  # still running: nothing merged
        assert check.results == {} and not check.done
        gate.set()
        while not check.done:
            check.advance(worker)
    # the failing test stopped the run; both ran on the worker, the third never
    assert check.results == {"a": (True, 1), "b": (False, "too weak")}
    assert not check.passed
    assert all(name.startswith("slow-work") for name in log) and len(log) == 2


def test_a_test_that_raises_is_a_failed_check_with_its_error() -> None:
    def boom() -> tuple[bool, Any]:
        raise ValueError("singular matrix")

    check = StagedCheck([("lp", boom), ("cone", lambda: (True, 0))])
    with ThreadPoolExecutor(1) as worker:
        while not check.done:
            check.advance(worker)
    assert check.results["lp"] == (False, "ValueError: singular matrix")
    assert check.error == "lp: singular matrix" and "cone" not in check.results


def test_run_all_waits_for_tests_started_on_a_worker() -> None:
    log: list[str] = []
    gate = threading.Event()
    check = StagedCheck(_tests(log, gate))
    with ThreadPoolExecutor(1) as worker:
        check.advance(worker)
        threading.Timer(0.05, gate.set).start()
        check.run_all()
    assert check.done and check.passed and list(check.results) == ["a", "b", "c"]
