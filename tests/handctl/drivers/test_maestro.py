"""Maestro driver against the simulated Maestro on a pseudo-terminal."""

from __future__ import annotations

import pytest

from firmware_sim.clock import SteppedClock
from firmware_sim.devices.maestro import ChannelSettings, SimulatedMaestro
from handctl.drivers.maestro import (
    CalibrationMissing,
    Maestro,
    MaestroTimeout,
    acceleration_units,
    speed_units,
)
from handctl.drivers.maestro_calibration import ServoCalibration
from handctl.errors import ConfigError, LimitError, PortNotFoundError
from protocols.servo_pwm.maestro import speed_to_us_per_s

WIDE = ChannelSettings().with_limits_us(500, 2500)
T = 1.0  # reply timeout, s: generous, the simulator shares two loaded cores
CAL = {0: ServoCalibration.from_points("1000:-45,1500:0,2000:45", name="thumb"),
       1: ServoCalibration.from_points("1100:40,1500:0,1900:-40", name="index")}


@pytest.fixture
def sim():
    with SimulatedMaestro(wire_timing=False, clock=SteppedClock(), channel_settings=WIDE) as m:
        yield m


@pytest.mark.parametrize(("protocol", "crc"), [("pololu", False), ("compact", False),
                                               ("pololu", True), ("compact", True)])
def test_target_round_trip_in_every_framing(protocol, crc) -> None:
    with SimulatedMaestro(wire_timing=False, clock=SteppedClock(), channel_settings=WIDE,
                          crc=crc) as sim, \
            Maestro(sim.path, timeout_s=T, protocol=protocol, crc=crc) as maestro:
        maestro.set_target_us(3, 1234.5)
        assert maestro.get_position_us(3) == 1234.5
        assert not maestro.get_errors()


def test_calibrated_channels_accept_only_their_pulse_range(sim) -> None:
    """The driver is a pulse controller: a calibration bounds the pulses (angles: the
    adapter, tests/handctl/drivers/test_maestro_actuators.py)."""
    with Maestro(sim.path, timeout_s=T, calibration=CAL) as maestro:
        maestro.set_target_us(0, 1500 + 30 * 500 / 45)
        maestro.set_target_us(1, 1500 - 30 * 10)
        assert maestro.get_position_us(0) == pytest.approx(1500 + 30 * 500 / 45, abs=0.25)
        assert maestro.get_position_us(1) == pytest.approx(1500 - 30 * 10, abs=0.25)
        assert maestro.calibration_for(0).pulse_to_angle_deg(
            maestro.get_position_us(0)) == pytest.approx(30.0, abs=0.03)


def test_out_of_range_commands_are_refused_and_never_sent(sim) -> None:
    with Maestro(sim.path, timeout_s=T, calibration=CAL, channels=6) as maestro:
        maestro.set_target_us(0, 1500)
        maestro.get_errors()
        sent = sim.firmware.commands_received
        with pytest.raises(LimitError, match=r"channel 0 \(thumb\): pulse 2100 µs outside"):
            maestro.set_target_us(0, 2100)
        with pytest.raises(LimitError, match="channel 6 does not exist on this 6-channel"):
            maestro.set_target_us(6, 1500)
        with pytest.raises(LimitError):  # one bad target refuses the whole group
            maestro.set_targets_us(0, [1500, 2500])
        with pytest.raises(LimitError, match="speed"):
            maestro.set_speed(0, 20000)
        with pytest.raises(CalibrationMissing, match="channel 2 has no calibration"):
            maestro.calibration_for(2)
        assert sim.firmware.commands_received == sent
        assert maestro.get_position_us(0) == 1500


def test_group_targets_single_write_or_set_multiple() -> None:
    with SimulatedMaestro(channels=12, wire_timing=False, clock=SteppedClock(),
                          channel_settings=WIDE) as sim:
        for multi in (False, True):
            with Maestro(sim.path, timeout_s=T, multi_target=multi) as maestro:
                maestro.set_targets_us(4, [1000, 1100, 0])
                assert [maestro.get_position_us(c) for c in (4, 5, 6)] == [1000, 1100, 0]
                assert not maestro.get_errors()


def test_speed_ramp_and_moving_state(sim) -> None:
    with Maestro(sim.path, timeout_s=T) as maestro:
        maestro.set_target_us(0, 1500)
        maestro.set_speed(0, speed_units(100.0))
        maestro.set_target_us(0, 1700)
        assert maestro.is_moving()
        sim.clock.advance(1.0)
        assert maestro.get_position_us(0) == pytest.approx(1500 + speed_to_us_per_s(4) * 1.0,
                                                           abs=0.5)
        sim.clock.advance(1.5)
        assert maestro.get_position_us(0) == 1700 and not maestro.is_moving()
        # Get Position is the output ramp, not the shaft: a stalled servo reports the same.
        sim.servos[0].load_torque_fn = lambda a, v: -5.0
        maestro.set_target_us(0, 2000)
        maestro.get_errors()  # a reply means the Maestro has taken the command
        sim.clock.advance(4.0)
        assert maestro.get_position_us(0) == 2000
        assert sim.servo(0).shaft_angle_rad < 0.5


def test_units_helpers() -> None:
    assert speed_units(100) == 4 and acceleration_units(312.5) == 1


def test_errors_are_decoded_and_cleared(sim) -> None:
    with Maestro(sim.path, timeout_s=T) as maestro:
        maestro.send_raw(bytes.fromhex("84 00"))  # unfinished Set Target ...
        errors = maestro.get_errors()  # ... interrupted by Get Errors
        assert errors.names == ["serial_protocol"]
        assert "protocol error" in str(errors)
        assert not maestro.get_errors()


def test_silent_controller_gives_a_timeout_with_hints() -> None:
    with SimulatedMaestro(wire_timing=False, clock=SteppedClock(), faults="mute") as sim, \
            Maestro(sim.path, timeout_s=0.05) as maestro, \
            pytest.raises(MaestroTimeout, match=r"no complete reply to Get Errors.*device number"):
        maestro.get_errors()


def test_wrong_device_number_is_ignored_by_the_controller(sim) -> None:
    with Maestro(sim.path, device_number=13, timeout_s=0.05) as maestro, \
            pytest.raises(MaestroTimeout):
        maestro.get_position_us(0)


def test_missing_port() -> None:
    with pytest.raises(PortNotFoundError, match="/dev/nonexistent-maestro"):
        Maestro("/dev/nonexistent-maestro")


def test_wire_timing_at_9600_baud() -> None:
    with SimulatedMaestro(wire_timing=True, clock=SteppedClock(), channel_settings=WIDE) as sim, \
            Maestro(sim.path, timeout_s=T) as maestro:
        maestro.set_target_us(0, 1600)
        assert maestro.get_position_us(0) == 1600


def test_detect_baud_mode_needs_the_0xaa_byte() -> None:
    with SimulatedMaestro(wire_timing=False, clock=SteppedClock(), serial_mode="uart_detect_baud",
                          baud=38400) as sim:
        # Compact Get Errors (A1) before the baud-detection byte: ignored.
        with Maestro(sim.path, baud=38400, protocol="compact", timeout_s=0.05) as silent, \
                pytest.raises(MaestroTimeout):
            silent.get_errors()
        with Maestro(sim.path, baud=38400, protocol="compact", timeout_s=T,
                     detect_baud=True) as maestro:
            maestro.set_target_us(0, 1500)
            assert maestro.get_position_us(0) == 1500
            assert not maestro.get_errors()


def test_detect_baud_first_pololu_command_is_not_lost() -> None:
    """A Pololu-protocol packet starts with 0xAA, which also sets the baud (0J40/5.c)."""
    with SimulatedMaestro(wire_timing=True, clock=SteppedClock(), serial_mode="uart_detect_baud",
                          baud=9600, channel_settings=WIDE) as sim, \
            Maestro(sim.path, baud=19200, timeout_s=T) as maestro:
        maestro.set_target_us(0, 1234)  # the very first bytes on the line
        assert maestro.get_position_us(0) == 1234
        assert not maestro.get_errors()


def test_crc_mismatch_is_named_in_the_timeout() -> None:
    with SimulatedMaestro(wire_timing=False, clock=SteppedClock(), crc=True) as sim, \
            Maestro(sim.path, timeout_s=0.05) as maestro, \
            pytest.raises(MaestroTimeout, match=r"CRC \(off\)"):
        maestro.get_errors()


def test_open_from_a_hand_profile(sim, tmp_path) -> None:
    profile = tmp_path / "hand.toml"
    head = 'name = "x"\n[bus.m]\nkind = "maestro"\n'
    joint = ('[joint.thumb]\nbus = "m"\nchannel = 0\nmodel = "MG995"\n'
             'points = [[1000, -45], [2000, 45]]\n')
    profile.write_text(f'{head}endpoint = "{sim.path}"\nbaud = 9600\ndevice_number = 12\n'
                       f'channels = 6\n{joint}')
    with Maestro.from_profile(profile, timeout_s=T) as maestro:
        assert maestro.channels == 6
        maestro.set_target_us(0, 1600)
        assert maestro.get_position_us(0) == 1600
        with pytest.raises(LimitError, match="calibrated range"):
            maestro.set_target_us(0, 2100)
    bus = f'{head}endpoint = "/dev/ttyUSB9"\n'
    for body, key in ((f'{bus}baud = "fast"\n{joint}', "bus.m.baud"),
                      (f'{bus}channels = 7\n{joint}', "bus.m.channels"),
                      (f'{bus}colour = 1\n{joint}', "bus.m.colour"),
                      (bus + joint.replace("channel = 0", "channel = 9"), "joint.thumb.channel")):
        profile.write_text(body)
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            Maestro.from_profile(profile, port=sim.path)


def test_the_shipped_profile_opens(sim) -> None:
    from pathlib import Path

    path = Path(__file__).resolve().parents[3] / "configs" / "heidari.toml"
    with Maestro.from_profile(path, port=sim.path, timeout_s=T) as maestro:
        assert maestro.channels == 6 and sorted(maestro.calibration) == [0, 1]
        assert not maestro.get_errors()


def test_a_third_party_style_client_works_unchanged(sim) -> None:
    # The way common Python Maestro clients talk (Pololu protocol built as a latin-1 string,
    # e.g. FRC4564/Maestro maestro.py): plain pyserial, no handctl code involved.
    import serial

    with serial.Serial(sim.path, 9600, timeout=1.0) as usb:
        header = chr(0xAA) + chr(0x0C)
        target = 6400
        usb.write(bytes(header + chr(0x04) + chr(1) + chr(target & 0x7F)
                        + chr((target >> 7) & 0x7F), "latin-1"))
        usb.write(bytes(header + chr(0x10) + chr(1), "latin-1"))
        lsb, msb = usb.read(2)
        assert (msb << 8) + lsb == target
        usb.write(bytes(header + chr(0x13), "latin-1"))
        assert usb.read(1) == b"\x00"
