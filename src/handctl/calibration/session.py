"""Running the calibration excitation on a drive and recording every sample.

The hardware-driving half of ``handctl calibrate oil`` (the fit is pure, in
:mod:`handctl.calibration.oil_fit`). Every drive status sample (the drive's
subscription queue, so none is lost when the loop falls behind) is paired
with the load-cell force at the moment its frame arrived (:class:`ForceTrack`
polls the transmitter in its own thread; a frame that arrived late gets no
reference force) and with the external x_F reference of the same sample
(ReferencePosition, same rolling counter; the row waits a few samples for
it). The :class:`~handctl.calibration.excitation.Exciter` gives the rack
velocity, the limits are checked on measured values and the command is sent
for the newest sample; each row is appended to the CSV record as it is
complete (a crash still leaves the data). The motor is stopped on every exit
path.

Two hooks keep this free of any simulator: ``step_hook`` is called before
each sample is awaited (a test advances an in-process plant by one sample
period there, so the calibration runs faster than real time; on hardware it is
None and frames arrive by themselves), and ``bar_mover(index)`` moves the bar
to the next position (an operator prompt on hardware, the simulator's
backdoor in a test).
"""

from __future__ import annotations

import csv
import math
import os
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from handctl.calibration.excitation import (
    ExcitationError,
    ExcitationPlan,
    Exciter,
    ExciterOutput,
    Phase,
    Setup,
)
from handctl.calibration.oil_fit import OilRecord
from handctl.calibration.splits import setups_from_text
from handctl.drivers.hydraulic import DriveReading, HydraulicDrive
from handctl.drivers.hydraulic_control import DriveLimits
from handctl.drivers.loadcell import LoadCell, LoadCellTimeout
from handctl.errors import LimitError

RECORD_COLUMNS = (*OilRecord.COLUMNS, "phase", "f_k_est_n", "force_paired_n")
#: A frame that reached the host this much later than the quickest recent one was
#: held up on the way (adapter or bus backlog): its host time no longer dates it.
LATE_FRAME_S = 0.015
#: Samples a row waits for its ReferencePosition frame before it is written without.
REFERENCE_WAIT = 10


@dataclass(frozen=True)
class Progress:
    """What the session reports while it runs."""

    samples: int
    setup: int
    setups: int
    cycle: int
    cycles: int
    phase: str
    force_n: float
    x_a_m: float
    pressure_bar: float


class SampleWriter:
    """CSV writer of the calibration record (header comments, one row per sample)."""

    def __init__(self, path: Path, meta: dict[str, str]) -> None:
        self.path = path
        # Streamed to NAME.partial and renamed when closed (whole rows, fsynced): a reader
        # never sees a half-written NAME, and a crash leaves the samples in NAME.partial.
        # An aborted run is closed too: its record is what the diagnosis needs.
        self.partial = path.with_name(path.name + ".partial")
        self._fh: TextIO = self.partial.open("w", newline="", encoding="utf-8")
        for key, value in meta.items():
            self._fh.write(f"# {key}: {value}\n")
        self._w = csv.writer(self._fh)
        self._w.writerow(RECORD_COLUMNS)
        self.rows = 0

    def write(self, row: tuple[float | int | str, ...]) -> None:
        """Append one row; flushed every 200 rows."""
        self._w.writerow(row)
        self.rows += 1
        if self.rows % 200 == 0:
            self._fh.flush()

    def close(self) -> None:
        """Flush, fsync, close and rename to :attr:`path`."""
        if not self._fh.closed:
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()
            os.replace(self.partial, self.path)


def read_record(path: Path) -> OilRecord:
    """Read a CSV record written by :class:`SampleWriter`; ValueError (naming the file,
    the line and why) for anything else: empty, not UTF-8, a column missing, a bad number."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    rows = csv.reader(line for line in text.splitlines() if not line.startswith("#"))
    header = next(rows, None)
    if header is None:
        raise ValueError(f"{path}: empty, not a calibration record")
    missing = [c for c in OilRecord.COLUMNS if c not in header]
    if missing:
        raise ValueError(f"{path}: not a calibration record, missing columns {missing}")
    idx = [header.index(c) for c in OilRecord.COLUMNS]
    values = []
    for line_no, row in enumerate(rows, start=2):
        if not row:
            continue
        try:
            values.append([float(row[i]) for i in idx])
        except (ValueError, IndexError):
            raise ValueError(f"{path}: data row {line_no - 1} is not a calibration sample: "
                             f"{','.join(row)[:60]!r}") from None
    if not values:
        raise ValueError(f"{path}: the record holds no samples")
    arr = np.asarray(values, dtype=float).reshape(-1, len(idx))
    return OilRecord.from_columns({c: arr[:, k] for k, c in enumerate(OilRecord.COLUMNS)})


def read_setups(path: Path) -> tuple[Setup, ...] | None:
    """The excitation setups written into a record's header (None if it has none)."""
    with path.open(encoding="utf-8", errors="replace") as fh:
        for line in fh:
            if not line.startswith("#"):
                return None
            key, _, value = line[1:].partition(":")
            if key.strip() == "setups":
                return setups_from_text(value.strip())
    return None


class ForceTrack:
    """The load cell polled in its own thread; forces looked up by host time.

    In real time the control loop may handle several drive samples at once; each
    is paired with the load-cell force at the moment its frame arrived
    (linear interpolation between polls, each poll stamped at the middle of its
    request/response), not with whatever was read last.
    """

    def __init__(self, loadcell: LoadCell, period_s: float = 0.004) -> None:
        self.loadcell = loadcell
        self.period_s = period_s
        self._samples: deque[tuple[float, float]] = deque(maxlen=2000)
        self._cond = threading.Condition()
        self._error: BaseException | None = None
        self._last_counter: int | None = None
        self._checked_s = 0.0  # last poll that found no new sample
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="loadcell-poll", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            t0 = time.monotonic()
            try:
                sample = self.loadcell.read()
            except BaseException as exc:  # handed to the control loop, which raises it
                with self._cond:
                    self._error = exc
                    self._cond.notify_all()
                return
            t1 = time.monotonic()
            with self._cond:
                # Only a new ADC sample (counter moved) is a new point in time; a repeated
                # one is the same sample read again.
                if sample.counter != self._last_counter:
                    self._last_counter = sample.counter
                    self._samples.append((0.5 * (t0 + t1), sample.net_force_n))
                    self._cond.notify_all()
                elif self._samples:
                    self._checked_s = t1
            self._stop.wait(max(0.0, self.period_s - (t1 - t0)))

    def at(self, t_host_s: float, wait_s: float = 1.0) -> float:
        """Force (N) at host time ``t_host_s``; waits for a poll after it, at most ``wait_s``."""
        deadline = time.monotonic() + wait_s
        with self._cond:
            while not self._samples or (self._samples[-1][0] < t_host_s
                                        and self._checked_s < t_host_s):
                if self._error is not None:
                    raise self._error
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    if self._samples:
                        return self._samples[-1][1]
                    raise LoadCellTimeout(self.loadcell.url, f"no reading within {wait_s:g} s")
                self._cond.wait(remaining)
            samples = self._samples
            if samples[-1][0] < t_host_s:
                return samples[-1][1]  # no newer ADC sample yet: the newest is current
            after = next((i for i in range(len(samples) - 1, -1, -1)
                          if samples[i][0] < t_host_s), None)
            if after is None:
                return samples[0][1]
            (ta, fa), (tb, fb) = samples[after], samples[after + 1]
            return fa + (fb - fa) * (t_host_s - ta) / (tb - ta) if tb > ta else fb

    def close(self) -> None:
        """Stop polling."""
        self._stop.set()
        self._thread.join(2.0)


class CalibrationSession:
    """The excitation loop on one drive with the load cell (see the module docstring)."""

    def __init__(self, drive: HydraulicDrive, loadcell: LoadCell, plan: ExcitationPlan,
                 limits: DriveLimits, writer: SampleWriter, *,
                 step_hook: Callable[[], None] | None = None,
                 bar_mover: Callable[[int], None] | None = None,
                 progress: Callable[[Progress], None] | None = None,
                 progress_every: int = 100, sample_timeout_s: float = 0.5,
                 max_samples: int = 200 * 600) -> None:
        self.drive = drive
        self.loadcell = loadcell
        self.plan = plan
        self.limits = limits
        self.writer = writer
        self.step_hook = step_hook
        self.bar_mover = bar_mover
        self.progress = progress
        self.progress_every = progress_every
        self.sample_timeout_s = sample_timeout_s
        self.max_samples = max_samples
        self.exciter = Exciter(plan)
        self.samples = 0
        self.limit_hits: dict[str, int] = {}
        self._offsets: deque[float] = deque(maxlen=400)
        self.late_frames = 0
        #: pushes the drive refused on old feedback (the motor was stopped instead)
        self.refused_pushes = 0

    def _next_batch(self, q: queue.SimpleQueue[DriveReading]) -> list[DriveReading]:
        """Every reading since the last call (at least one), oldest first."""
        if self.step_hook is not None:
            self.step_hook()
        try:
            batch = [q.get(timeout=self.sample_timeout_s)]
        except queue.Empty:
            self.drive.raise_no_sample(self.sample_timeout_s)
        while True:
            try:
                batch.append(q.get_nowait())
            except queue.Empty:
                return batch

    def _on_time(self, reading: DriveReading) -> bool:
        """False for a frame delivered late (its load-cell pairing would be wrong).

        Arrival minus sample time is the transport latency plus a constant clock
        offset; its running minimum over the last 2 s is the quick path, and a
        frame more than LATE_FRAME_S behind it was delayed.
        """
        offset = reading.t_host_s - reading.t_s
        window = self._offsets
        window.append(offset)
        fastest = min(window)
        late = offset - fastest > LATE_FRAME_S
        if late:
            self.late_frames += 1
        return not late

    def _flush(self, pending: deque[tuple[DriveReading, float, float, ExciterOutput]],
               cols: dict[str, list[float]], *, final: bool = False) -> None:
        """Write the pending rows whose x_F reference arrived (or that waited long enough).

        The node sends ReferencePosition right after the status frame of the same
        sample; rows wait for it up to REFERENCE_WAIT samples (a burst of late frames
        must not lose it), then are written with NaN (no external sensor fitted).
        """
        while pending:
            reading, force_ref, force, out = pending[0]
            ref = self.drive.reference(reading.counter, timeout_s=0.05 if final else 0.0)
            if ref is None and not final and len(pending) <= REFERENCE_WAIT:
                return
            pending.popleft()
            x_ref = math.nan if ref is None else ref
            row = (reading.t_s, reading.x_a_raw_m, reading.pressure_raw_bar,
                   reading.motor_direction, force_ref, x_ref, out.cycle, out.setup,
                   reading.filtered.x_a_rate_m_s)
            for name, value in zip(OilRecord.COLUMNS, row, strict=True):
                cols[name].append(value)
            self.writer.write((*row, out.phase.value, reading.f_k_n, force))
            if ref is None and final:
                final = False  # no sensor: do not wait for every remaining row

    def run(self) -> OilRecord:
        """Run the whole plan; returns the record (also written to the CSV).

        Every fresh sample is recorded, also when this loop is momentarily slower
        than the frame rate: the drive's subscription queue delivers all of them
        (each paired with the newest load-cell force), and the command follows the
        newest one.
        """
        ex = self.exciter
        cols: dict[str, list[float]] = {name: [] for name in OilRecord.COLUMNS}
        q = self.drive.subscribe()
        pending: deque[tuple[DriveReading, float, float, ExciterOutput]] = deque()
        # Real time: poll the load cell alongside; lock-stepped (step_hook): read it per step.
        track = ForceTrack(self.loadcell) if self.step_hook is None else None
        try:
            self.drive.stop()  # enable, motor at rest
            while not ex.done:
                if self.samples >= self.max_samples:
                    raise ExcitationError(f"excitation did not finish within "
                                          f"{self.max_samples} samples")
                batch = self._next_batch(q)
                stepped_force = self.loadcell.read().net_force_n if track is None else 0.0
                velocity = 0.0
                for reading in batch:
                    force = stepped_force if track is None else track.at(reading.t_host_s)
                    # The fit only sees forces it can trust to belong to this sample.
                    force_ref = force if track is None or self._on_time(reading) else math.nan
                    x_a, p = reading.x_a_raw_m, reading.pressure_raw_bar
                    try:
                        out = ex.step(reading.t_s, x_a, p, force)
                    except ExcitationError as exc:
                        raise ExcitationError(
                            f"{exc} [drive node {self.drive.node} reports state "
                            f"{reading.state.name.lower()}]") from exc
                    if out.phase is Phase.MOVE_BAR:
                        break
                    # The coefficients are what is being calibrated: limit on measurements
                    # (load-cell force, the newest external x_F), not on the estimate.
                    x_f = (reading.x_f_reference_m if reading.x_f_reference_m is not None
                           else reading.x_f_m)
                    velocity, why = self.limits.clamp_values(
                        out.velocity_m_s, pressure_bar=reading.filtered.pressure_bar,
                        force_n=max(force, ex.ahead_n), x_f_m=x_f)
                    if why and why != "velocity":
                        self.limit_hits[why] = self.limit_hits.get(why, 0) + 1
                    pending.append((reading, force_ref, force, out))
                    self.samples += 1
                    if self.progress is not None and self.samples % self.progress_every == 0:
                        self.progress(Progress(self.samples, out.setup + 1,
                                               len(self.plan.setups), out.cycle,
                                               ex.total_cycles, out.phase.value, force, x_a, p))
                self._flush(pending, cols)
                if ex.phase is Phase.MOVE_BAR:
                    self.drive.stop()
                    self._move_bar(ex.setup.bar_position)
                    ex.bar_moved()
                    while True:  # samples taken while the bar moved belong to no setup
                        try:
                            q.get_nowait()
                        except queue.Empty:
                            break
                    continue
                try:
                    self.drive.command_velocity(velocity)
                except LimitError as exc:
                    # A push on feedback that went old (a loaded host or a gap in the
                    # frames): the drive refused it and stopped the motor. The excitation
                    # pauses until fresh samples come; frozen or missing feedback still
                    # ends it through the next read (stale / timeout), a drive that
                    # never moves again through the stall check.
                    if not exc.why.startswith("feedback "):
                        raise
                    self.refused_pushes += 1
        finally:
            if track is not None:
                track.close()
            self.drive.unsubscribe(q)
            try:
                self.drive.stop()
                if self.step_hook is not None:
                    self.step_hook()
                self._flush(pending, cols, final=True)
            finally:
                self.writer.close()
        return OilRecord.from_columns({k: np.asarray(v) for k, v in cols.items()})

    def _move_bar(self, index: int) -> None:
        if self.bar_mover is None:
            raise ExcitationError(f"the plan needs bar position {index} but no way to move "
                                  f"the bar was given")
        started = time.monotonic()
        self.bar_mover(index)
        # Waiting for an operator can exceed the node's command watchdog: keep the
        # estimator honest by restarting it on the new position.
        if time.monotonic() - started > 0.1:
            self.drive.reset_estimator()
