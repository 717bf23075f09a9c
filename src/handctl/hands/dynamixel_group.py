"""A hand's Dynamixel joints from its profile: the joint table and the opened group.

Shared by the RUTH and 3-RRS hands (both one Dynamixel bus). Profile units
(degrees, A, degrees/s, the servo's zero and sign) become the driver's
:class:`~handctl.drivers.dynamixel.joints.DynamixelJoint` (rad, A, rad/s);
:func:`joint_table` is the pure part (what the supervisor and the offline
hand see), :func:`open_groups` opens each bus at the profile's endpoint or
the one given for the bus's name.

The bus table's ``return_delay_us`` is what the servos' Return Delay Time is
set to and what every reply deadline assumes (a servo at the factory 500 µs
answers 0.5 ms later than a 0 µs bus expects, and a three-servo sync read
then spends 1.5 ms more per cycle): :class:`ProfileDynamixelActuators`
reports a servo set otherwise in :meth:`~ProfileDynamixelActuators.verify`
and sets it in :meth:`~ProfileDynamixelActuators.enable` (an EEPROM item:
written with torque off, before the torque comes on).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from handctl.actuator import Joint, SafeState
from handctl.drivers.dynamixel.actuators import DynamixelActuators
from handctl.drivers.dynamixel.bus import DynamixelBus
from handctl.drivers.dynamixel.errors import DynamixelError
from handctl.drivers.dynamixel.joints import DynamixelJoint
from handctl.hands.base import substitute
from handctl.hands.profile import CommonProfile, DynamixelBusSection, feedback_age_s
from handctl.hands.profile_joints import MODES, DynamixelJointSection


class ProfileDynamixelActuators(DynamixelActuators):
    """:class:`DynamixelActuators` that also hold the servos to the bus's Return Delay Time."""

    def __init__(self, bus: DynamixelBus, joints: Sequence[DynamixelJoint], *,
                 return_delay_us: float, safe_state: SafeState = "hold",
                 max_feedback_age_s: float = 0.1) -> None:
        super().__init__(bus, joints, safe_state=safe_state,
                         max_feedback_age_s=max_feedback_age_s)
        #: the Return Delay Time the profile sets, raw (2 µs units)
        self.return_delay_raw = round(return_delay_us / 2.0)

    def _wrong_delays(self, skip: set[str]) -> dict[int, int]:
        """servo id -> its Return Delay Time (raw), where it is not the profile's."""
        out = {}
        for j in self.config:
            if j.name in skip:
                continue
            try:
                raw = self.bus.read(j.servo_id, "Return Delay Time")
            except DynamixelError:
                continue  # verify() reports the servo itself
            if raw != self.return_delay_raw:
                out[j.servo_id] = raw
        return out

    def verify(self) -> list[str]:
        """The driver's checks, and each servo's Return Delay Time against the profile's."""
        problems = super().verify()
        # a servo that is missing or another model: its Return Delay Time means nothing
        reported = {p.split(" ")[1] for p in problems
                    if p.startswith("joint ") and "Operating Mode" not in p}
        names = {j.servo_id: j.name for j in self.config}
        for sid, raw in self._wrong_delays(reported).items():
            problems.append(f"joint {names[sid]} (servo {sid}): Return Delay Time {2 * raw} "
                            f"µs, the profile's bus says {2 * self.return_delay_raw} µs "
                            "(enable() sets it)")
        return problems

    def enable(self) -> None:
        """Return Delay Time as the profile says (torque off: EEPROM), then the driver's
        bumpless enable."""
        for sid in self._wrong_delays(set()):
            self.bus.write(sid, "Torque Enable", 0)
            self.bus.write(sid, "Return Delay Time", self.return_delay_raw)
        super().enable()


def driver_joints(joints: Mapping[str, DynamixelJointSection],
                  order: Sequence[str]) -> list[DynamixelJoint]:
    """The driver's joints, in ``order`` (the hand's joint names)."""
    out = []
    for name in order:
        j = joints[name]
        out.append(DynamixelJoint(
            name, j.id, math.radians(j.lower_deg), math.radians(j.upper_deg),
            mode=MODES[j.mode], effort_limit=j.max_current_a,
            velocity_limit=None if j.max_velocity_deg_s is None
            else math.radians(j.max_velocity_deg_s),
            zero=math.radians(j.zero_deg), reversed=j.sign == -1, model=j.model))
    return out


def joint_table(joints: Mapping[str, DynamixelJointSection],
                order: Sequence[str]) -> dict[str, tuple[Joint, ...]]:
    """bus name -> the contract's joints on it (pure: nothing is opened)."""
    tables: dict[str, list[Joint]] = {}
    for dj in driver_joints(joints, order):
        bus = joints[dj.name].bus
        tables.setdefault(bus, []).append(dj.contract_joint(bus))
    return {bus: tuple(js) for bus, js in tables.items()}


def open_groups(common: CommonProfile, joints: Mapping[str, DynamixelJointSection],
                order: Sequence[str], endpoints: Mapping[str, str] | None
                ) -> tuple[dict[str, ProfileDynamixelActuators], dict[str, str]]:
    """Open every Dynamixel bus the joints name and wrap its joints (in ``order``);
    returns bus name -> group and bus name -> the endpoint opened. A bus that fails
    to open closes the ones already open."""
    groups: dict[str, ProfileDynamixelActuators] = {}
    opened: dict[str, str] = {}
    try:
        for bus in dict.fromkeys(joints[n].bus for n in order):
            section = common.bus[bus]
            assert isinstance(section, DynamixelBusSection)
            endpoint = substitute(endpoints, bus, section.endpoint)
            port = DynamixelBus(endpoint, section.baud, section.protocol,
                                host_latency_s=section.host_latency_ms / 1e3,
                                return_delay_s=section.return_delay_us / 1e6,
                                retries=section.retries)
            try:
                mine = [n for n in order if joints[n].bus == bus]
                groups[bus] = ProfileDynamixelActuators(
                    port, driver_joints(joints, mine), return_delay_us=section.return_delay_us,
                    safe_state=common.safe_state, max_feedback_age_s=feedback_age_s(common))
            except BaseException:
                port.close()
                raise
            opened[bus] = endpoint
    except BaseException:
        for group in groups.values():
            group.close()
        raise
    return groups, opened
