"""Drive-node CAN frames of the hydraulic finger (layout in ``drive_node.dbc``).

One node per hydraulic drive (Fig. 6.6 of seeds/004: motor + gear rack +
odometer + pressure sensor at the base station). Identifiers follow the
CANopen predefined connection set so that a later move to CANopen is trivial:

* ``0x180 + node`` DriveStatus (TPDO1-like, drive -> host): rack odometer x_A
  (m, 0.1 µm steps), station pressure p (bar, 0.01 bar steps), drive state,
  motor direction (sign of the rack speed: the estimator's sgn(ẋ_F)), rolling
  counter (+1 per new sample; frozen = stale).
* ``0x200 + node`` DriveCommand (RPDO1-like, host -> drive): mode, enable,
  setpoint (rack velocity, m/s, positive = pushing oil = pressure rising),
  host rolling counter.
* ``0x280 + node`` ReferencePosition (TPDO2-like, drive -> host): finger piston
  position x_F (m) from an external position sensor, for calibrating k3/k4.
* ``0x300 + node`` DriveConfig (RPDO2-like, host -> drive, on demand): the
  command watchdog in ms (0 = off); the node answers with
* ``0x380 + node`` DriveConfigAck (TPDO3-like, drive -> host, once): the
  watchdog now in force and the DriveConfig's counter.

The frame layout is data (the DBC file, read with cantools); this module only
maps decoded signals to typed frames and refuses what does not fit. The bus
load sum is in README.md and :func:`bus_load`.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path
from typing import Any

import cantools
from cantools.database.can import Database, Message

from protocols.hydraulic.can_timing import worst_case_frame_bits
from protocols.hydraulic.packing import SignalPacker

#: The DBC file describing every drive-node frame (node 0 identifiers): the one layout.
DRIVE_DBC_PATH: Path = Path(__file__).with_name("drive_node.dbc")
#: Generated from the layout: every frame of nodes 1..127 at its real id, for generic
#: CAN tools (tools/gen_hydraulic_dbc.py writes it; a test keeps it current).
ALL_NODES_DBC_PATH: Path = Path(__file__).with_name("drive_nodes.dbc")

STATUS_BASE_ID = 0x180
COMMAND_BASE_ID = 0x200
REFERENCE_BASE_ID = 0x280
CONFIG_BASE_ID = 0x300
CONFIG_ACK_BASE_ID = 0x380
#: CANopen node ids are 1..127.
MAX_NODE_ID = 127


class FrameError(ValueError):
    """A drive frame that cannot be encoded or decoded; says which id and why."""

    def __init__(self, arbitration_id: int | None, why: str) -> None:
        self.arbitration_id = arbitration_id
        self.why = why
        where = f"CAN id {arbitration_id:#05x}" if arbitration_id is not None else "drive frame"
        super().__init__(f"{where}: {why}")


class DriveState(IntEnum):
    """Drive state reported in DriveStatus (VAL_ table of the DBC)."""

    DISABLED = 0
    ENABLED = 1
    WATCHDOG = 2  # no command within the command timeout: motor stopped
    END_STOP = 3  # rack at a travel limit
    OVERPRESSURE = 4  # pressure limit reached: motor refuses to push further
    FAULT = 5


class DriveMode(IntEnum):
    """Command mode in DriveCommand."""

    STOP = 0
    VELOCITY = 1  # setpoint = rack velocity, m/s


@dataclass(frozen=True)
class StatusFrame:
    """DriveStatus: x_A in m, pressure in bar, state, rolling counter 0..255."""

    node: int
    x_a_m: float
    pressure_bar: float
    state: DriveState
    counter: int
    motor_direction: int = 0  # -1, 0, +1: sign of the rack speed


@dataclass(frozen=True)
class CommandFrame:
    """DriveCommand: mode, setpoint (rack velocity, m/s), enable, host counter."""

    node: int
    mode: DriveMode
    setpoint: float
    enable: bool
    counter: int = 0


@dataclass(frozen=True)
class ReferenceFrame:
    """ReferencePosition: external measurement of the finger piston x_F in m."""

    node: int
    x_f_m: float
    counter: int


@dataclass(frozen=True)
class ConfigFrame:
    """DriveConfig: command watchdog in ms (0 = off), host counter."""

    node: int
    watchdog_ms: int
    counter: int = 0


@dataclass(frozen=True)
class ConfigAckFrame:
    """DriveConfigAck: the watchdog now in force (ms, 0 = off), the config's counter."""

    node: int
    watchdog_ms: int
    counter: int = 0


DriveFrame = StatusFrame | CommandFrame | ReferenceFrame | ConfigFrame | ConfigAckFrame


def _load_db() -> Database:
    db = cantools.database.load_file(str(DRIVE_DBC_PATH))
    if not isinstance(db, Database):  # pragma: no cover - the file is a DBC
        raise TypeError(f"{DRIVE_DBC_PATH} is not a CAN database")
    return db


_DB = _load_db()
_STATUS: Message = _DB.get_message_by_name("DriveStatus")
_COMMAND: Message = _DB.get_message_by_name("DriveCommand")
_REFERENCE: Message = _DB.get_message_by_name("ReferencePosition")
_CONFIG: Message = _DB.get_message_by_name("DriveConfig")
_CONFIG_ACK: Message = _DB.get_message_by_name("DriveConfigAck")
_BY_BASE: dict[int, Message] = {m.frame_id: m for m in _DB.messages}
#: Integer packers of the same layout (packing.py): the fast path; cantools decides the rest.
_PACKERS: dict[str, SignalPacker] = {m.name: SignalPacker(m) for m in _DB.messages}
#: Largest command watchdog DriveConfig can carry, ms.
WATCHDOG_MAX_MS: int = int(_CONFIG.get_signal_by_name("watchdog_ms").maximum or 0)
#: Largest rack velocity the DriveCommand setpoint signal can carry, m/s.
COMMAND_VELOCITY_MAX_M_S: float = float(_COMMAND.get_signal_by_name("setpoint").maximum or 0.0)


def drive_database() -> Database:
    """The parsed DBC (node 0 ids), e.g. for cantools' tester or a bus logger."""
    return _DB


def node_database(nodes: Iterable[int]) -> Database:
    """A DBC database with every frame of the given nodes at its real id (``DriveStatus_3``
    at 0x183, ...), for generic CAN tools: ``cantools.database.dump_file(db, "hand.dbc")``
    then ``candump can0 | cantools decode hand.dbc``."""
    messages = []
    for node in sorted(set(nodes)):
        _check_node(node)
        for base in _DB.messages:
            msg = copy.deepcopy(base)
            msg.frame_id = base.frame_id + node
            msg.name = f"{base.name}_{node}"
            messages.append(msg)
    db = Database(messages=messages, nodes=_DB.nodes, version=_DB.version)
    db.refresh()
    return db


def all_nodes_dbc_text() -> str:
    """The DBC text of :data:`ALL_NODES_DBC_PATH` (every node 1..127), from the layout."""
    # cantools writes CRLF line ends; the checked-in file uses LF like the layout.
    return node_database(range(1, MAX_NODE_ID + 1)).as_dbc_string().replace("\r\n", "\n")


def _check_node(node: int, arbitration_id: int | None = None) -> None:
    if isinstance(node, bool) or not isinstance(node, int):
        raise FrameError(arbitration_id, f"node id must be an integer, got {node!r}")
    if not 1 <= node <= MAX_NODE_ID:
        raise FrameError(arbitration_id, f"node id {node} outside 1..{MAX_NODE_ID}")


def status_id(node: int) -> int:
    """COB-ID of node's DriveStatus frame."""
    _check_node(node)
    return STATUS_BASE_ID + node


def command_id(node: int) -> int:
    """COB-ID of node's DriveCommand frame."""
    _check_node(node)
    return COMMAND_BASE_ID + node


def reference_id(node: int) -> int:
    """COB-ID of node's ReferencePosition frame."""
    _check_node(node)
    return REFERENCE_BASE_ID + node


def _encode(message: Message, base: int, node: int, signals: dict[str, Any]) -> tuple[int, bytes]:
    _check_node(node)
    arbitration_id = base + node
    for name, value in signals.items():
        kind = type(value)
        if kind is int or (kind is float and math.isfinite(value)):
            continue  # the common case, checked first (the simulator encodes 2400 a second)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise FrameError(arbitration_id, f"signal {name!r} must be a number, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise FrameError(arbitration_id, f"signal {name!r} is not finite: {value}")
    packer = _PACKERS[message.name]
    if signals.keys() == packer.signal_names:
        fast = packer.encode(signals)
        if fast is not None:
            return arbitration_id, fast
    try:
        data = message.encode(signals, scaling=True, strict=True)
    except (cantools.database.EncodeError, ValueError, KeyError, OverflowError,
            TypeError) as exc:
        raise FrameError(arbitration_id, f"cannot encode {message.name} "
                         f"{_signal_text(signals)}: {exc}") from exc
    return arbitration_id, bytes(data)


def _signal_text(signals: dict[str, Any]) -> str:
    return "(" + ", ".join(f"{k}={v!r}" for k, v in signals.items()) + ")"


def encode_status(frame: StatusFrame) -> tuple[int, bytes]:
    """DriveStatus -> (arbitration id, 7 data bytes); out-of-range values raise FrameError."""
    if frame.motor_direction not in (-1, 0, 1):
        raise FrameError(None,
                         f"motor_direction must be -1, 0 or 1, got {frame.motor_direction}")
    return _encode(_STATUS, STATUS_BASE_ID, frame.node, {
        "x_a_m": frame.x_a_m,
        "pressure_bar": frame.pressure_bar,
        "state": int(frame.state),
        "motor_direction": frame.motor_direction,
        "counter": frame.counter,
    })


def encode_command(frame: CommandFrame) -> tuple[int, bytes]:
    """DriveCommand -> (arbitration id, 4 data bytes)."""
    return _encode(_COMMAND, COMMAND_BASE_ID, frame.node, {
        "mode": int(frame.mode),
        "enable": 1 if frame.enable else 0,
        "setpoint": frame.setpoint,
        "counter": frame.counter,
    })


def encode_config(frame: ConfigFrame) -> tuple[int, bytes]:
    """DriveConfig -> (arbitration id, 3 data bytes)."""
    return _encode(_CONFIG, CONFIG_BASE_ID, frame.node, {
        "watchdog_ms": frame.watchdog_ms, "counter": frame.counter})


def encode_config_ack(frame: ConfigAckFrame) -> tuple[int, bytes]:
    """DriveConfigAck -> (arbitration id, 3 data bytes)."""
    return _encode(_CONFIG_ACK, CONFIG_ACK_BASE_ID, frame.node, {
        "watchdog_ms": frame.watchdog_ms, "counter": frame.counter})


def encode_reference(frame: ReferenceFrame) -> tuple[int, bytes]:
    """ReferencePosition -> (arbitration id, 4 data bytes)."""
    return _encode(_REFERENCE, REFERENCE_BASE_ID, frame.node, {
        "x_f_m": frame.x_f_m,
        "counter": frame.counter,
    })


def _enum(kind: type[IntEnum], value: Any, arbitration_id: int, name: str) -> Any:
    try:
        return kind(int(value))
    except ValueError:
        raise FrameError(arbitration_id, f"{name} value {value} is not one of "
                         f"{', '.join(f'{m.value}={m.name.lower()}' for m in kind)}") from None


def decode_frame(arbitration_id: int, data: bytes | bytearray) -> DriveFrame:
    """Decode any drive-node frame by its id; unknown id, bad length or values raise FrameError."""
    base = arbitration_id & ~0x7F
    node = arbitration_id & 0x7F
    message = _BY_BASE.get(base)
    if message is None or node == 0:
        bases = "/".join(f"{b:#05x}" for b in sorted(_BY_BASE))
        raise FrameError(arbitration_id, f"not a drive-node frame (expected {bases} + "
                         f"node 1..{MAX_NODE_ID})")
    if len(data) != message.length:
        raise FrameError(arbitration_id, f"{message.name} needs {message.length} data bytes, "
                         f"got {len(data)}")
    # The length is checked above: every bit pattern then decodes (the packer, as cantools).
    sig: dict[str, Any] = _PACKERS[message.name].decode(bytes(data))
    if message is _STATUS:
        direction = int(sig["motor_direction"])
        if direction not in (-1, 0, 1):
            raise FrameError(arbitration_id, f"motor_direction raw value {direction} is invalid")
        return StatusFrame(
            node=node,
            x_a_m=float(sig["x_a_m"]),
            pressure_bar=float(sig["pressure_bar"]),
            state=_enum(DriveState, sig["state"], arbitration_id, "state"),
            counter=int(sig["counter"]),
            motor_direction=direction,
        )
    if message is _COMMAND:
        return CommandFrame(
            node=node,
            mode=_enum(DriveMode, sig["mode"], arbitration_id, "mode"),
            setpoint=float(sig["setpoint"]),
            enable=bool(sig["enable"]),
            counter=int(sig["counter"]),
        )
    if message is _CONFIG:
        return ConfigFrame(node, int(sig["watchdog_ms"]), int(sig["counter"]))
    if message is _CONFIG_ACK:
        return ConfigAckFrame(node, int(sig["watchdog_ms"]), int(sig["counter"]))
    return ReferenceFrame(node=node, x_f_m=float(sig["x_f_m"]), counter=int(sig["counter"]))


def cyclic_bits_per_drive(*, include_reference: bool = False) -> int:
    """Worst-case bits one drive puts on the bus per control cycle (status + command)."""
    bits = worst_case_frame_bits(_STATUS.length) + worst_case_frame_bits(_COMMAND.length)
    if include_reference:
        bits += worst_case_frame_bits(_REFERENCE.length)
    return bits


def bus_load(n_drives: int, rate_hz: float, bitrate_bps: int, *,
             include_reference: bool = False) -> float:
    """Fraction of the bus capacity used by ``n_drives`` × (status + command) at ``rate_hz``.

    Worst-case bit stuffing, interframe space included (see can_timing). A
    value above 1.0 cannot be scheduled; keep it below ~0.7 for arbitration
    latency margin (README.md).
    """
    if n_drives < 0 or rate_hz < 0 or bitrate_bps <= 0:
        raise ValueError(f"bus_load needs n_drives >= 0, rate_hz >= 0, bitrate_bps > 0; got "
                         f"{n_drives}, {rate_hz}, {bitrate_bps}")
    bits = cyclic_bits_per_drive(include_reference=include_reference)
    return n_drives * rate_hz * bits / bitrate_bps
