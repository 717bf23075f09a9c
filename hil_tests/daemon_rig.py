"""What the daemon's HIL tests drive: three position-controlled Dynamixel servos as a
hand, and a small joint-level supervisor.

The servos are the real ``DynamixelActuators`` over a ``DynamixelBus`` (a pty to
the simulator or a real port; no mocks between the daemon and the servos), in
position mode with joint = shaft angle. Until the hand modules
(``handctl.hands.srrs`` ...) are on main, :class:`JointSupervisor` is an honest
supervisor with no grasp sequence: it holds, accepts ``stop``, and moves joints
to a requested position with every value checked through ``hand.check`` before
it is accepted.

:data:`RIG_MODULE` has the shape of a hand module (``load_profile``,
``build``), so the real :class:`~handctl.daemon.service.Daemon` and
``handctl daemon`` run over it (``hil_tests/daemon/rig_daemon.py``).
"""

from __future__ import annotations

import queue
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Literal

from handctl.actuator import Setpoint
from handctl.drivers.dynamixel import DynamixelBus, DynamixelError
from handctl.drivers.dynamixel.actuators import DynamixelActuators
from handctl.drivers.dynamixel.joints import DynamixelJoint
from handctl.errors import LimitError
from handctl.hands.base import Hand
from handctl.supervisor.api import Decision, Event, Observation, RequestError
from protocols.dynamixel.items import OperatingMode

#: joint limits of the rig's servos, rad of shaft angle (a fresh simulated XM430 rests at 0)
LOWER_RAD, UPPER_RAD = 0.0, 5.0
IDS = (1, 2, 3)


def dxl_group(endpoint: str, ids: tuple[int, ...] = IDS, *,
              safe_state: Literal["hold", "torque_off"] = "torque_off") -> DynamixelActuators:
    """The rig's servos as ``DynamixelActuators``: position mode, joint = shaft angle (rad,
    zero 0), limits :data:`LOWER_RAD`..:data:`UPPER_RAD`."""
    # 20 ms of host latency: the simulator may share this process (and its GIL)
    bus = DynamixelBus(endpoint, 1_000_000, 2, host_latency_s=0.02, retries=1)
    try:
        # a simulator that has just printed READY on a loaded machine may take a moment
        # to answer its first packet
        deadline = time.monotonic() + 3.0
        for i in ids:
            while True:
                try:
                    bus.ping(i)
                    break
                except DynamixelError:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.05)
        # Return Delay Time 0 (EEPROM; torque is off at start-up): the default 500 µs per
        # servo would make a 3-servo sync read take 2 ms of a 5 ms cycle.
        for i in ids:
            if bus.read(i, "Torque Enable") == 0 and bus.read(i, "Return Delay Time"):
                bus.write(i, "Return Delay Time", 0)
        bus.return_delay_s = 0.0
        joints = [DynamixelJoint(f"j{i}", i, LOWER_RAD, UPPER_RAD, mode=OperatingMode.POSITION,
                                 model="XM430-W350") for i in ids]
        return DynamixelActuators(bus, joints, name="dxl", safe_state=safe_state)
    except BaseException:
        bus.close()
        raise


class RigHand(Hand):
    name = "rig"


def load_profile(path: str | Path) -> dict[str, Any]:
    """The rig's few settings: ``loop_rate_hz`` from the file, the rest fixed."""
    from handctl.config import load_toml

    rate = float(load_toml(path).get("loop_rate_hz", 200.0))
    return {"endpoint": "serial:/dev/ttyUSB0", "rate_hz": rate, "safe_state": "torque_off"}


def build(profile: Mapping[str, Any], endpoints: Mapping[str, str] | None = None) -> Hand:
    endpoint = (endpoints or {}).get("dynamixel") or (endpoints or {}).get("dxl") \
        or profile["endpoint"]
    group = dxl_group(endpoint, safe_state=profile["safe_state"])
    return RigHand({"dxl": group}, loop_rate_hz=profile["rate_hz"],
                   safe_state=profile["safe_state"])


RIG_MODULE = SimpleNamespace(load_profile=load_profile, build=build)

#: the script that runs ``handctl daemon`` over the rig (subprocess tests, benchmark)
RIG_DAEMON = Path(__file__).resolve().parent / "daemon" / "rig_daemon.py"


def rig_daemon_cmd(*args: str) -> list[str]:
    """argv of a ``handctl daemon`` process over the rig."""
    return [sys.executable, str(RIG_DAEMON), *args]


def profile_file(directory: Path, rate_hz: float = 200.0) -> Path:
    """A profile naming the rig's loop rate (the rig has no file of its own)."""
    path = directory / "rig.toml"
    path.write_text(f'name = "rig"\nloop_rate_hz = {rate_hz}\n')
    return path


class JointSupervisor:
    """Hold; ``move_to {"pose": {joint: rad}}`` checked by ``hand.check``; ``stop``.

    There is no grasp sequence: ``grasp``, ``release`` and ``rotate`` are refused
    with a RequestError saying so. As the Supervisor contract says, ``request`` runs on
    the daemon's slow-work thread: it validates there and queues the change, which the
    next ``step`` (loop thread) applies. (It used to change the state at once: a
    ``stop`` between its two writes left a step with "moving" and no target, found by
    the 10⁴-request fuzz in CI.)
    """

    def __init__(self, hand: Hand, tolerance_rad: float = 0.02,
                 tolerance_m: float = 0.0005) -> None:
        self.hand = hand
        self.tolerance = {j.name: tolerance_rad if j.unit == "rad" else tolerance_m
                          for j in hand.joints}
        self.state = "idle"
        self.target: dict[str, float] = {}
        self.events: list[Event] = []
        self.accepted = 0
        self.t_s = 0.0
        #: changes accepted by ``request`` (slow-work thread), applied by ``step``
        self._pending: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()

    def request(self, method: str, params: Mapping[str, Any]) -> dict[str, Any]:
        if method == "stop":
            self._pending.put(self._apply_stop)
            return {"state": "holding"}
        if method != "move_to":
            raise RequestError(method, None, "the joint-level test supervisor has no such "
                                             "sequence")
        pose = params.get("pose")
        if not isinstance(pose, dict) or not pose:
            raise RequestError(method, "pose", "must be an object {joint: position_rad}")
        setpoints = {}
        for name, value in pose.items():
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise RequestError(method, f"pose.{name}", f"{value!r} is not a number")
            setpoints[str(name)] = Setpoint(position=float(value))
        try:
            self.hand.check(setpoints)
        except LimitError as exc:
            raise RequestError(method, f"pose.{exc.unit}" if exc.unit else "pose",
                               exc.why) from None
        target = {k: float(v) for k, v in pose.items()}
        self.accepted += 1
        self._pending.put(lambda: self._apply_move(target))
        return {"target": target}

    def _apply_stop(self) -> None:
        self.target = {}
        self._go("holding", "stop requested")

    def _apply_move(self, target: dict[str, float]) -> None:
        self.target = target
        self._go("moving", "move_to accepted", target=dict(target))

    def _go(self, state: str, why: str, **values: Any) -> None:
        if state != self.state:
            self.events.append(Event(self.t_s, "transition", why, self.state, state, values))
            self.state = state

    def step(self, obs: Observation) -> Decision:
        self.t_s = obs.t_s
        while True:
            try:
                self._pending.get_nowait()()
            except queue.Empty:
                break
        setpoints: dict[str, Setpoint] = {}
        if self.state == "moving":
            index = {n: i for i, n in enumerate(obs.state.joints)}
            errors = {n: abs(float(obs.state.sample.position[index[n]]) - v)
                      for n, v in self.target.items()}
            if all(e <= self.tolerance[n] for n, e in errors.items()):
                self._go("holding", "target reached", error_rad=max(errors.values()))
            else:
                setpoints = {n: Setpoint(position=v) for n, v in self.target.items()}
        events, self.events = tuple(self.events), []
        return Decision(setpoints=setpoints, events=events, status=self.state)

    def status(self) -> dict[str, Any]:
        return {"state": self.state, "target": self.target, "accepted": self.accepted}

    def graph(self, fmt: str = "mermaid") -> str:
        return "stateDiagram-v2\n  idle --> moving\n  moving --> holding\n  holding --> moving"


# -- a two-bus rig: the three servos and three TUM drive nodes on CAN -----------------
TUM_PROFILE = Path(__file__).resolve().parents[1] / "configs" / "tum.toml"
CAN_JOINTS = ("f1_basic_1", "f1_basic_2", "f1_middle")


def build_two_bus(profile: Mapping[str, Any], endpoints: Mapping[str, str] | None = None
                  ) -> Hand:
    """``dxl`` (the servos, endpoint ``dynamixel``) and ``can`` (drives 1-3 of the TUM
    profile on the hydraulic simulator's slcan endpoint ``can``): two owner threads."""
    from handctl.drivers.hydraulic import DriveNetwork
    from handctl.drivers.hydraulic_actuators import HydraulicActuators
    from handctl.hands.tum import load_profile as load_tum
    from handctl.transports.can_bus import CanBus

    eps = endpoints or {}
    dxl = dxl_group(eps["dynamixel"], safe_state="torque_off")
    tum = load_tum(TUM_PROFILE)
    try:
        network = DriveNetwork(CanBus(eps["can"]))
        drives = {n: tum.make_drive(network, n) for n in CAN_JOINTS}
        can_group = HydraulicActuators(network, drives, tum.limits.to_limits(), name="can",
                                       safe_state="torque_off")
    except BaseException:
        dxl.close()
        raise
    return RigHand({"dxl": dxl, "can": can_group}, loop_rate_hz=profile["rate_hz"],
                   safe_state="torque_off")


TWO_BUS_MODULE = SimpleNamespace(load_profile=load_profile, build=build_two_bus)


# -- the 3-RRS hand from configs/srrs.toml, for the real SrrsSupervisor ----------------
SRRS_PROFILE = Path(__file__).resolve().parents[1] / "configs" / "srrs.toml"
_MODES = {"position": OperatingMode.POSITION, "current_position":
          OperatingMode.CURRENT_BASED_POSITION}


def load_srrs(path: str | Path) -> dict[str, Any]:
    """The joint tables and policies of a 3-RRS profile (a stopgap until
    ``handctl.hands.srrs`` exists: read directly, no mechanism model)."""
    from handctl.config import load_toml

    return load_toml(path)


def build_srrs(profile: Mapping[str, Any], endpoints: Mapping[str, str] | None = None) -> Hand:
    """The three fingers as ``DynamixelActuators`` in the profile's mode, joint =
    sign · (shaft − zero), named ``srrs`` so ``handctl.supervisor.build`` picks the
    real SrrsSupervisor."""
    import math as _math

    bus_cfg = profile["bus"]["dxl"]
    endpoint = (endpoints or {}).get("dxl") or (endpoints or {}).get("dynamixel") \
        or bus_cfg["endpoint"]
    bus = DynamixelBus(endpoint, bus_cfg.get("baud", 1_000_000), 2, host_latency_s=0.02,
                       retries=1)
    try:
        joints = []
        for name, j in profile["joint"].items():
            bus.ping(j["id"])
            if bus.read(j["id"], "Return Delay Time") and not bus.read(j["id"], "Torque Enable"):
                bus.write(j["id"], "Return Delay Time", 0)
            joints.append(DynamixelJoint(
                name, j["id"], _math.radians(j["lower_deg"]), _math.radians(j["upper_deg"]),
                mode=_MODES[j.get("mode", "position")], effort_limit=j.get("max_current_a"),
                zero=_math.radians(j.get("zero_deg", 0.0)), reversed=j.get("sign", 1) < 0,
                model=j.get("model")))
        bus.return_delay_s = 0.0
        group = DynamixelActuators(bus, joints, name="dxl", safe_state=profile["safe_state"])
    except BaseException:
        bus.close()
        raise
    hand = Hand({"dxl": group}, loop_rate_hz=profile["loop_rate_hz"],
                safe_state=profile["safe_state"])
    hand.name = "srrs"
    return hand


SRRS_MODULE = SimpleNamespace(load_profile=load_srrs, build=build_srrs)


def wait_for(cond: Callable[[], Any], timeout_s: float = 10.0,
             what: str = "condition") -> Any:
    """Poll ``cond`` every 10 ms until it returns something true (returned), else fail
    naming ``what``. The HIL tests' one wait: generous bounds, because the suite loads
    the machine and these tests are about behaviour, not timing."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = cond()
        if value:
            return value
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")
