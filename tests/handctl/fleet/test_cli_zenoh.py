"""``handctl ctl --zenoh`` and ``handctl daemon --zenoh``: bad input is one line naming
what is wrong, exit 2, before anything is opened."""

from __future__ import annotations

from pathlib import Path

import pytest

from handctl.commands import ctl, daemon

ROOT = Path(__file__).resolve().parents[3]
PLANNER = str(ROOT / "configs" / "zenoh" / "planner.json5")
PROFILE = str(ROOT / "configs" / "ruth.toml")


def one_line_error(capsys: pytest.CaptureFixture[str], code: int, *words: str) -> None:
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    for w in words:
        assert w in err, err


@pytest.mark.parametrize(("argv", "words"), [
    (["--zenoh", PLANNER, "hands/ruth"], ["hands/<name> METHOD"]),
    (["--zenoh", PLANNER, "hands/ruth/state", "status"], ["hand:", "hands/<name>"]),
    (["--zenoh", PLANNER, "hands/*", "status"], ["one zenoh key chunk"]),
    (["--zenoh", "/nonexistent.json5", "hands/ruth", "status"], ["--zenoh"]),
    (["--zenoh", PLANNER, "hands/ruth", "move_to", "{bad"], ["not valid JSON"]),
])
def test_ctl_over_zenoh_refuses_bad_words(capsys: pytest.CaptureFixture[str],
                                         argv: list[str], words: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        ctl.main(argv)
    one_line_error(capsys, int(exc.value.code or 0), *words)


def test_daemon_zenoh_options_are_checked_before_the_hand_is_opened(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code = daemon.main(["--profile", PROFILE, "--zenoh-name", "ruth1"])
    one_line_error(capsys, code, "need --zenoh CONFIG")
    with pytest.raises(SystemExit) as exc:
        daemon.main(["--profile", PROFILE, "--zenoh", PLANNER, "--zenoh-name", "a/b"])
    one_line_error(capsys, int(exc.value.code or 0), "--zenoh-name", "one zenoh key chunk")
    loud = tmp_path / "loud.json5"
    loud.write_text("{listen: {endpoints: []}, scouting: {multicast: {enabled: true}}}")
    code = daemon.main(["--profile", PROFILE, "--zenoh", str(loud)])
    one_line_error(capsys, code, "scouting.multicast.enabled", "must be false")


def test_a_listen_port_in_use_is_one_line_exit_1(capsys: pytest.CaptureFixture[str],
                                                  tmp_path: Path) -> None:
    import socket

    from handctl.fleet.launch import hand_config

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        cfg = hand_config(tmp_path / "h.json5", busy.getsockname()[1])
        code = ctl.main(["--zenoh", str(cfg), "hands/ruth", "status"])  # a listening client
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1
    assert "cannot open the zenoh session" in err and "Address already in use" in err
