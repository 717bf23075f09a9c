"""The hydraulic drive driver's value and error types (re-exported by ``drivers.hydraulic``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from handctl import errors
from handctl.drivers.kalman import DriveStateEstimate
from handctl.errors import CorruptDataError, DeviceError, DeviceTimeout
from protocols.hydraulic.frames import DriveState


class DriveError(DeviceError):
    """A drive node misbehaved; names the node."""

    def __init__(self, node: int, why: str) -> None:
        self.node = node
        super().__init__(why, device="hydraulic drive", unit=f"node {node}",
                         message=f"hydraulic drive node {node}: {why}")


class DriveTimeout(DriveError, DeviceTimeout):
    """No fresh status sample within the timeout."""


class StaleDataError(DriveError, errors.StaleDataError):
    """Status frames arrive but their rolling counter does not advance."""


class DriveValueError(DriveError, CorruptDataError):
    """A reported value lies outside the plausible sensor range."""


@dataclass(frozen=True)
class DriveSettings:
    """Per-drive host settings: sensor plausibility ranges and sample period."""

    sample_period_s: float = 0.005
    x_a_range_m: tuple[float, float] = (-0.002, 0.030)
    pressure_range_bar: tuple[float, float] = (-2.0, 60.0)
    max_velocity_m_s: float = 0.05
    #: after this many repeated counters in a row the drive is reported stale
    stale_after_frames: int = 3
    #: ... and after this many its firmware is taken for hung (a recoverable hardware
    #: fault: a few frozen frames are a glitch, a run of them is a node that stopped
    #: sampling; 10 frames: 0.1 s at the TUM hand's 100 Hz status rate)
    hung_after_frames: int = 10
    #: a push needs a fresh reading no older than this (host time), s
    max_feedback_age_s: float = 0.05


@dataclass(frozen=True)
class DriveReading:
    """One fresh, estimated sample of a drive (SI units, t_s counter-based)."""

    node: int
    t_s: float
    counter: int
    x_a_raw_m: float
    pressure_raw_bar: float
    motor_direction: int
    state: DriveState
    filtered: DriveStateEstimate
    x_f_m: float
    f_k_n: float
    characteristic: int
    x_f_reference_m: float | None
    t_host_s: float = 0.0  # time.monotonic() when the frame was received


class CommandGuard(Protocol):
    """Limits a command is judged against before it is sent (DriveLimits implements it)."""

    def refusal(self, reading: DriveReading, velocity_m_s: float) -> str:
        """Why ``velocity_m_s`` may not be sent on ``reading`` ('' if it may)."""
        ...


@dataclass
class DriveHealth:
    """Counters the driver keeps per node."""

    fresh_frames: int = 0
    stale_frames: int = 0
    dropped_frames: int = 0
    bad_frames: int = 0
    stale_run: int = 0
    send_retries: int = 0
    #: commands refused before sending (limit reached, stale or missing feedback)
    refused_commands: int = 0
    #: sticks the oil volume contradicted (the estimator restarted on the moving branch)
    slides_detected: int = 0
    #: times the node came back disabled while the host had it enabled (its firmware
    #: restarted: it lost its watchdog setting and its command)
    restarts: int = 0
    last_error: str = ""
