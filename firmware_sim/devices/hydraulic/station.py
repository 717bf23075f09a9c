"""The TUM hand's base station as one simulated device: drive nodes, bending bar, load cell.

``N`` drive plants, each behind its drive-node firmware on one python-can bus
(node ids 1..N), one of them (``bar_drive``) pressing the bending bar whose
force a :class:`~firmware_sim.devices.loadcell.SimulatedLoadCell` measures on
Modbus TCP (and RTU on a pty, when asked). Time comes from one clock (real
time by default, or a :class:`~firmware_sim.clock.SteppedClock` shared by
every node and the load cell). The launcher (``python -m firmware_sim
hydraulic``) and the HIL rig build it the same way.

Faults: the station declares :data:`FAULT_KEYS` and parses its spec itself
(``firmware_sim.faults.parse_fault_spec``); a launcher passes the spec through:
``drop_status=NODE[+NODE]``, ``stale=NODE[+NODE]``, ``drop_reference=NODE[+NODE]``
(per node, see :class:`SimulatedDriveNode`), ``noise_bar=X`` (pressure-sensor
noise, bar), ``pressure_offset_bar=X`` (sensor zero offset, all drives),
``loadcell_dead``, ``loadcell_exception=CODE``, ``loadcell_over_range``,
``loadcell_adc_error``, ``loadcell_noise_n=X``, ``seed=N``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping
from typing import Any

import can

from firmware_sim.clock import Clock, resolve_clock
from firmware_sim.devices.hydraulic.node import DriveNodeGroup, SimulatedDriveNode
from firmware_sim.devices.hydraulic.params import PlantParams
from firmware_sim.devices.hydraulic.plant import DrivePlant
from firmware_sim.devices.loadcell import LoadCellFaults, SimulatedLoadCell
from firmware_sim.faults import FaultSpecError, parse_fault_spec

#: Fault keys of the station (all drives and the load cell).
FAULT_KEYS: dict[str, type] = {
    "drop_status": list,
    "stale": list,
    "drop_reference": list,
    "noise_bar": float,
    "pressure_offset_bar": float,
    "loadcell_dead": bool,
    "loadcell_exception": int,
    "loadcell_over_range": bool,
    "loadcell_adc_error": bool,
    "loadcell_noise_n": float,
    "seed": int,
}


def _node_set(value: Any, n_drives: int, key: str) -> set[int]:
    nodes = set(value or [])
    bad = sorted(i for i in nodes if not 1 <= i <= n_drives)
    if bad:
        raise FaultSpecError(f"fault {key!r} names drive(s) {bad}; drives are 1..{n_drives}")
    return nodes


class HydraulicStation:
    """Drive nodes 1..``drives`` on ``bus``, the bending bar on ``bar_drive``, the load cell.

    ``references``: the drives that send ReferencePosition (default: the bar
    drive). ``loadcell``: serve the load cell also with no bar drive (it then
    weighs an unloaded bar, 0 N plus noise: a hand whose drives all press
    fingers). ``command_timeout_s``: each node's watchdog (None = off; the host
    may change it over CAN with DriveConfig). ``faults``: a spec string or a
    parsed mapping of :data:`FAULT_KEYS`.
    """

    FAULT_KEYS = FAULT_KEYS

    def __init__(self, bus: can.BusABC, *, drives: int = 12, rate_hz: float = 200.0,
                 params: PlantParams | None = None, bar_drive: int = 1,
                 references: set[int] | None = None, command_timeout_s: float | None = 0.5,
                 clock: Clock | None = None, faults: str | Mapping[str, Any] | None = None,
                 loadcell_port: int = 0, loadcell_rtu_baud: int | None = None,
                 word_order: str | None = None, loadcell: bool = False) -> None:
        if not 1 <= drives <= 127:
            raise ValueError(f"drives must be 1..127, got {drives}")
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        if not 0 <= bar_drive <= drives:
            raise ValueError(f"bar drive must be 0..{drives}, got {bar_drive}")
        spec = (parse_fault_spec(faults, FAULT_KEYS) if faults is None or isinstance(faults, str)
                else dict(faults))
        drop = _node_set(spec.get("drop_status"), drives, "drop_status")
        stale = _node_set(spec.get("stale"), drives, "stale")
        drop_ref = _node_set(spec.get("drop_reference"), drives, "drop_reference")
        seed = spec.get("seed")
        lc_faults = LoadCellFaults(dead=spec.get("loadcell_dead", False),
                                   exception_code=spec.get("loadcell_exception"),
                                   over_range=spec.get("loadcell_over_range", False),
                                   adc_error=spec.get("loadcell_adc_error", False))
        params = params or PlantParams.default()
        changes: dict[str, Any] = {}
        if "noise_bar" in spec:
            changes["pressure_noise_bar"] = spec["noise_bar"]
        if "pressure_offset_bar" in spec:
            changes["pressure_offset_bar"] = spec["pressure_offset_bar"]
        params = params.replace(**changes)
        if references is None:
            references = {bar_drive} if bar_drive else set()
        self.bus = bus
        self.clock = resolve_clock(clock)
        self.bar_drive = bar_drive
        self.plants: dict[int, DrivePlant] = {}
        self.nodes: dict[int, SimulatedDriveNode] = {}
        for node_id in range(1, drives + 1):
            node_params = params if node_id == bar_drive else params.replace(
                contact_position_m=None)  # only the bar drive touches something
            plant = DrivePlant(node_params, seed=None if seed is None else seed * 1000 + node_id)
            self.plants[node_id] = plant
            self.nodes[node_id] = SimulatedDriveNode(
                bus, node_id, plant, rate_hz, clock=self.clock,
                command_timeout_s=command_timeout_s, send_reference=node_id in references,
                faults={"drop_status": node_id in drop, "stale": node_id in stale,
                        "drop_reference": node_id in drop_ref})
        self.group = DriveNodeGroup(bus, list(self.nodes.values()))
        self.loadcell: SimulatedLoadCell | None = None
        if bar_drive or loadcell:
            bar_plant = self.plants[bar_drive] if bar_drive else None
            self.loadcell = SimulatedLoadCell(
                lambda: bar_plant.bar_force_n if bar_plant is not None else 0.0,
                port=loadcell_port,
                word_order=word_order,  # type: ignore[arg-type]
                faults=lc_faults, noise_n=spec.get("loadcell_noise_n", 0.02), seed=seed,
                clock=self.clock, rtu_baud=loadcell_rtu_baud)

    def start(self) -> None:
        """Start the real-time runner (nothing to start on a stepped clock)."""
        self.group.start()

    def close(self) -> None:
        """Stop the nodes and the load cell (the bus belongs to the caller)."""
        self.group.close()
        if self.loadcell is not None:
            with contextlib.suppress(Exception):
                self.loadcell.close()
