"""What every ``handctl`` command shares: exit statuses, one-line errors, checked options,
``--json`` output and progress.

Exit statuses (the same for every command, README "Conventions"):

======  =================================================================
``0``   success
``1``   a device or runtime failure (timeout, hardware error, bad fit ...)
``2``   a usage error: a bad option or argument, a bad configuration file
======  =================================================================

Errors are one line on stderr, ``handctl CMD: what was wrong``, never a
traceback: :class:`ArgumentParser` turns argparse's usage dump into one line,
the option types below refuse bad values *by name* at parse time (``--baud 0``,
``--rate nan``), and :func:`run` maps handctl's error family onto the exit
statuses. A traceback is left only for a real bug.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, NoReturn, TypeVar

from handctl.errors import ConfigError, HandctlError

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2

T = TypeVar("T")


class UsageError(HandctlError):
    """A bad argument found after parsing (exit status 2)."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def error(self, message: str) -> NoReturn:
        """Print ``prog: message (see --help)`` on one line and exit 2."""
        text = " ".join(message.split())
        self.exit(EXIT_USAGE, f"{self.prog}: {text} (see --help)\n")


def fail(prog: str, message: str, status: int = EXIT_FAILURE) -> int:
    """Print ``prog: message`` on one line to stderr; return ``status``."""
    print(f"{prog}: {' '.join(str(message).split())}", file=sys.stderr)
    return status


def run(prog: str, body: Callable[[], int]) -> int:
    """Run a command body; handctl errors become one line and their exit status.

    :class:`UsageError` and :class:`ConfigError` exit 2; every other
    :class:`HandctlError` (devices, transports, fits) and an ``OSError`` (a file that
    could not be written after all) exit 1; Ctrl-C exits 130.
    """
    try:
        return body()
    except (UsageError, ConfigError) as exc:
        return fail(prog, str(exc), EXIT_USAGE)
    except HandctlError as exc:
        return fail(prog, str(exc), EXIT_FAILURE)
    except KeyboardInterrupt:
        print(file=sys.stderr)
        return 130
    except BrokenPipeError:
        # stdout closed early (``handctl dxl monitor | head``): not an error. Point
        # stdout at /dev/null so the interpreter's final flush does not fail too.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
    except OSError as exc:
        # A file that could not be written or read after the checks at parse time (the
        # disk filled, a directory vanished): a runtime failure, said in one line.
        where = f"{exc.filename}: " if exc.filename else ""
        return fail(prog, f"{where}{exc.strerror or exc}", EXIT_FAILURE)


# -- option types (argparse ``type=``): refuse by name, at parse time ---------------------
def _number(text: str, kind: Callable[[str], T], what: str) -> T:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def _strict_int(text: str) -> int:
    # int("2.7") already fails; int(" 3 ") is fine. Refuse "3.0" style floats too.
    return int(text.strip())


def positive_int(text: str) -> int:
    """An integer > 0."""
    value = _number(text, _strict_int, "a positive integer")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def nonnegative_int(text: str) -> int:
    """An integer >= 0."""
    value = _number(text, _strict_int, "an integer >= 0")
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return value


def int_range(low: int, high: int) -> Callable[[str], int]:
    """An integer in ``low..high``."""
    def parse(text: str) -> int:
        value = _number(text, _strict_int, f"an integer {low}..{high}")
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be an integer {low}..{high}, got {text!r}")
        return value
    parse.__name__ = f"integer {low}..{high}"
    return parse


def finite_float(text: str) -> float:
    """Any finite number."""
    return _number(text, float, "a finite number")


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _number(text, float, "a positive number")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def nonnegative_float(text: str) -> float:
    """A finite number >= 0."""
    value = _number(text, float, "a number >= 0")
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}")
    return value


def float_range(low: float, high: float, *, include_low: bool = True,
                unit: str = "") -> Callable[[str], float]:
    """A finite number in ``low..high`` (``include_low=False``: above ``low``). For times and
    rates a bound is needed: ``time.sleep(1e308)`` and ``select(..., 1e308)`` raise."""
    shown = f"{low:g}..{high:g}{' ' + unit if unit else ''}"
    opening = "at least " if include_low else "above "

    def parse(text: str) -> float:
        value = _number(text, float, f"a number {shown}")
        if not (low <= value if include_low else low < value) or value > high:
            raise argparse.ArgumentTypeError(f"must be {opening}{low:g} and at most "
                                             f"{high:g}{' ' + unit if unit else ''}, got {text!r}")
        return value
    parse.__name__ = f"number {shown}"
    return parse


def probability(text: str) -> float:
    """A number in [0, 1]."""
    value = _number(text, float, "a probability 0..1")
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be a probability 0..1, got {text!r}")
    return value


def float_list(text: str, *, minimum: int = 1) -> list[float]:
    """Comma-separated finite numbers (``"0.5,1,2"``)."""
    parts = [p for p in text.split(",") if p.strip()]
    if len(parts) < minimum:
        raise argparse.ArgumentTypeError(f"expected at least {minimum} comma-separated "
                                         f"number(s), got {text!r}")
    return [_number(p, float, "comma-separated finite numbers") for p in parts]


def _probe_writable(directory: Path) -> str | None:
    """Why no file can be created in ``directory`` (None: one can). A temporary file is
    created and removed: permission bits alone do not tell (root passes every access()
    check, yet cannot create files in /proc or on a read-only mount)."""
    import tempfile

    try:
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".handctl-probe-"):
            return None
    except OSError as exc:
        return exc.strerror or str(exc)


def output_dir(text: str) -> Path:
    """A directory we can write into, checked at parse time; a missing one is created by
    the command when it writes (so a refused command line leaves nothing behind)."""
    path = Path(text)
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise argparse.ArgumentTypeError(f"cannot create directory {text!r}: "
                                         f"{str(existing)!r} is not a directory")
    why = _probe_writable(existing)
    if why is not None:
        raise argparse.ArgumentTypeError(f"directory {text!r} is not writable: {why}")
    return path


def output_file(text: str) -> Path:
    """A file path whose directory exists and is writable; checked at parse time."""
    path = Path(text)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a directory, expected a file path")
    if not parent.is_dir():
        raise argparse.ArgumentTypeError(f"directory {str(parent)!r} does not exist")
    why = _probe_writable(parent)
    if why is not None:
        raise argparse.ArgumentTypeError(f"cannot write {text!r}: {why}")
    return path


def serial_port(text: str) -> str:
    """A serial device path or ``serial:`` endpoint (``serial:/dev/pts/5?baud=1000000``)."""
    from protocols.endpoint import Endpoint, EndpointError

    try:
        endpoint = Endpoint.parse(text)
    except EndpointError as exc:
        raise argparse.ArgumentTypeError(exc.why) from None
    if endpoint.scheme != "serial":
        raise argparse.ArgumentTypeError(f"{text!r} is a {endpoint.scheme}: endpoint, expected a "
                                         "serial port (/dev/ttyUSB0 or serial:/dev/ttyUSB0)")
    return text


def endpoint_setting(endpoint: str, key: str, given: int | None, default: int,
                     option: str) -> int:
    """The value of setting ``key`` (``baud``): the option's, else the endpoint's, else the
    default; a contradiction between the two is a :class:`UsageError` naming the option."""
    from protocols.endpoint import Endpoint, EndpointError

    try:
        return Endpoint.parse(endpoint).setting(key, given, default)
    except EndpointError as exc:
        raise UsageError(f"argument {option}: {exc.why}") from None


def input_file(text: str) -> Path:
    """An existing readable file."""
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"no such file {text!r}")
    if not os.access(path, os.R_OK):
        raise argparse.ArgumentTypeError(f"file {text!r} is not readable")
    return path


# -- output -----------------------------------------------------------------------------
def add_json_flag(parser: argparse.ArgumentParser) -> None:
    """``--json``: print one JSON document instead of text."""
    parser.add_argument("--json", action="store_true",
                        help="print the result as JSON (one object) instead of text")


def print_json(obj: Any) -> None:
    """Print ``obj`` as one JSON document (numpy values, tuples, dataclasses allowed)."""
    print(json.dumps(obj, default=_jsonable, indent=2))


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, set | frozenset | tuple):
        return list(value)
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "__dataclass_fields__"):
        import dataclasses

        return dataclasses.asdict(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def progress(items: Iterable[T], *, total: int | None = None, desc: str = "",
             unit: str = "it") -> Iterator[T]:
    """Iterate with a progress bar on stderr when it is a terminal (tqdm), silently otherwise."""
    from tqdm import tqdm

    yield from tqdm(items, total=total, desc=desc, unit=unit, leave=False,
                    disable=not sys.stderr.isatty(), file=sys.stderr)
