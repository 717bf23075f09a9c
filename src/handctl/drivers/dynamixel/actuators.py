"""``DynamixelActuators``: the actuator contract (:mod:`handctl.actuator`) on one Dynamixel bus.

A hand profile names its joints and the servo behind each (:class:`DynamixelJoint`:
servo ID, limits in rad, Operating Mode, effort and velocity limits, zero and
direction); this adapter turns the contract's calls into bus traffic:

* :meth:`read` is one (fast) sync read of Present Current, Velocity and Position
  of every joint per cycle into the :class:`~handctl.actuator.Sample` arrays. A
  silent servo reads NaN with a :class:`~handctl.actuator.Fault`; the servos
  after it in the chain (which stop answering with it) are read again without
  it, so the others still read. A servo with its alert bit set reads NaN and a
  ``hardware`` fault (recoverable: :meth:`recover`) -- unless its causes are all
  outside its Shutdown mask: torque stayed on, the values are valid and the fault
  is a ``status`` warning (:mod:`.alerts`).
* :meth:`command` checks every setpoint with
  :func:`~handctl.actuator.check_setpoints` and the joint's mode before
  anything is sent. Position modes (3, 4, 5) take ``position``; with
  ``velocity`` it sets Profile Velocity (the speed of the move), with
  ``effort`` (mode 5, current-based position) Goal Current, the current limit
  in A. Mode 1 takes ``velocity`` (Goal Velocity), mode 0 ``effort`` (Goal
  Current, signed); those move toward a position limit only on fresh feedback
  that says the joint is not at it. The goals of every position-mode joint go
  out in one SYNC_WRITE (joints not commanded keep their last goal).
* :meth:`enable` sets the configured mode (torque off first: it is an EEPROM
  item), gains and current limit, puts Goal Position at the present position (at
  the nearest limit for a joint that starts outside its limits)
  and turns torque on: the joints do not jump (bumpless).
* :meth:`safe_stop` holds or turns torque off (the policy given at
  construction); :meth:`recover` reboots a shut-down servo and restores its
  settings (:mod:`.recovery`); :meth:`arm_watchdog` sets the servos' Bus
  Watchdog (20 ms units), so a host that stops talking stops the hand.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence

import numpy as np

from handctl.actuator import Fault, FaultKind, SafeState, Sample, Setpoint, check_setpoints
from handctl.errors import DeviceError, LimitError
from protocols.dynamixel.items import (
    BUS_WATCHDOG_MAX,
    BUS_WATCHDOG_UNIT_S,
    POSITION_MODES,
    OperatingMode,
)
from protocols.dynamixel.status import alert_mask

from .alerts import AlertVerdicts
from .bus import DynamixelBus
from .errors import CorruptPacketError, DynamixelError, DynamixelTimeout, StatusError
from .fast import GroupReader, GroupWriter
from .joints import DynamixelJoint, check_mode
from .recovery import recover

READ_ITEMS = ("Present Current", "Present Velocity", "Present Position")
_CURRENT, _VELOCITY, _POSITION = range(3)


class DynamixelActuators:
    """A group of joints on one :class:`DynamixelBus` behind the actuator contract.

    ``safe_state`` is what :meth:`safe_stop` does: ``"hold"`` the present
    position or ``"torque_off"``. ``fast`` reads with FAST_SYNC_READ where the
    models support it. Commands that move toward a limit in modes 0/1 need
    feedback younger than ``max_feedback_age_s``.
    """

    def __init__(self, bus: DynamixelBus, joints: Sequence[DynamixelJoint], *,
                 name: str | None = None, safe_state: SafeState = "hold", fast: bool = True,
                 max_feedback_age_s: float = 0.1) -> None:
        if not joints:
            raise ValueError("at least one joint is needed")
        ids = [j.servo_id for j in joints]
        names = [j.name for j in joints]
        if len(set(ids)) != len(ids) or len(set(names)) != len(names):
            raise ValueError(f"joints must have distinct names and servo IDs: {names} {ids}")
        if safe_state not in ("hold", "torque_off"):
            raise ValueError(f"safe_state must be 'hold' or 'torque_off', not {safe_state!r}")
        self.bus = bus
        self.config = tuple(joints)
        self.name = name or bus.device
        self.joints = tuple(j.contract_joint(bus.device) for j in joints)
        self._by_name = {j.name: j for j in self.joints}
        self._config_by_name = {j.name: j for j in joints}
        self.safe_state: SafeState = safe_state
        self.fast = fast
        self.max_feedback_age_s = max_feedback_age_s
        self.ids = tuple(ids)
        self._index = {i: k for k, i in enumerate(ids)}
        self._sign = np.array([j.sign for j in joints])
        self._zero = np.array([j.zero for j in joints])
        self._readers: dict[tuple[int, ...], GroupReader] = {}
        self._position_rows = [k for k, j in enumerate(joints) if j.mode in POSITION_MODES]
        self._position_writer: GroupWriter | None = None
        self._goals: np.ndarray | None = None  # last Goal Position per position-mode joint, rad
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None  # see _hold_bounds
        self._last: Sample | None = None
        self._alert = alert_mask(bus.protocol)
        #: per servo with its alert set: (torque still on, text), until a reply without it
        self._alerts = AlertVerdicts(bus)

    # ------------------------------------------------------------ configuration
    def verify(self) -> list[str]:
        """Problems found comparing the servos with the configuration (empty: all as set)."""
        problems = []
        for j in self.config:
            where = f"joint {j.name} (servo {j.servo_id})"
            try:
                found = self.bus.ping(j.servo_id)
                if j.model is not None and found.model_name != j.model:
                    problems.append(f"{where}: model {found.model_name} (model number "
                                    f"{found.model_number}), configured {j.model}")
                    continue
                mode = self.bus.read(j.servo_id, "Operating Mode")
                if mode != j.mode:
                    problems.append(f"{where}: Operating Mode {mode}, configured {j.mode} "
                                    "(enable() sets it)")
            except DynamixelError as exc:
                problems.append(f"{where}: {exc}")
        return problems

    def enable(self) -> None:
        """Configured mode, gains and current limit; Goal Position = present (or the nearest
        limit, when the joint starts outside its limits); torque on."""
        bus = self.bus
        goals = []
        for j in self.config:
            sid = j.servo_id
            table = bus.table(sid)
            if "Bus Watchdog" in table and bus.read(sid, "Bus Watchdog"):
                # a watchdog that fired (a dead host or a pulled cable) refuses every Goal
                # write with a Data Range Error until cleared; arm_watchdog re-arms it
                bus.write(sid, "Bus Watchdog", 0)
            if bus.read(sid, "Operating Mode") != j.mode:
                bus.write(sid, "Torque Enable", 0)  # Operating Mode is EEPROM
                bus.write(sid, "Operating Mode", j.mode)  # (this resets gains and profile)
            for item, raw in j.gains.items():
                bus.write(sid, item, raw)
            if j.effort_limit is not None and j.mode == OperatingMode.CURRENT_BASED_POSITION:
                bus.write_value(sid, "Goal Current", j.effort_limit)
            if j.mode in POSITION_MODES:
                low, high = sorted((j.zero + j.sign * j.lower, j.zero + j.sign * j.upper))
                bus.set_limit(sid, "Goal Position", low, high)
                present = bus.read(sid, "Present Position")
                here = table.from_raw("Present Position", present)
                goal = min(max(here, low), high)
                raw = present
                if goal != here:
                    # outside its limits at start (a tendon unwound past "open" by a
                    # release's overshoot): the goal is the nearest limit, so the joint
                    # comes back into range at its profile speed instead of the hand
                    # refusing to start; one tick inward where rounding fell outside
                    raw = table.to_raw("Goal Position", goal)
                    tick = 1 if goal == low else -1
                    for _ in range(3):
                        if self._inside(sid, raw):
                            break
                        raw += tick
                bus.write(sid, "Goal Position", raw)  # refused if outside the limits
                goals.append(j.sign * (table.from_raw("Goal Position", raw) - j.zero))
            elif j.mode == OperatingMode.VELOCITY:
                bus.write(sid, "Goal Velocity", 0)
            else:
                bus.write(sid, "Goal Current", 0)
            if "Shutdown" in table:
                self._alerts.shutdown[sid] = bus.read(sid, "Shutdown")
            bus.write(sid, "Torque Enable", 1)
        self._alerts.clear()
        if self._position_rows:
            self._goals = np.array(goals)

    def _inside(self, servo_id: int, raw: int) -> bool:
        try:
            self.bus.check_limits(servo_id, "Goal Position", raw)
        except LimitError:
            return False
        return True

    # ------------------------------------------------------------ the cycle
    def read(self, deadline: float) -> Sample:
        """Present position, velocity, current of every joint (NaN + a fault where not read)."""
        n = len(self.ids)
        position, velocity, effort, stamp = (np.full(n, np.nan) for _ in range(4))
        faults: list[Fault] = []
        remaining = list(self.ids)
        while remaining:
            reader = self._reader(tuple(remaining))
            failure: DynamixelError | None = None
            try:
                reader.read()
            except (DynamixelTimeout, CorruptPacketError, StatusError) as exc:
                failure = exc
            self._take(reader, position, velocity, effort, stamp, faults)
            if failure is None or isinstance(failure, StatusError):
                break
            bad = failure.servo_id
            faults.append(self._fault(bad, "timeout" if isinstance(failure, DynamixelTimeout)
                                      else "corrupt", failure))
            after = remaining[remaining.index(bad) + 1:] if bad in remaining else []
            if after and time.monotonic() >= deadline:
                faults += [self._fault(i, "timeout", "not read: the deadline passed")
                           for i in after]
                break
            remaining = after  # a sync-read chain stops at a silent servo: read the rest
        sample = Sample(time.monotonic(), tuple(j.name for j in self.joints), position,
                        velocity, effort, stamp, tuple(faults))
        self._last = sample
        return sample

    def command(self, setpoints: Mapping[str, Setpoint]) -> None:
        """Send setpoints; every one is checked before anything goes out."""
        check_setpoints(self._by_name, setpoints, self.name)
        bus = self.bus
        goals = None if self._goals is None else self._goals.copy()
        profile: dict[int, int] = {}
        current: dict[int, int] = {}
        velocity: dict[int, int] = {}
        for name, sp in setpoints.items():
            j = self._config_by_name[name]
            sid = j.servo_id
            check_mode(j, sp, self._last, self._index[sid], self.max_feedback_age_s,
                       self.name)
            if j.mode in POSITION_MODES:
                if sp.position is not None:
                    if goals is None:
                        raise LimitError(f"joint {name}: not enabled", device=self.name,
                                         unit=name)
                    goals[self._position_rows.index(self._index[sid])] = sp.position
                if sp.velocity is not None:
                    profile[sid] = bus.to_raw(sid, "Profile Velocity", abs(sp.velocity))
                    bus.check_limits(sid, "Profile Velocity", profile[sid])
                if sp.effort is not None:
                    current[sid] = bus.to_raw(sid, "Goal Current", abs(sp.effort))
                    bus.check_limits(sid, "Goal Current", current[sid])
            elif j.mode == OperatingMode.VELOCITY:
                assert sp.velocity is not None
                velocity[sid] = bus.to_raw(sid, "Goal Velocity", j.sign * sp.velocity)
                bus.check_limits(sid, "Goal Velocity", velocity[sid])
            else:
                assert sp.effort is not None
                current[sid] = bus.to_raw(sid, "Goal Current", j.sign * sp.effort)
                bus.check_limits(sid, "Goal Current", current[sid])
        raw_goals = None
        if goals is not None and any(s.position is not None for s in setpoints.values()):
            writer = self._writer()
            rows = self._position_rows
            servo = self._zero[rows] + self._sign[rows] * goals
            raw_goals = writer.check(servo)
        # Everything is checked: now send (speed and current limits before the goals).
        if profile:
            bus.sync_write("Profile Velocity", profile)
        if current:
            bus.sync_write("Goal Current", current)
        if velocity:
            bus.sync_write("Goal Velocity", velocity)
        if raw_goals is not None:
            self._writer().send(raw_goals)
            self._goals = goals

    def hold(self) -> None:
        """Goal = present position (position modes), zero velocity / current otherwise."""
        sample = self.read(time.monotonic() + 0.1)
        bus = self.bus
        stopped: dict[str, dict[int, int]] = {"Goal Velocity": {}, "Goal Current": {}}
        for j in self.config:
            if j.mode == OperatingMode.VELOCITY:
                stopped["Goal Velocity"][j.servo_id] = 0
            elif j.mode == OperatingMode.CURRENT:
                stopped["Goal Current"][j.servo_id] = 0
        for item, raw in stopped.items():
            if raw:
                bus.sync_write(item, raw)
        if self._position_rows and self._goals is not None:
            rows = self._position_rows
            present = sample.position[rows]
            known = np.isfinite(present)
            # a joint found outside its limits (a tendon unwound past "open" by a release's
            # overshoot) holds at the nearest limit, a position pulse inside it: the goal
            # at the present position would be refused and leave the joint unheld
            lo, hi = self._hold_bounds()
            goals = np.clip(np.where(known, present, self._goals), lo, hi)
            servo = self._zero[rows] + self._sign[rows] * goals
            self._writer().write(servo)
            self._goals = goals
        # Joints this read missed keep their goals (the last commanded, at most one control
        # step from where the joint is) and the caller is told which: the daemon reports
        # it as a warning and leaves the escalation to the supervisor's monitor
        # (daemon/operations.py), a script sees the error naming the servo.
        unread = [f for f in sample.faults if f.kind in ("timeout", "corrupt")]
        if unread:
            raise DeviceError(f"hold: {len(unread)} joint(s) not read, their goals unchanged: "
                              + "; ".join(f.message for f in unread), device=self.name)

    def _hold_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Per position-mode joint, its limits one Goal Position pulse inside, rad."""
        if self._bounds is None:
            lo, hi = [], []
            for k in self._position_rows:
                j, sid = self.joints[k], self.ids[k]
                table = self.bus.table(sid)
                pulse = abs(table.from_raw("Goal Position", 1)
                            - table.from_raw("Goal Position", 0))
                lo.append(j.lower + pulse)
                hi.append(j.upper - pulse)
            self._bounds = (np.array(lo), np.array(hi))
        return self._bounds

    def safe_stop(self) -> None:
        """The configured safe state: hold, or torque off on every joint."""
        if self.safe_state == "hold":
            self.hold()
        else:
            self.bus.sync_write("Torque Enable", {i: 0 for i in self.ids})

    def recover(self, joint: str) -> str:
        """Reboot a shut-down joint's servo, restore its settings, torque on where it is."""
        j = self._config_by_name.get(joint)
        if j is None:
            raise LimitError(f"unknown joint {joint!r}", device=self.name, unit=joint)
        report = recover(self.bus, j.servo_id)
        self._alerts.forget(j.servo_id)
        if self._goals is not None and j.mode in POSITION_MODES:
            table = self.bus.table(j.servo_id)
            present = table.from_raw("Present Position",
                                     self.bus.read(j.servo_id, "Present Position"))
            self._goals[self._position_rows.index(self._index[j.servo_id])] = (
                j.sign * (present - j.zero))
        causes = ", ".join(report.causes) or "no hardware error bits set"
        return (f"joint {joint} (servo {j.servo_id}): rebooted ({causes}), "
                f"{len(report.restored)} settings restored, torque on at the present position "
                f"in {report.duration_s * 1e3:.0f} ms")

    def arm_watchdog(self, timeout_s: float) -> float | None:
        """Bus Watchdog on every servo that has one: silence for ``timeout_s`` stops it.

        The servo counts in 20 ms units, 1..127 (2.54 s); returns the timeout set,
        0.0 when ``timeout_s`` is 0 (disarmed), None if no servo has the item.
        """
        longest = BUS_WATCHDOG_MAX * BUS_WATCHDOG_UNIT_S
        if not (math.isfinite(timeout_s) and 0 <= timeout_s <= longest):
            raise LimitError(f"watchdog timeout {timeout_s!r} s outside 0..{longest:.2f} s "
                             "(20 ms units)", device=self.name)
        units = 0 if timeout_s == 0 else max(1, round(timeout_s / BUS_WATCHDOG_UNIT_S))
        ids = [i for i in self.ids if "Bus Watchdog" in self.bus.table(i)]
        if not ids:
            return None
        self.bus.sync_write("Bus Watchdog", {i: units for i in ids})
        return units * BUS_WATCHDOG_UNIT_S

    def close(self) -> None:
        """Close the bus."""
        self.bus.close()

    # ------------------------------------------------------------ internals
    def _reader(self, ids: tuple[int, ...]) -> GroupReader:
        reader = self._readers.get(ids)
        if reader is None:
            reader = self._readers[ids] = self.bus.group_reader(ids, READ_ITEMS, fast=self.fast)
        return reader

    def _writer(self) -> GroupWriter:
        if self._position_writer is None:
            ids = [self.ids[k] for k in self._position_rows]
            self._position_writer = self.bus.group_writer(ids, "Goal Position")
        return self._position_writer

    def _take(self, reader: GroupReader, position: np.ndarray, velocity: np.ndarray,
              effort: np.ndarray, stamp: np.ndarray, faults: list[Fault]) -> None:
        rows = [self._index[i] for i in reader.ids]
        ok = reader.ok.copy()
        alerts = (reader.errors & self._alert) != 0
        for k, (servo_id, alert, answered) in enumerate(zip(reader.ids, alerts, reader.ok,
                                                            strict=True)):
            if answered and alert:
                torque_on, text = self._alerts.state(servo_id)
                faults.append(self._fault(servo_id, "status" if torque_on else "hardware", text))
                if torque_on:
                    alerts[k] = False  # the firmware kept torque on: the values are valid
            elif answered:
                self._alerts.forget(servo_id)
            elif reader.errors[k]:
                faults.append(self._fault(servo_id, "status", "answered with an error number"))
        ok &= ~alerts
        sign, zero = self._sign[rows], self._zero[rows]
        values = reader.values
        pos = np.where(ok, sign * (values[_POSITION] - zero), np.nan)
        position[rows] = np.where(ok, pos, position[rows])
        velocity[rows] = np.where(ok, sign * values[_VELOCITY], velocity[rows])
        effort[rows] = np.where(ok, sign * values[_CURRENT], effort[rows])
        stamp[rows] = np.where(ok, reader.stamp_s, stamp[rows])

    def _fault(self, servo_id: int | None, kind: FaultKind, cause: object) -> Fault:
        j = self.config[self._index[servo_id]] if servo_id in self._index else None
        name = j.name if j is not None else None
        text = str(cause)
        return Fault(name, kind, f"joint {name} (servo {servo_id}): {text}" if j else text,
                     recoverable=True)
