"""Shared CLI behaviour: one-line errors, exit statuses, checked option types."""

from __future__ import annotations

import argparse

import pytest

from handctl.cli_support import (
    EXIT_FAILURE,
    EXIT_USAGE,
    ArgumentParser,
    UsageError,
    float_list,
    int_range,
    nonnegative_int,
    output_dir,
    positive_float,
    positive_int,
    run,
)
from handctl.errors import ConfigError, DeviceTimeout


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog="handctl test")
    p.add_argument("--baud", type=positive_int, default=57600)
    p.add_argument("--rate", type=positive_float, default=10.0)
    p.add_argument("--max-id", type=int_range(0, 252), default=252)
    p.add_argument("--cycles", type=nonnegative_int, default=1)
    p.add_argument("--angles", type=float_list, default=None)
    return p


@pytest.mark.parametrize(("argv", "fragment"), [
    (["--baud", "0"], "argument --baud: must be a positive integer, got '0'"),
    (["--baud", "2.7"], "argument --baud: expected a positive integer, got '2.7'"),
    (["--rate", "nan"], "argument --rate: expected a positive number, got 'nan'"),
    (["--rate", "-1"], "argument --rate: must be a positive number, got '-1'"),
    (["--max-id", "-1"], "argument --max-id: must be an integer 0..252, got '-1'"),
    (["--cycles", "-1"], "argument --cycles: must be an integer >= 0"),
    (["--angles", "x,y"], "argument --angles: expected comma-separated finite numbers"),
    (["--bogus"], "unrecognized arguments: --bogus"),
])
def test_bad_options_are_one_line_and_exit_2(argv, fragment, capsys) -> None:
    with pytest.raises(SystemExit) as info:
        _parser().parse_args(argv)
    assert info.value.code == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err and err.startswith("handctl test: ")


def test_output_dir_refuses_an_unwritable_place(tmp_path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(argparse.ArgumentTypeError, match="cannot create directory"):
        output_dir(str(blocker / "sub"))
    # a missing directory is accepted but not created at parse time: the command creates
    # it when it writes, so a command line refused for another option leaves nothing
    new = output_dir(str(tmp_path / "new" / "deeper"))
    assert new == tmp_path / "new" / "deeper" and not (tmp_path / "new").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # the probe is removed


@pytest.mark.parametrize(("error", "status"), [
    (UsageError("bad combination"), EXIT_USAGE),
    (ConfigError("p.toml", "limits.max", "must be finite"), EXIT_USAGE),
    (DeviceTimeout("no reply", unit="servo 2"), EXIT_FAILURE),
])
def test_run_maps_errors_to_statuses(error, status, capsys) -> None:
    def body() -> int:
        raise error

    assert run("handctl x", body) == status
    err = capsys.readouterr().err
    assert err.startswith("handctl x: ") and err.count("\n") == 1
