"""The TUM hydraulic hand (seeds/004 §6.3) as one :class:`~handctl.hands.base.Hand`.

Four fingers × three hydraulic drives on one CAN bus (``configs/tum.toml``,
validated by :mod:`handctl.hands.tum_profile`): joints ``f{k}_basic_1``,
``f{k}_basic_2``, ``f{k}_middle`` (k = 1..4), each the finger piston x_F (m)
with the finger force F_K (N) as effort, both the drive's oil-model
estimates (seed 004 eq. 6.4; :class:`~handctl.drivers.hydraulic_actuators.HydraulicActuators`).

:func:`build` opens the CAN bus and returns a :class:`TumHand`, whose
:meth:`~TumHand.estimate` regroups the drives per finger (piston positions
and forces, the finger's largest force, the station pressures);
:meth:`~TumHand.fingertips_mm` gives each fingertip's position from the
linkage (:class:`TumModel`) on request. The load cell
(``[bus.loadcell]``) is a calibration instrument, not part of the hand's
control: :meth:`TumHand.open_loadcell` opens it on request.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from handctl.actuator import Sample
from handctl.drivers.hydraulic import DriveNetwork
from handctl.drivers.hydraulic_actuators import HydraulicActuators
from handctl.drivers.loadcell import DEFAULT_MAP, LoadCell
from handctl.hands.base import Hand, substitute
from handctl.hands.tum_model import CYLINDERS, DRIVES, FINGER_NAMES, TumModel
from handctl.hands.tum_profile import (
    CalibrationInfo,
    HardwareSettings,
    SensorSettings,
    TumProfile,
    TumProfileFile,
    load_profile,
    profile_from_data,
    validate,
)
from handctl.transports.can_bus import CanBus


class TumHand(Hand):
    """The TUM hand; ``model`` is its :class:`TumModel`."""

    name = "tum"
    model: TumModel

    #: where the load cell is (the endpoints given to build() or the profile's)
    loadcell_endpoint: str | None = None

    def open_loadcell(self) -> LoadCell:
        """The calibration load cell (ConfigError if the profile has none)."""
        profile = self.profile
        assert isinstance(profile, TumProfile)
        section = profile.loadcell
        endpoint = self.loadcell_endpoint or section.endpoint
        register_map = dataclasses.replace(DEFAULT_MAP, word_order=section.word_order)
        return LoadCell(endpoint, register_map=register_map, device_id=section.unit,
                        timeout_s=section.timeout_s)

    def _rows(self, sample: Sample) -> np.ndarray:
        if self._row_index is None:
            self._row_index = np.array([[sample.index(f"{f}_{c}") for c in CYLINDERS]
                                        for f in FINGER_NAMES])
        return self._row_index

    _row_index: np.ndarray | None = None

    def estimate(self, sample: Sample) -> dict[str, Any]:
        """The drives' oil-model estimates regrouped per finger (cheap: every cycle).

        Keys (rows f1..f4; columns basic_1, basic_2, middle; NaN where not
        measured): ``piston_position_mm`` (4 × 3, x_F), ``piston_force_n``
        (4 × 3, F_K), ``pressure_bar`` (4 × 3, station), ``finger_force_n``
        (4,: each finger's largest F_K, what its contact test uses). The
        fingertips need the linkage solved per finger (~0.3 ms each): ask
        :meth:`fingertips_mm` when they are wanted.
        """
        rows = self._rows(sample)
        position = sample.position[rows]
        force = sample.effort[rows]
        pressure = sample.extra.get("pressure_bar", np.full(len(sample.joints), np.nan))[rows]
        known = ~np.all(np.isnan(force), axis=1)
        finger_force = np.full(len(FINGER_NAMES), np.nan)
        if known.any():
            finger_force[known] = np.nanmax(force[known], axis=1)
        return {"piston_position_mm": position * 1e3, "piston_force_n": force,
                "pressure_bar": pressure, "finger_force_n": finger_force}

    def fingertips_mm(self, sample: Sample) -> tuple[np.ndarray, list[str]]:
        """Each fingertip (4 × 3, hand frame, mm) from its pistons by the finger's stroke
        kinematics, and per finger "" or why its tip is unknown (NaN row)."""
        tips, problems = self.model.fingertips(sample.position[self._rows(sample)])
        return tips * 1e3, problems


def build(profile: TumProfile, endpoints: Mapping[str, str] | None = None) -> TumHand:
    """Open the drives' CAN bus (the profile's endpoint, or ``endpoints[bus]``)."""
    bus = profile.can_bus
    endpoint = substitute(endpoints, bus, profile.can.endpoint)
    network = DriveNetwork(CanBus(endpoint, bitrate_bps=profile.can.bitrate_bps))
    try:
        drives = profile.make_drives(network)
        group = HydraulicActuators(network, drives, {n: profile.limits_for(n) for n in drives},
                                   name=bus, safe_state=profile.safe_state,
                                   force_gain_m_s_per_n=profile.control.force_gain_m_s_per_n,
                                   position_gain_per_s=profile.control.position_gain_per_s)
        # the daemon's loop samples the streamed drives: the newest estimate, no wait
        group.wait_for_new = False
    except BaseException:
        network.close()
        raise
    hand = TumHand({bus: group}, loop_rate_hz=profile.loop_rate_hz,
                   safe_state=profile.safe_state, profile=profile, model=profile.model,
                   endpoints={bus: endpoint})
    if profile.loadcell_bus is not None:  # not opened here: calibration only
        hand.loadcell_endpoint = substitute(endpoints, profile.loadcell_bus,
                                            profile.loadcell.endpoint)
    return hand


__all__ = ["DRIVES", "CalibrationInfo", "HardwareSettings", "SensorSettings", "TumHand",
           "TumProfile", "TumProfileFile", "build", "load_profile", "profile_from_data",
           "validate"]
