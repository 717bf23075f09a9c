"""``handctl servo`` against the simulated Maestro on a pty."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from firmware_sim.clock import SteppedClock
from firmware_sim.devices.maestro import ChannelSettings, SimulatedMaestro
from handctl.commands.servo import main
from handctl.drivers.maestro_calibration import load_calibrations

WIDE = ChannelSettings().with_limits_us(500, 2500)


@pytest.fixture
def sim():
    with SimulatedMaestro(wire_timing=False, clock=SteppedClock(), channel_settings=WIDE) as m:
        yield m


def run(capsys, *argv, ask=None):
    kwargs = {} if ask is None else {"ask": ask}
    rc = main(list(argv), prog="handctl servo", **kwargs)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_set_and_get(sim, capsys) -> None:
    rc, out, _ = run(capsys, "set", "--port", sim.path, "2", "1750")
    assert rc == 0 and "channel 2: 1750.00 µs output pulse" in out
    rc, out, _ = run(capsys, "get", "--port", sim.path, "2", "3")
    assert rc == 0
    assert "1750.00 µs" in out and "channel 3: off" in out and "moving: no" in out
    assert "no shaft position" in out


def test_angles_need_and_use_a_calibration(sim, capsys, tmp_path) -> None:
    rc, _, err = run(capsys, "set", "--port", sim.path, "0", "10", "--deg")
    assert rc == 2 and "no calibration" in err
    cal = tmp_path / "cal.toml"
    rc, out, _ = run(capsys, "calibrate", "--port", sim.path, "0", "--points",
                     "1000:-45,1500:0,2000:45", "--out", str(cal), "--dwell-s", "0",
                     "--name", "thumb")
    assert rc == 0 and "wrote channel 0" in out
    assert load_calibrations(cal)[0].name == "thumb"
    rc, out, _ = run(capsys, "set", "--port", sim.path, "--calibration", str(cal), "0", "9",
                     "--deg")
    assert rc == 0 and "1600.00 µs" in out and "9.00° by calibration" in out
    rc, _, err = run(capsys, "set", "--port", sim.path, "--calibration", str(cal), "0", "2200")
    assert rc == 2 and "outside the calibrated range" in err
    assert sim.firmware.channels[0].target_qus == 6400  # the refused target was never sent


def test_interactive_calibration_by_jogging(sim, capsys, tmp_path) -> None:
    answers = iter(["1000", "+20", "", "1500", "", "2000", "-10", ""])
    cal = tmp_path / "jog.toml"
    rc, _, _ = run(capsys, "calibrate", "--port", sim.path, "1", "--angles=-45,0,45",
                     "--out", str(cal), ask=lambda prompt: next(answers))
    assert rc == 0
    assert load_calibrations(cal)[1].points == ((1020.0, -45.0), (1500.0, 0.0), (1990.0, 45.0))


def test_sweep_checks_every_step_first(sim, capsys, tmp_path) -> None:
    rc, out, _ = run(capsys, "sweep", "--port", sim.path, "4", "--from", "1400", "--to", "1600",
                     "--step", "100", "--dwell-s", "0")
    assert rc == 0 and out.count("channel 4:") == 5  # 1400 1500 1600 1500 1400
    cal = tmp_path / "c.toml"
    cal.write_text("[[servo]]\nchannel = 4\npoints = [[1000, -45], [2000, 45]]\n")
    rc, out, err = run(capsys, "sweep", "--port", sim.path, "--calibration", str(cal), "4",
                       "--from", "1800", "--to", "2100", "--step", "100", "--dwell-s", "0")
    assert rc == 2 and out == "" and "2100" in err


def test_errors_and_off(sim, capsys) -> None:
    rc, out, _ = run(capsys, "errors", "--port", sim.path)
    assert rc == 0 and "no errors" in out
    sim.firmware.raise_error(0x10)
    rc, out, _ = run(capsys, "errors", "--port", sim.path)
    assert rc == 1 and "serial protocol error" in out
    rc, out, _ = run(capsys, "off", "--port", sim.path, "0", "1")
    assert rc == 0 and "pulses stopped" in out


def test_missing_port_and_silent_controller(capsys) -> None:
    rc, _, err = run(capsys, "get", "--port", "/dev/no-such-maestro", "0")
    assert rc == 1 and "cannot open serial port '/dev/no-such-maestro'" in err
    with SimulatedMaestro(wire_timing=False, clock=SteppedClock(), faults="mute") as sim:
        rc, _, err = run(capsys, "get", "--port", sim.path, "--timeout-s", "0.05", "0")
    assert rc == 1 and "does not answer" in err and "baud rate" in err


def test_dispatch_through_handctl_cli(sim, capsys) -> None:
    from handctl.cli import main as handctl_main

    assert handctl_main(["servo", "set", "--port", sim.path, "5", "0"]) == 0
    assert "channel 5: off" in capsys.readouterr().out


PROFILE = Path(__file__).resolve().parents[3] / "configs" / "heidari.toml"


def _blocks(text: str) -> list[str]:
    """The file cut before every table header: comments stay with the text before them."""
    return re.split(r"(?m)^(?=\[)", text)


def test_calibrate_into_a_hand_profile_changes_only_that_joints_calibration(sim, capsys,
                                                                           tmp_path) -> None:
    """Issue 9 item 2: the profile's other tables, keys and comments survive byte for byte;
    the servo's calibration lives in its joint table ([joint.thumb] on channel 0)."""
    profile = tmp_path / "heidari.toml"
    original = PROFILE.read_text(encoding="utf-8")
    profile.write_text(original, encoding="utf-8")
    rc, out, err = run(capsys, "calibrate", "--port", sim.path, "0", "--points",
                       "1010:-46,1500:0,1990:46", "--out", str(profile), "--dwell-s", "0")
    assert rc == 0, err
    assert "[joint.thumb]" in out
    new = profile.read_text(encoding="utf-8")
    before, after = _blocks(original), _blocks(new)
    assert len(after) == len(before)
    changed = [i for i, (a, b) in enumerate(zip(before, after, strict=True)) if a != b]
    assert len(changed) == 1
    (i,) = changed
    assert before[i].startswith("[joint.thumb]\nbus = \"maestro\"\nchannel = 0\n")
    lines = [(a, b) for a, b in zip(before[i].splitlines(), after[i].splitlines(), strict=True)
             if a != b]
    assert [b.split(" = ")[0] for _, b in lines] == ["points", "min_pulse_us", "max_pulse_us"]
    # the joint holds the new calibration; the profile still loads as a whole
    from handctl.hands.heidari import load_profile

    loaded = load_profile(profile)
    assert loaded.calibrations["thumb"].points == ((1010.0, -46.0), (1500.0, 0.0),
                                                   (1990.0, 46.0))
    assert loaded.calibrations["index"].points == load_profile(PROFILE).calibrations[
        "index"].points


def test_a_channel_without_a_joint_is_not_added_to_a_hand_profile(sim, capsys,
                                                                  tmp_path) -> None:
    """A hand's joints are fixed by its profile: a calibration for a channel no joint uses
    is refused (exit 2, one line naming the channel), and the file keeps its bytes."""
    profile = tmp_path / "heidari.toml"
    profile.write_text(PROFILE.read_text(encoding="utf-8"), encoding="utf-8")
    before = profile.read_bytes()
    rc, _, err = run(capsys, "calibrate", "--port", sim.path, "3", "--points",
                     "1000:0,2000:90", "--out", str(profile), "--dwell-s", "0", "--name", "wrist")
    assert rc == 2 and "no joint on channel 3" in err and str(profile) in err
    assert profile.read_bytes() == before
    rc, _, err = run(capsys, "calibrate", "--port", sim.path, "1", "--points",
                     "1000:-45,2000:45", "--out", str(profile), "--dwell-s", "0", "--name",
                     "thumb")
    assert rc == 2 and "channel 1 is joint index" in err
    assert profile.read_bytes() == before


def test_calibrate_a_new_channel_appends_a_table_to_a_calibration_file(sim, capsys,
                                                                       tmp_path) -> None:
    cal = tmp_path / "servos.toml"
    for ch, name in ((0, "thumb"), (3, "wrist")):
        rc, _, err = run(capsys, "calibrate", "--port", sim.path, str(ch), "--points",
                         "1000:0,2000:90", "--out", str(cal), "--dwell-s", "0", "--name", name)
        assert rc == 0, err
    loaded = load_calibrations(cal)
    assert sorted(loaded) == [0, 3] and loaded[3].name == "wrist"


def test_a_calibration_the_profile_refuses_is_not_written(sim, capsys, tmp_path) -> None:
    """The profile's own validation runs before the write: the open angle (−45° for the
    index) must stay inside the servo's calibrated range, so this calibration is refused."""
    profile = tmp_path / "heidari.toml"
    profile.write_text(PROFILE.read_text(encoding="utf-8"), encoding="utf-8")
    before = profile.read_bytes()
    rc, _, err = run(capsys, "calibrate", "--port", sim.path, "1", "--points",
                     "1200:-20,1800:20", "--out", str(profile), "--dwell-s", "0")
    assert rc == 2 and "open_angle_deg" in err and str(profile) in err
    assert profile.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["heidari.toml"]  # no temp file left


def run_usage(capsys, *argv):
    """Run a command that should stop at argument parsing; returns (status, stderr)."""
    try:
        rc = main(list(argv), prog="handctl servo")
    except SystemExit as exc:
        rc = exc.code
    return rc, capsys.readouterr().err


@pytest.mark.parametrize(("argv", "named"), [
    (["sweep", "0", "--from", "1000", "--to", "2000", "--step", "nan"], "--step"),
    (["sweep", "0", "--from", "1000", "--to", "2000", "--step", "-5"], "--step"),
    (["sweep", "0", "--from", "1000", "--to", "2000", "--dwell-s", "-1"], "--dwell-s"),
    (["sweep", "0", "--from", "1000", "--to", "2000", "--cycles", "0"], "--cycles"),
    (["sweep", "0", "--from", "inf", "--to", "2000"], "--from"),
    (["calibrate", "0", "--angles=x,y", "--out", "c.toml"], "--angles"),
    (["calibrate", "0", "--points", "1500:0", "--out", "c.toml"], "--points"),
    (["calibrate", "0", "--points", "a:b,c:d", "--out", "c.toml"], "--points"),
    (["calibrate", "0", "--points", "1000:0,2000:90", "--out", "/no/such/dir/c.toml"], "--out"),
    (["calibrate", "0", "--points", "1000:0,2000:90", "--out", "/tmp"], "--out"),
    (["set", "99", "1500"], "channel"),
    (["set", "0", "nan"], "value"),
    (["set", "0", "1500", "--speed", "20000"], "--speed"),
    (["set", "0", "1500", "--baud", "0"], "--baud"),
    (["get", "0", "--timeout-s", "0"], "--timeout-s"),
    (["get", "0", "--calibration", "/no/such/cal.toml"], "--calibration"),
])
def test_bad_input_is_one_line_naming_the_argument_exit_2(capsys, argv, named) -> None:
    action, rest = argv[0], argv[1:]
    rc, err = run_usage(capsys, action, "--port", "/dev/null-maestro", *rest)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert named in lines[0] and lines[0].startswith("handctl servo")


def test_channel_beyond_a_micro_maestro_is_named_not_blamed_on_the_baud(sim, capsys) -> None:
    """Issue 9 item 12: channel 7 of a 6-channel Maestro said 'check the baud rate'."""
    rc, out, err = run(capsys, "set", "--port", sim.path, "7", "1500")
    assert rc == 1 and out == ""
    assert "channel 7" in err and "does not have" in err and "baud" not in err
    assert len(err.strip().splitlines()) == 1
    rc, _, err = run(capsys, "get", "--port", sim.path, "7")
    assert rc == 1 and "no channel 7" in err and "baud" not in err
    sent = sim.firmware.commands_received
    rc, _, err = run(capsys, "set", "--port", sim.path, "--channels", "6", "7", "1500")
    assert rc == 2 and "channel 7 does not exist on this 6-channel Maestro" in err
    assert sim.firmware.commands_received == sent  # refused before anything was sent


def test_get_and_errors_as_json(sim, capsys, tmp_path) -> None:
    cal = tmp_path / "c.toml"
    cal.write_text("[[servo]]\nchannel = 2\nname = \"wrist\"\npoints = [[1000, -45], [2000, 45]]\n")
    assert run(capsys, "set", "--port", sim.path, "2", "1600")[0] == 0
    rc, out, _ = run(capsys, "get", "--port", sim.path, "--calibration", str(cal), "2", "3",
                     "--json")
    assert rc == 0
    doc = json.loads(out)
    assert doc["channels"][0] == {"channel": 2, "off": False, "output_pulse_us": 1600.0,
                                  "angle_deg_by_calibration": pytest.approx(9.0),
                                  "name": "wrist"}
    assert doc["channels"][1]["off"] is True and doc["moving"] is False
    assert doc["errors"]["bits"] == 0 and "no shaft position" in doc["note"]
    sim.firmware.raise_error(0x10)
    rc, out, _ = run(capsys, "errors", "--port", sim.path, "--json")
    assert rc == 1
    assert json.loads(out)["names"] == ["serial_protocol"]
