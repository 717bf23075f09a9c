"""The hydraulic simulator's backdoor: ground truth and fault injection as Backdoor operations.

:func:`station_backdoor` gives a :class:`firmware_sim.backdoor.Backdoor` over a
:class:`~firmware_sim.devices.hydraulic.station.HydraulicStation` (and the
slcan adapter, if any). Tests call it in-process (``door.call("truth",
node=1)``); ``python -m firmware_sim hydraulic`` serves the same operations on
its owner-only Unix socket (``"backdoor": "unix:..."`` on the READY line; JSON
lines, protocol in :mod:`firmware_sim.backdoor`). Operations:

* ``truth`` ``{node}`` -> ``{"truth": {x_a_m, pressure_bar, finger_pressure_bar, x_f_m,
  bar_force_n, stuck, ..., "state": "enabled", "bar_position_m"}}``
* ``set_bar`` ``{node, position_m (null removes it), stiffness_n_per_m?}`` — the
  operator's "move the bar" step of a calibration at several bar positions;
* ``faults`` ``{node, drop_status?, stale?, drop_reference?, noise_bar?}``;
* ``loadcell`` ``{dead?, exception_code? (null clears), over_range?, adc_error?}``;
* ``nodes`` -> ids and states of all drives, with each node's watchdog and restarts;
* ``bus`` -> the slcan adapter's counters (frames to/from the host, frames lost
  and why, host backlog): what a real adapter's overrun flag summarises.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from firmware_sim.backdoor import Backdoor, BackdoorError, flag, integer, number
from firmware_sim.devices.hydraulic.node import SimulatedDriveNode
from firmware_sim.devices.hydraulic.station import HydraulicStation
from firmware_sim.devices.loadcell.faults import VALID_EXCEPTION_CODES
from firmware_sim.transports.slcan_pty import SlcanPtyAdapter


def station_backdoor(station: HydraulicStation,
                     adapter: SlcanPtyAdapter | None = None) -> Backdoor:
    """The backdoor operations of ``station`` (see the module docstring)."""

    def node_of(request: dict[str, Any]) -> SimulatedDriveNode:
        return station.nodes[integer(request, "node", allowed=station.nodes)]

    def truth(request: dict[str, Any]) -> dict[str, Any]:
        """Ground truth of one drive's plant and its node state."""
        node = node_of(request)
        with node._lock:
            data = dataclasses.asdict(node.plant.truth())
            data["state"] = node.state.name.lower()
            data["bar_position_m"] = node.plant.bar_position_m
        return {"truth": data}

    def set_bar(request: dict[str, Any]) -> dict[str, Any]:
        """Move (position_m) or remove (null) the bending bar of one drive."""
        node = node_of(request)
        position = request.get("position_m")
        if position is not None:
            position = number(request, "position_m")
        stiffness = (number(request, "stiffness_n_per_m", minimum=1e-9)
                     if request.get("stiffness_n_per_m") is not None else None)
        with node._lock:
            node.plant.set_contact(position, stiffness)
        return {}

    def faults(request: dict[str, Any]) -> dict[str, Any]:
        """Switch one node's faults (drop_status, stale, drop_reference, noise_bar)."""
        node = node_of(request)
        with node._lock:
            for key in SimulatedDriveNode.FAULT_KEYS:
                if key in request:
                    setattr(node, key, flag(request, key))
            if "noise_bar" in request:
                node.plant.pressure_noise_bar = number(request, "noise_bar", minimum=0.0)
        return {}

    def loadcell(request: dict[str, Any]) -> dict[str, Any]:
        """Switch the load cell's faults (dead, exception_code, over_range, adc_error)."""
        if station.loadcell is None:
            raise BackdoorError("this simulator has no load cell (--bar-drive 0)")
        state = station.loadcell.faults
        if "exception_code" in request:
            code = request["exception_code"]
            state.exception_code = (None if code is None else
                                    integer(request, "exception_code", VALID_EXCEPTION_CODES))
        for key in ("dead", "over_range", "adc_error"):
            if key in request:
                setattr(state, key, flag(request, key))
        return {"faults": dataclasses.asdict(state)}

    def nodes(request: dict[str, Any]) -> dict[str, Any]:
        """Every drive's state, command watchdog (s, null = off) and firmware restarts."""
        return {"nodes": {str(i): n.state.name.lower() for i, n in station.nodes.items()},
                "watchdog_s": {str(i): n.command_timeout_s for i, n in station.nodes.items()},
                "restarts": {str(i): n.restarts for i, n in station.nodes.items()}}

    def bus(request: dict[str, Any]) -> dict[str, Any]:
        """The slcan adapter's counters (frames lost, host backlog), if the bus is slcan."""
        if adapter is None:
            raise BackdoorError("the drives are not behind an slcan adapter")
        return {"adapter": adapter.stats(), "overruns_of_group": station.group.overruns}

    return Backdoor({"truth": truth, "set_bar": set_bar, "faults": faults,
                     "loadcell": loadcell, "nodes": nodes, "bus": bus})
