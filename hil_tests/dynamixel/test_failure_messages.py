"""What a failure looks like to the user (issue 9 items 4 and 12): typed, naming the
servo that failed and the cause that is likely, never a wrong hint."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import replace

import pytest

from handctl.drivers.dynamixel import DynamixelTimeout, ReplyCutError, StatusError
from handctl.drivers.dynamixel.link import GAP_ALLOWANCE_S, GAP_CHARS
from handctl.errors import DeviceTimeout, LimitError
from protocols.dynamixel.control_table import ControlItem, ControlTable

from .conftest import DxlRig, sim_only


def _table_with_gap_item(table: ControlTable) -> ControlTable:
    """The servo's table plus an item at an address the servo does not define (14..15):
    every read of it is refused by the servo (Access Error) with no data."""
    gap = ControlItem(name="Gap", address=14, size=2, access="R", area="EEPROM",
                      default=None, minimum=None, maximum=None, unit="", scale=1.0,
                      signed=False)
    assert table.item_at(14) is None and table.item_at(15) is None
    return ControlTable(replace(table.model_info), [*table.items(), gap])


@pytest.mark.parametrize("fast", [False, True])
def test_sync_read_error_status_raises_naming_servo_and_error(dxl: DxlRig,
                                                              fast: bool) -> None:
    bus = dxl.driver
    table = _table_with_gap_item(bus.table(dxl.ids[0]))
    for i in dxl.ids:
        bus.tables[i] = table
    with pytest.raises(StatusError) as info:
        bus.sync_read(list(dxl.ids), "Gap", fast=fast)
    assert info.value.servo_id == dxl.ids[0]
    assert "Access Error" in str(info.value)
    assert f"servo {dxl.ids[0]}" in str(info.value)


# A real first servo of a cut fast reply sends LEN for every servo asked and its
# running CRC covers those bytes (e-manual "Fast Sync Read"); so does the simulator.
def test_fast_sync_read_with_a_silent_servo_names_it_and_keeps_the_others(
        make_dxl: Callable[..., DxlRig], hil_target: object) -> None:
    sim_only(hil_target)
    target = make_dxl(ids=(1, 2, 3), faults="mute=2", retries=0)
    bus = target.driver
    bus.tables[2] = bus.table(1)  # same model; servo 2 never answers PING either
    with pytest.raises(DynamixelTimeout) as info:
        bus.sync_read([1, 2, 3], "Present Position", fast=True)
    assert info.value.servo_id == 2
    assert list(info.value.partial) == [1]
    assert "servo 2" in str(info.value) and "[3]" in str(info.value)


def test_a_timeout_from_lost_bytes_does_not_blame_id_or_baud(
        make_dxl: Callable[..., DxlRig], hil_target: object) -> None:
    sim_only(hil_target)
    target = make_dxl(faults="drop=0.02,seed=3", retries=5)
    bus, servo_id = target.driver, target.ids[0]
    bus.table(servo_id)  # learn the model (retried)
    bus.retries = 0
    lossy: list[DynamixelTimeout] = []
    silent: list[DynamixelTimeout] = []
    for _ in range(400):
        try:
            bus.read(servo_id, "Present Position")
        except DynamixelTimeout as exc:
            (lossy if exc.received_bytes else silent).append(exc)
    assert lossy, "2 % dropped bytes must cost some replies a byte"
    for exc in lossy:
        assert "wrong ID" not in str(exc) and "baud" not in str(exc)
        assert "bytes lost" in str(exc)
    for exc in silent:  # every byte of the reply lost: silence, the usual hint stands
        assert "wrong ID" in str(exc)


def test_cli_names_the_recover_command_after_a_shutdown(
        make_dxl: Callable[..., DxlRig], hil_target: object) -> None:
    sim_only(hil_target)
    target = make_dxl(faults="overload=1")
    port = target.driver.port.port_name
    target.driver.close()  # the CLI opens the port itself
    result = subprocess.run(
        [sys.executable, "-m", "handctl.cli", "dxl", "write", "--port", port, "--baud",
         "1000000", "--host-latency-ms", "10", "1", "Torque Enable", "1", "--raw"],
        capture_output=True, text=True, timeout=60)
    assert result.returncode == 1, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert "overload" in lines[0] and "handctl dxl recover" in lines[0]
    assert "DynamixelBus.recover" not in lines[0]


def test_any_bus_timeout_is_caught_as_a_device_timeout(dxl: DxlRig) -> None:
    absent = max(dxl.ids) + 5
    dxl.driver.retries = 0
    with pytest.raises(DeviceTimeout) as info:  # the family's type, not Dynamixel's
        dxl.driver.ping(absent)
    assert info.value.unit == f"servo {absent}"
    assert info.value.device == f"Dynamixel bus {dxl.driver.port.port_name}"


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, 1e12])
def test_values_without_a_raw_form_are_refused_before_sending(dxl: DxlRig,
                                                              value: float) -> None:
    bus, servo_id = dxl.driver, dxl.ids[0]
    bus.table(servo_id)
    sent = bus.stats.transactions
    with pytest.raises(LimitError, match=f"servo {servo_id}"):
        bus.write_value(servo_id, "Goal Position", value)
    with pytest.raises(LimitError):
        bus.sync_write_values("Goal Position", {servo_id: value})
    assert bus.stats.transactions == sent


@pytest.mark.parametrize("how", ["read", "sync_read", "fast_sync_read", "group_reader"])
def test_a_reply_cut_mid_packet_fails_early_with_a_typed_timeout(
        make_dxl: Callable[..., DxlRig], hil_target: object, how: str) -> None:
    """A reply whose bytes stop mid-packet (the simulator's ``truncate`` fault: servo 2's
    status stops after its first half) fails after the inter-byte bound, a few character
    times plus the allowance, instead of at the end of the reply window: a ReplyCutError,
    still a DynamixelTimeout (retried like one), naming the servo and the bytes that came.

    The window is made long (host latency 0.2 s) so that an early end is unmistakable on
    a loaded machine; the bound asserted (half the window) is generous for that reason.
    """
    sim_only(hil_target)
    target = make_dxl(ids=(1, 2, 3), faults="truncate=2", retries=0, wire_timing=True,
                      host_latency_s=0.2)
    bus = target.driver
    bus.tables[2] = bus.table(1)  # same model; servo 2's PING is cut too
    reader = bus.group_reader([1, 2, 3], ["Present Position"], fast=True)
    t0 = time.monotonic()
    with pytest.raises(ReplyCutError) as info:
        if how == "read":
            bus.read(2, "Present Position")
        elif how == "group_reader":
            reader.read()
        else:
            bus.sync_read([1, 2, 3], "Present Position", fast=how == "fast_sync_read")
    elapsed = time.monotonic() - t0
    err = info.value
    assert isinstance(err, DynamixelTimeout) and isinstance(err, DeviceTimeout)
    assert err.servo_id == 2 and err.received_bytes > 0
    assert "cut off mid-packet" in str(err) and "servo 2" in str(err)
    assert "bytes lost" in str(err) and "wrong ID" not in str(err)
    assert err.gap_s == pytest.approx(GAP_CHARS * bus.port.byte_time_s + GAP_ALLOWANCE_S)
    assert err.window_s > 0.2 and elapsed < err.window_s / 2
    if how != "read":
        assert list(err.partial) == [1]  # servo 1's status arrived whole
    if how == "group_reader":
        assert reader.ok.tolist() == [True, False, False]
    assert bus.stats.cut_replies == 1
    target.sim.servos[2].truncates = False
    assert set(bus.sync_read([1, 2, 3], "Present Position")) == {1, 2, 3}


def test_on_a_lossy_line_a_byte_lost_mid_packet_costs_the_bound_not_the_window(
        make_dxl: Callable[..., DxlRig], hil_target: object) -> None:
    """2 % of reply bytes dropped: the reads that lose a byte inside a packet end on the
    inter-byte bound (ReplyCutError), each far sooner than the reply window (0.1 s here,
    long on purpose so the difference stands out on a loaded machine); a read whose loss
    leaves no packet under way (a header byte lost) still waits the window."""
    sim_only(hil_target)
    target = make_dxl(faults="drop=0.02,seed=5", retries=5, wire_timing=True,
                      host_latency_s=0.1)
    bus, servo_id = target.driver, target.ids[0]
    bus.table(servo_id)
    bus.retries = 0
    cut: list[float] = []
    for _ in range(150):
        t0 = time.monotonic()
        try:
            bus.read(servo_id, "Present Position")
        except ReplyCutError as exc:
            cut.append(time.monotonic() - t0)
            assert exc.window_s > 0.1
        except DynamixelTimeout:
            pass
    assert len(cut) >= 5, "2 % dropped bytes must cut some replies mid-packet"
    assert bus.stats.cut_replies == len(cut)
    # the bound (about 5 ms) plus the grace after the wire-time end and the resync
    # of the previous failure; a whole window would be 100 ms
    assert sorted(cut)[len(cut) // 2] < 0.05


@pytest.mark.parametrize("fault", ["truncate=2", "mute=2"])
def test_a_fast_read_ends_when_its_due_time_is_its_deadline(
        make_dxl: Callable[..., DxlRig], hil_target: object, fault: str) -> None:
    """On a loaded link the reply grace grows to the host latency, and with Return Delay
    Time 0 a fast read's due time then equals its deadline. The one-shot fast read used to
    tell "still before the deadline" by ``until == due``: with the two equal it never
    stopped, and the bus thread spun at a whole core, "still reading" (found on srrs's
    lossy bus under load). A reply cut or missing must still end, in a bounded time."""
    import threading

    sim_only(hil_target)
    target = make_dxl(ids=(1, 2, 3), faults=fault, retries=0, wire_timing=True,
                      host_latency_s=0.02)
    bus = target.driver
    bus.tables[2] = bus.table(1)  # same model (servo 2 does not answer whole)
    reader = bus.group_reader([1, 2, 3], ["Present Position"], fast=True)
    bus.link.lateness_s = 1.0  # a loaded link: the grace is the whole host latency
    outcome: list[BaseException | None] = []

    def read() -> None:
        try:
            reader.read()
            outcome.append(None)
        except BaseException as exc:  # the typed timeout expected
            outcome.append(exc)

    worker = threading.Thread(target=read, daemon=True)
    t0 = time.monotonic()
    worker.start()
    worker.join(10.0)
    assert not worker.is_alive(), "the fast read did not end (spinning on due == deadline)"
    assert isinstance(outcome[0], DynamixelTimeout), outcome
    assert time.monotonic() - t0 < 5.0  # the window is 20 ms; generous for a loaded machine
