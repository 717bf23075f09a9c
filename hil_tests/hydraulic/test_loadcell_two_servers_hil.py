"""Issue 9 item 9 through the real transports: the load cell is one device behind its
Modbus TCP and Modbus RTU servers, and handctl's driver (TCP) sees what an RTU client
did and the other way round. Before the fix each server had its own device: a tare over
RTU left the command register at 2 forever and the TCP side never saw it.

Simulator only: a real transmitter has one interface or the other.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest

from firmware_sim.devices.loadcell import SimulatedLoadCell
from handctl.drivers.loadcell import LoadCell
from protocols.hydraulic.loadcell_map import DEFAULT_MAP, TARE, unpack_float32

BAUD = 115200


@pytest.fixture
def two_servers(hil_target: Any) -> Iterator[tuple[list[float], LoadCell, Any]]:
    """The simulated transmitter, handctl's LoadCell on its TCP server and a pymodbus RTU
    client on its pty; the first item is the force the bar applies, N."""
    if hil_target.is_real("modbus"):
        pytest.skip("needs the simulator: one device behind two servers")
    from pymodbus import FramerType
    from pymodbus.client import ModbusSerialClient

    force = [3.0]
    sim = SimulatedLoadCell(lambda: force[0], noise_n=0.0, rtu_baud=BAUD)
    rtu = ModbusSerialClient(sim.rtu_path, framer=FramerType.RTU, baudrate=BAUD, timeout=1.0,
                             retries=0)
    try:
        assert rtu.connect()
        with LoadCell(f"tcp://127.0.0.1:{sim.port}") as cell:
            time.sleep(0.2)  # a few ADC samples
            yield force, cell, rtu
    finally:
        rtu.close()
        sim.close()


def _net_over_rtu(rtu: Any) -> float:
    spec = DEFAULT_MAP.input_registers["net_force_n"]
    regs = rtu.read_input_registers(spec.address, count=spec.count, device_id=1).registers
    return unpack_float32(regs, DEFAULT_MAP.word_order)


def test_a_tare_over_rtu_is_seen_by_the_driver_over_tcp(two_servers) -> None:
    _, cell, rtu = two_servers
    assert cell.read().net_force_n == pytest.approx(3.0, abs=0.05)
    command = DEFAULT_MAP.holding_registers["command"].address
    assert not rtu.write_register(command, TARE, device_id=1).isError()
    deadline = time.monotonic() + 2.0
    while rtu.read_holding_registers(command, count=1, device_id=1).registers != [0]:
        assert time.monotonic() < deadline, "the tare over RTU was never executed"
        time.sleep(0.01)
    sample = cell.read()
    assert sample.net_force_n == pytest.approx(0.0, abs=0.05)
    assert sample.gross_force_n == pytest.approx(3.0, abs=0.05)


def test_a_tare_by_the_driver_over_tcp_is_seen_over_rtu(two_servers) -> None:
    force, cell, rtu = two_servers
    force[0] = 5.0
    time.sleep(0.2)
    assert _net_over_rtu(rtu) == pytest.approx(5.0, abs=0.05)
    cell.tare()  # writes the command over TCP and waits until it reads back 0
    assert _net_over_rtu(rtu) == pytest.approx(0.0, abs=0.05)
    assert cell.read().net_force_n == pytest.approx(0.0, abs=0.05)
