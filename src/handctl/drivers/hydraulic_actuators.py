"""HydraulicActuators: the actuator contract (:mod:`handctl.actuator`) over the TUM drives.

One joint per hydraulic drive on one :class:`DriveNetwork`. Units (SI):

* **position** = the finger piston x_F estimated by the oil model, m (the
  joint's limits are the profile's stroke); **velocity** = its rate, m/s
  (k3·ẋ_A while the piston slides, 0 while it sticks: characteristics 2/4);
  **effort** = the oil model's contact force F_K, N; ``extra`` carries the
  station pressure (bar), the rack x_A (m) and the characteristic (1..4).
* **Setpoints**: ``Setpoint(effort=F)`` is force control
  (:class:`~handctl.drivers.hydraulic_control.ForceController`, 0 <= F <=
  max_force_n); ``Setpoint(position=x)`` position control
  (:class:`~handctl.drivers.hydraulic_control.PositionController`);
  ``Setpoint(velocity=v)`` drives the **rack** at v m/s (the drive's own
  command; ±max_velocity_m_s). The law runs on *every fresh sample* in the
  network's reader thread; its output is clamped to the limits explicitly
  (pressure, force, stroke: the rack may always retreat) and what cut it is
  reported (:attr:`HydraulicActuators.limited`, counts per joint and limit).

Safety, as the contract demands: a command is checked first
(:func:`~handctl.actuator.check_setpoints`, plus F >= 0) and a setpoint that
can push is refused with :class:`~handctl.errors.LimitError` while the joint's
feedback is stale, missing or implausible; a law runs only on fresh samples,
and when a pushing joint's feedback goes stale :meth:`read` puts it on hold
(velocity 0) and reports a ``stale`` :class:`~handctl.actuator.Fault`.
:meth:`hold` is velocity 0 with the drives enabled; :meth:`safe_stop` holds
or disables per the hand's policy; :meth:`arm_watchdog` sets each node's
command watchdog over CAN (DriveConfig, acknowledged by DriveConfigAck).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from handctl.actuator import Fault, FaultKind, Joint, SafeState, Sample, Setpoint, check_setpoints
from handctl.drivers.hydraulic import (
    DriveError,
    DriveNetwork,
    DriveReading,
    DriveTimeout,
    DriveValueError,
    HydraulicDrive,
    StaleDataError,
)
from handctl.drivers.hydraulic_control import DriveLimits, ForceController, PositionController
from handctl.errors import DeviceError, HardwareFault, LimitError, TransportError
from protocols.hydraulic.frames import DriveState

Law = Callable[[DriveReading], float]


@dataclass
class _JointState:
    drive: HydraulicDrive
    law: Law | None = None        # None: nothing commanded (the node keeps its last command)
    pushing: bool = False         # the law may push (force, position, v > 0)
    faults: list[Fault] | None = None


def _constant(velocity_m_s: float) -> Law:
    """The 'law' of a rack-velocity setpoint: the same velocity on every sample."""
    def law(_reading: DriveReading) -> float:
        return velocity_m_s
    return law


def _fault_kind(exc: BaseException) -> FaultKind:
    if isinstance(exc, StaleDataError):
        return "stale"
    if isinstance(exc, DriveTimeout):
        return "timeout"
    if isinstance(exc, DriveValueError):
        return "corrupt"
    if isinstance(exc, LimitError):
        return "limit"
    if isinstance(exc, HardwareFault):
        return "hardware"
    return "transport" if isinstance(exc, TransportError) else "status"


def drive_joint(name: str, node: int, limits: DriveLimits, bus: str = "") -> Joint:
    """The contract's :class:`Joint` of one drive: finger piston x_F (m) within the
    stroke, finger force (N) up to ``max_force_n``, rack speed up to ``max_velocity_m_s``."""
    lo, hi = limits.stroke_m
    return Joint(name, "m", lo, hi, feedback=True, bus=bus, effort_unit="N",
                 effort_limit=limits.max_force_n, velocity_limit=limits.max_velocity_m_s,
                 unit_name=f"node {node}")


class HydraulicActuators:
    """The drives of ``network`` as joints (see the module docstring).

    ``drives`` maps joint names to drives (e.g. ``TumProfile.make_drives``),
    ``limits`` the profile's limits (one for every drive, or one per joint name),
    ``safe_state`` the hand's policy.
    """

    def __init__(self, network: DriveNetwork, drives: Mapping[str, HydraulicDrive],
                 limits: DriveLimits | Mapping[str, DriveLimits], *, name: str = "tum",
                 safe_state: SafeState = "hold", force_gain_m_s_per_n: float = 1.0e-3,
                 position_gain_per_s: float = 30.0) -> None:
        if not drives:
            raise ValueError("HydraulicActuators needs at least one drive")
        if isinstance(limits, DriveLimits):
            limits = dict.fromkeys(drives, limits)
        missing = [j for j in drives if j not in limits]
        if missing:
            raise ValueError(f"no limits for joint(s) {', '.join(missing)}")
        self.name = name
        self.network = network
        #: the limits of each joint
        self.joint_limits: dict[str, DriveLimits] = {j: limits[j] for j in drives}
        self.safe_state: SafeState = safe_state
        self.force_gain_m_s_per_n = force_gain_m_s_per_n
        self.position_gain_per_s = position_gain_per_s
        #: read() waits for a sample newer than the last one returned (True) or takes a
        #: drive's newest sample without waiting while it is younger than one of the
        #: drive's sample periods (False: a control loop sampling streamed drives; waiting
        #: for the next frame of every drive locked the loop's read to the nodes' frame
        #: phase and took 4-7 ms of a 5-10 ms period)
        self.wait_for_new = True
        bus = str(network.bus.spec)
        self.joints = tuple(drive_joint(joint, d.node, self.joint_limits[joint], bus)
                            for joint, d in drives.items())
        self._by_name = {j.name: j for j in self.joints}
        self._state = {joint: _JointState(d, faults=[]) for joint, d in drives.items()}
        self._lock = threading.Lock()
        #: explicit clamps of the laws' outputs: joint -> {limit: count}
        self.limited: dict[str, dict[str, int]] = {j: {} for j in drives}
        self._listeners = {}
        for joint, st in self._state.items():
            listener = self._make_listener(joint)
            st.drive.listeners.append(listener)
            self._listeners[joint] = listener

    @property
    def device(self) -> str:
        """How errors name this group."""
        return f"hydraulic drives on {self.network.bus.spec}"

    # -- the law, on every fresh sample (network reader thread) -------------------------
    def _make_listener(self, joint: str) -> Callable[[DriveReading], None]:
        def on_reading(reading: DriveReading) -> None:
            st = self._state[joint]
            with self._lock:
                law = st.law
            if law is None:
                return
            try:
                requested = law(reading)
                sent, why = self.joint_limits[joint].clamp(reading, requested)
                if why:
                    counts = self.limited[joint]
                    counts[why] = counts.get(why, 0) + 1
                st.drive.command_velocity(sent)
            except DeviceError as exc:
                self._add_fault(joint, exc)
        return on_reading

    def _add_fault(self, joint: str, exc: BaseException) -> None:
        recoverable = not isinstance(exc, HardwareFault) or exc.recoverable
        with self._lock:
            faults = self._state[joint].faults
            assert faults is not None
            faults.append(Fault(joint, _fault_kind(exc), str(exc), recoverable))

    # -- the contract ---------------------------------------------------------------------
    def verify(self) -> list[str]:
        """Every drive sends fresh, plausible status and is not in a fault state."""
        problems = []
        for joint, st in self._state.items():
            why = st.drive.feedback_problem()
            latest = st.drive.latest
            if why:
                problems.append(f"joint {joint} (node {st.drive.node}): {why}")
            elif latest is not None and latest.state is DriveState.FAULT:
                problems.append(f"joint {joint} (node {st.drive.node}): drive reports fault")
        return problems

    def read(self, deadline: float) -> Sample:
        """The newest estimate of every joint, waiting for a new one until ``deadline``.

        A joint without a fresh sample reads NaN with a fault; a pushing joint whose
        feedback went stale is put on hold (the safe command) right here.
        """
        n = len(self.joints)
        pos, vel, eff, stamp, pressure, x_a, char = (np.full(n, np.nan) for _ in range(7))
        faults: list[Fault] = []
        for i, joint in enumerate(self._by_name):
            st = self._state[joint]
            try:
                r = None if self.wait_for_new else _fresh(st.drive)
                if r is None:
                    r = st.drive.read(max(0.0, deadline - time.monotonic()))
            except TransportError:
                raise
            except DriveError as exc:
                if isinstance(exc, StaleDataError) and st.drive.hung:
                    faults.append(Fault(joint, "hardware", f"joint {joint}: node "
                                        f"{st.drive.node} hung: {exc.why}", True))
                else:
                    faults.append(Fault(joint, _fault_kind(exc), str(exc)))
                r = None
            problem = st.drive.feedback_problem()
            if problem and st.pushing:
                faults.append(Fault(joint, "stale", f"joint {joint}: {problem}; holding"))
                self._hold_joint(joint)
            if r is None or problem:
                continue
            pos[i], eff[i], stamp[i] = r.x_f_m, r.f_k_n, r.t_host_s
            moving = r.characteristic in (1, 3)
            vel[i] = st.drive.coefficients.k3 * r.filtered.x_a_rate_m_s if moving else 0.0
            pressure[i], x_a[i], char[i] = r.filtered.pressure_bar, r.x_a_raw_m, r.characteristic
            if st.drive.lost:
                faults.append(Fault(joint, "hardware", f"joint {joint}: node {st.drive.node} "
                                    f"{st.drive.lost}: its watchdog setting may be lost; "
                                    "recover restores it", True))
            if r.state in (DriveState.FAULT, DriveState.OVERPRESSURE, DriveState.WATCHDOG):
                kind: FaultKind = "hardware" if r.state is DriveState.FAULT else "status"
                faults.append(Fault(joint, kind, f"joint {joint}: drive reports state "
                                                 f"{r.state.name.lower()}"))
        with self._lock:
            for st in self._state.values():
                assert st.faults is not None
                faults.extend(st.faults)
                st.faults.clear()
        return Sample(time.monotonic(), tuple(self._by_name), pos, vel, eff, stamp,
                      tuple(faults), {"pressure_bar": pressure, "x_a_m": x_a,
                                      "characteristic": char})

    def enable(self) -> None:
        """Enable every drive, motor at rest (holding where it is)."""
        self.hold()

    def command(self, setpoints: Mapping[str, Setpoint]) -> None:
        """Set each joint's law; every setpoint is checked before any is applied."""
        check_setpoints(self._by_name, setpoints, self.device)
        laws: dict[str, tuple[Law, bool]] = {}
        for joint, sp in setpoints.items():
            st = self._state[joint]
            limits = self.joint_limits[joint]
            if sp.effort is not None and sp.position is None:
                if sp.effort < 0.0:
                    raise LimitError(f"joint {joint}: effort {sp.effort:.6g} N: a finger only "
                                     f"pushes (0..{limits.max_force_n:g} N); not sent",
                                     device=self.device, unit=joint)
                law: Law = ForceController(sp.effort, kp_m_s_per_n=self.force_gain_m_s_per_n,
                                           max_velocity_m_s=limits.max_velocity_m_s)
                pushing = True
            elif sp.position is not None:
                law = PositionController(sp.position, st.drive.coefficients.k3,
                                         kp_per_s=self.position_gain_per_s)
                pushing = True
            else:
                assert sp.velocity is not None
                law, pushing = _constant(sp.velocity), sp.velocity > 0.0
            if pushing:
                why = st.drive.feedback_problem()
                if why:
                    raise LimitError(f"joint {joint}: feedback {why}: cannot judge the limits; "
                                     f"not sent", device=self.device, unit=joint)
            laws[joint] = (law, pushing)
        with self._lock:
            for joint, (law, pushing) in laws.items():
                self._state[joint].law, self._state[joint].pushing = law, pushing

    def _hold_joint(self, joint: str) -> None:
        st = self._state[joint]
        with self._lock:
            st.law, st.pushing = _constant(0.0), False
        st.drive.command_velocity(0.0)

    def hold(self) -> None:
        """Velocity 0 with the drives enabled, re-sent on every sample (feeds the watchdog)."""
        for joint in self._state:
            self._hold_joint(joint)

    def safe_stop(self) -> None:
        """The hand's safe state: ``hold`` (velocity 0, enabled) or ``torque_off`` (disabled)."""
        if self.safe_state == "hold":
            self.hold()
            return
        with self._lock:
            for st in self._state.values():
                st.law, st.pushing = None, False
        for st in self._state.values():
            st.drive.stop(disable=True)

    def recover(self, joint: str) -> str:
        """Bring one drive back after a hang, a firmware restart, a watchdog or an
        overpressure stop; returns what was done.

        While the node's feedback is not fresh (still hung or silent) it cannot be
        judged: the drive is put on hold (velocity 0, which a hung node may still
        take), the restore is left to the drive's first fresh frame
        (:meth:`HydraulicDrive.restore_when_back`), and this raises
        :class:`~handctl.errors.HardwareFault` (recoverable) saying so. It does not
        wait for the node: a wait would stall every drive of the bus, whose owner
        thread runs this, and in lock-step the node answers only when the clock moves.
        With fresh feedback: what a restart lost is put back (:meth:`HydraulicDrive.restore`: the
        command watchdog the host had set, a rate filter without the gap), and the
        drive holds where it is, enabled (velocity 0: the setpoint is the present
        position, no jump). A new command clears the node's watchdog state. The
        supervisor resumes from the drive's present estimates.
        """
        if joint not in self._state:
            raise LimitError(f"unknown joint {joint!r}; joints: {', '.join(self._state)}",
                             device=self.device, unit=joint)
        st = self._state[joint]
        why = st.drive.feedback_problem()
        if why:
            st.drive.restore_when_back()
            self._hold_joint(joint)
            raise HardwareFault(f"not recovered yet: feedback {why}; holding, restored when "
                                "it sends fresh frames again", device=self.device,
                                unit=joint, recoverable=True)
        done = st.drive.restore()
        self._hold_joint(joint)
        return f"joint {joint} (node {st.drive.node}): {done}, holding where it is"

    def arm_watchdog(self, timeout_s: float) -> float | None:
        """Each node stops its motor after ``timeout_s`` without a command (DriveConfig)."""
        accepted = [st.drive.set_watchdog(timeout_s) for st in self._state.values()]
        for st in self._state.values():
            st.drive.lost = ""  # what a restart lost (the watchdog) is set again
        return max((a for a in accepted if a is not None), default=None)

    def close(self) -> None:
        """Stop running laws (the nodes then hold or time out); release the bus."""
        with self._lock:
            for st in self._state.values():
                st.law = None
        for joint, st in self._state.items():
            listener = self._listeners[joint]
            if listener in st.drive.listeners:
                st.drive.listeners.remove(listener)
        self.network.close()


def _fresh(drive: HydraulicDrive) -> DriveReading | None:
    """The drive's newest reading if it arrived within one sample period, else None."""
    latest = drive.latest
    if latest is None or time.monotonic() - latest.t_host_s > drive.settings.sample_period_s:
        return None
    return latest
