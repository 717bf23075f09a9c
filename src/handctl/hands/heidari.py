"""The Heidari two-finger compliant tendon gripper (seeds/001) on a Pololu Maestro.

Two MG995 servos (thumb, index) wind one tendon each on a 3.5 mm-radius
pulley. A hobby servo reports nothing, and the Maestro's "position" is the
pulse it sends, never the shaft angle (reference/servo_pwm.md §3), so every
grasp here is **open loop: no position or force feedback**. The result object
and the log say so; what the fingers did can only be *predicted*
(:func:`predict_grasp`) or, in the simulator, read through its backdoor.

* :func:`load_profile` validates ``configs/heidari.toml`` (ConfigError naming
  file, key and why; :mod:`handctl.hands.heidari_profile`) and builds the
  :class:`GripperModel`;
* :func:`build` opens the Maestro and returns a :class:`HeidariGripper`, the
  :class:`~handctl.hands.base.Hand` the supervisor and daemon use: joints
  ``thumb`` and ``index`` are the servos' shaft angles (rad, the calibrated
  ±45°), with **no feedback** (``HandState.feedback`` is False, positions are
  NaN); its estimate carries only what was *commanded*;
* :class:`HeidariHand` turns tendon excursion into servo angle and pulse
  (per-servo calibration) and runs :meth:`HeidariHand.open_loop_grasp`:
  close to an excursion at a commanded tendon speed, hold, release (a
  scripted grasp straight on a Maestro driver);
* :func:`grasp_range` (seed §III max(x_c/l), two named scenarios) comes from
  :mod:`handctl.hands.heidari_range`, :func:`predict_grasp` from
  :mod:`handctl.hands.heidari_model`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from handctl.actuator import Sample
from handctl.drivers.maestro import Maestro
from handctl.drivers.maestro_actuators import MaestroActuators
from handctl.errors import LimitError
from handctl.hands.base import Hand, substitute
from handctl.hands.heidari_model import (
    SEED_LINK_M,
    FingerDrive,
    GraspPrediction,
    GripperModel,
    predict_grasp,
)
from handctl.hands.heidari_profile import JOINTS, HeidariProfile, load_profile, profile_from_data
from handctl.hands.heidari_profile import check_heidari_text as check_profile_text
from handctl.hands.heidari_range import Scenario
from handctl.hands.heidari_range import grasp_range as _grasp_range

__all__ = ["JOINTS", "GraspPrediction", "GripperModel", "HeidariGripper", "HeidariHand",
           "HeidariProfile", "OpenLoopGraspResult", "build", "check_profile_text", "grasp_range",
           "load_profile", "predict_grasp", "profile_from_data"]

log = logging.getLogger(__name__)

OPEN_LOOP_NOTE = "open loop: no position or force feedback"
#: Maestro speed unit: 0.25 µs per 10 ms (reference servo_pwm.md §2.1) = 25 µs/s
_SPEED_UNIT_US_PER_S = 25.0
#: TendonFinger field -> profile key (SI inside, mm and degrees in the file)
_TOML_KEYS = {"link_lengths_m": "link_lengths_mm", "rest_angles_rad": "rest_angles_deg",
              "stiffness_nm_per_rad": "stiffness_nmm_per_rad", "moment_arms_m": "moment_arms_mm",
              "joint_max_rad": "joint_max_deg"}


#: the profile shipped with the repository (``configs/heidari.toml``)
DEFAULT_PROFILE = Path(__file__).resolve().parents[3] / "configs" / "heidari.toml"


def grasp_range(model: GripperModel | None = None, radius_m: float | None = None, *,
                scenario: Scenario = "advance", side: int = 1, step: float = 0.01,
                limit: float = 2.5) -> float:
    """Successful grasp range max(x_c/l) of seeds/001 §III (see ``heidari_range``).

    Defaults: the shipped profile's model, r/l = 0.5 (r = 28.1 mm), the seed's
    advancing-hand scenario (``"close"``: handctl's closing-at-first-touch
    one), the object offset towards the index (``side`` = +1) or the thumb
    (−1). Returns −1.0 if the centred object already fails.
    """
    m = load_profile(DEFAULT_PROFILE).model if model is None else model
    r = 0.5 * SEED_LINK_M if radius_m is None else radius_m
    return _grasp_range(m, r, scenario, side=side, step=step, limit=limit).max_xc_over_l


# -- the hand ------------------------------------------------------------------------
class MaestroDriver(Protocol):
    """The part of :class:`handctl.drivers.maestro.Maestro` this hand uses."""

    def set_target_us(self, channel: int, pulse_us: float) -> None: ...
    def set_speed(self, channel: int, units: int) -> None: ...
    def set_acceleration(self, channel: int, units: int) -> None: ...
    def get_position_us(self, channel: int) -> float: ...
    def get_errors(self) -> Any: ...


@dataclass(frozen=True)
class OpenLoopGraspResult:
    """What an open-loop grasp *commanded* (nothing here was measured)."""

    open_loop: bool
    feedback: str
    excursion_mm: float
    speed_mm_s: float
    pulses_us: dict[str, float]
    open_pulses_us: dict[str, float]
    maestro_speed: dict[str, int]
    close_duration_s: float  # until the Maestro's output pulses reached the targets
    hold_s: float
    maestro_errors: str
    prediction: GraspPrediction | None

    def summary(self) -> str:
        """One line for a log or a terminal."""
        pred = ""
        if self.prediction is not None:
            pred = (f"; model predicts {'an enclosing' if self.prediction.encloses else 'NO'} "
                    f"grasp (free arc {self.prediction.max_gap_deg:.0f}°)")
        return (f"{self.feedback}: commanded tendon excursion {self.excursion_mm:.2f} mm at "
                f"{self.speed_mm_s:g} mm/s ({self.close_duration_s:.2f} s), held "
                f"{self.hold_s:g} s; Maestro: {self.maestro_errors}{pred}")


class HeidariHand:
    """Open-loop control of the gripper through a Maestro driver."""

    def __init__(self, driver: MaestroDriver, profile: HeidariProfile,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.driver = driver
        self.profile = profile
        self._sleep = sleep

    def _drive(self, finger: str) -> FingerDrive:
        m = self.profile.model
        return m.thumb_drive if finger == "thumb" else m.index_drive

    def excursion_to_angle_deg(self, finger: str, excursion_mm: float) -> float:
        """Servo shaft angle that winds ``excursion_mm`` of tendon (0 = open), degrees."""
        return self._drive(finger).angle_deg(excursion_mm / 1e3, self.profile.model.pulley_radius_m)

    def angle_to_excursion_mm(self, finger: str, angle_deg: float) -> float:
        """Tendon wound at a servo angle, mm (negative = paid out past open)."""
        return self._drive(finger).wound_m(angle_deg, self.profile.model.pulley_radius_m) * 1e3

    def excursion_to_pulse_us(self, finger: str, excursion_mm: float) -> float:
        """Pulse width for an excursion by the servo's calibration; LimitError outside it."""
        angle = self.excursion_to_angle_deg(finger, excursion_mm)
        cal = self.profile.calibrations[finger]
        try:
            return cal.angle_to_pulse_us(angle, where=f"{finger} servo")
        except LimitError as exc:
            lo, hi = sorted(self.angle_to_excursion_mm(finger, a)
                            for a in (cal.min_angle_deg, cal.max_angle_deg))
            raise LimitError(f"{finger}: tendon excursion {excursion_mm:g} mm needs servo angle "
                             f"{angle:.1f}°; reachable excursions are {max(lo, 0.0):.2f}-"
                             f"{hi:.2f} mm ({exc})") from None

    def maestro_speed(self, finger: str, speed_mm_s: float) -> int:
        """Maestro speed setting (0.25 µs / 10 ms units) for a tendon speed in mm/s."""
        if not speed_mm_s > 0:
            raise LimitError(f"tendon speed must be > 0 mm/s, got {speed_mm_s}")
        pulse_a = self.excursion_to_pulse_us(finger, 0.0)
        pulse_b = self.excursion_to_pulse_us(finger, 1.0)
        us_per_s = abs(pulse_b - pulse_a) * speed_mm_s
        return max(1, round(us_per_s / _SPEED_UNIT_US_PER_S))

    def open_hand(self) -> dict[str, float]:
        """Command both servos to the open angle (tendons just slack); returns pulses."""
        pulses = {f: self.excursion_to_pulse_us(f, 0.0) for f in ("thumb", "index")}
        for f, pulse in pulses.items():
            self.driver.set_target_us(self.profile.channels[f], pulse)
        return pulses

    def open_loop_grasp(self, excursion_mm: float | None = None,
                        speed_mm_s: float | None = None, hold_s: float | None = None, *,
                        release: bool = True, predict_for: tuple[float, float] | None = None,
                        timeout_s: float = 30.0) -> OpenLoopGraspResult:
        """Close both tendons to ``excursion_mm`` at ``speed_mm_s``, hold, release.

        Open loop: no position or force feedback exists on this hand. The only
        thing read back is the Maestro's ramp state (whether the *commanded*
        pulse still moves) and its error register. ``predict_for`` =
        (radius_m, offset_m) adds the model's prediction of the outcome.
        """
        g = self.profile.grasp
        exc = g.excursion_mm if excursion_mm is None else excursion_mm
        speed = g.speed_mm_s if speed_mm_s is None else speed_mm_s
        hold = g.hold_s if hold_s is None else hold_s
        if not (math.isfinite(exc) and exc >= 0.0):
            raise LimitError(f"tendon excursion must be >= 0 mm (0 = open), got {exc}")
        if not (math.isfinite(hold) and hold >= 0.0):
            raise LimitError(f"hold time must be >= 0 s, got {hold}")
        log.warning("heidari grasp is %s: closing to %.2f mm at %g mm/s", OPEN_LOOP_NOTE, exc,
                    speed)
        targets = {f: self.excursion_to_pulse_us(f, exc) for f in ("thumb", "index")}
        opens = {f: self.excursion_to_pulse_us(f, 0.0) for f in ("thumb", "index")}
        speeds = {f: self.maestro_speed(f, speed) for f in ("thumb", "index")}
        for f in ("thumb", "index"):
            ch = self.profile.channels[f]
            self.driver.set_acceleration(ch, 0)
            self.driver.set_speed(ch, speeds[f])
        for f, pulse in targets.items():
            self.driver.set_target_us(self.profile.channels[f], pulse)
        close_s = self._wait_ramp(targets, timeout_s)
        self._sleep(g.settle_s + hold)
        errors = str(self.driver.get_errors())
        if release:
            self.release(timeout_s)
        prediction = None
        if predict_for is not None:
            prediction = predict_grasp(self.profile.model, predict_for[0], predict_for[1],
                                       exc / 1e3)
        result = OpenLoopGraspResult(True, OPEN_LOOP_NOTE, exc, speed, targets, opens, speeds,
                                     close_s, hold, errors, prediction)
        log.info("%s", result.summary())
        return result

    def release(self, timeout_s: float = 30.0) -> dict[str, float]:
        """Open the hand and wait until the Maestro's outputs reach the open pulses."""
        pulses = self.open_hand()
        self._wait_ramp(pulses, timeout_s)
        return pulses

    def _wait_ramp(self, targets: dict[str, float], timeout_s: float,
                   poll_s: float = 0.02) -> float:
        """Poll the Maestro's output pulses until they reach ``targets``; seconds waited.

        This is the ramp of the *commanded* pulse, the only thing a Maestro
        reports; whether the fingers followed is unknown (open loop). Get Moving
        State is not used: the Micro Maestro can report 0 while moving.
        """
        waited = 0.0
        while True:
            done = all(abs(self.driver.get_position_us(self.profile.channels[f]) - pulse) <= 0.25
                       for f, pulse in targets.items())
            if done:
                return waited
            if waited >= timeout_s:
                raise TimeoutError(f"Maestro output still ramping towards {targets} after "
                                   f"{timeout_s:g} s")
            self._sleep(poll_s)
            waited += poll_s


# -- the Hand --------------------------------------------------------------------------
class HeidariGripper(Hand):
    """The gripper as a :class:`~handctl.hands.base.Hand` (no feedback; see the module doc)."""

    name = "heidari"
    model: GripperModel

    def estimate(self, sample: Sample) -> dict[str, Any]:
        """Nothing is measured on this hand: say so, and give what was *commanded*.

        Keys: ``measured`` (False), ``note`` (:data:`OPEN_LOOP_NOTE`),
        ``commanded_tendon_mm`` (2,: thumb, index) = the tendon each servo would
        have wound at the Maestro's present output pulse (its ramp), by the
        calibration and the pulley, NaN where no pulse is output. Whether the
        servos followed, and what the fingers touch, is unknown.
        """
        ramp = sample.extra.get("ramp_output_rad")
        wound = np.full(len(JOINTS), np.nan)
        if ramp is not None:
            for k, joint in enumerate(JOINTS):
                angle = float(ramp[sample.index(joint)])
                if math.isfinite(angle):
                    drive = self.model.thumb_drive if joint == "thumb" else self.model.index_drive
                    wound[k] = drive.wound_m(math.degrees(angle),
                                             self.model.pulley_radius_m) * 1e3
        return {"measured": False, "note": OPEN_LOOP_NOTE, "commanded_tendon_mm": wound}


def build(profile: HeidariProfile, endpoints: Mapping[str, str] | None = None
          ) -> HeidariGripper:
    """Open the Maestro (the profile's endpoint, or ``endpoints[bus]``)."""
    cfg = profile.maestro
    bus = profile.maestro_bus
    endpoint = substitute(endpoints, bus, cfg.port)
    maestro = Maestro(endpoint, cfg.baud, cfg.device_number, cfg.protocol, cfg.crc,
                      cfg.calibrations, channels=cfg.channels, multi_target=cfg.multi_target,
                      timeout_s=cfg.timeout_s)
    try:
        group = MaestroActuators(maestro, name=f"maestro {maestro.port_name}",
                                 safe_state=profile.safe_state,
                                 serial_timeout_s=cfg.serial_timeout_s)
    except BaseException:
        maestro.close()
        raise
    return HeidariGripper({bus: group}, loop_rate_hz=profile.loop_rate_hz,
                          safe_state=profile.safe_state, profile=profile, model=profile.model,
                          endpoints={bus: endpoint})
