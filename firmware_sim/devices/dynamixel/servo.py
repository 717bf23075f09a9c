"""One simulated Dynamixel servo: the *device* of the lewis split (state + physics).

The servo owns its control-table :class:`~.memory.Memory`, a
:class:`~.motor.GearMotor` and the firmware :class:`~.control.Controller`.
Time advances only through ``process(dt)`` (:mod:`.physics`: fixed 1 ms
control ticks, rest states and constant free motion skipped in closed form).

Register semantics shared by both firmware generations live here (hardware
errors and shutdown, Bus Watchdog, REG_WRITE/ACTION, reboot, factory reset);
the meaning of the individual items is in the firmware classes
(:mod:`.firmware2` for X / MX(2.0), :mod:`.firmware1` for MX(1.0)).

Backdoor (simulator truth, bypassing the protocol; :mod:`.truth`):
``read_item``, ``write_item``, ``position_rad``, ``velocity_rad_s``,
``current_a``, ``temperature_c``, ``supply_voltage_v``, ``load_torque_fn``,
``last_load_nm``, ``inject_hardware_error``; and ``muted``.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable

from protocols.dynamixel.status import ErrorNumber
from protocols.dynamixel.wire import baud_rate_bps

from .control import Controller
from .memory import ERR_ACCESS, ERR_NONE, Item, Memory, WriteRefused
from .models import ServoModel
from .motor import GearMotor
from .physics import (
    HW_ELECTRICAL_SHOCK,
    HW_INPUT_VOLTAGE,
    HW_MOTOR_ENCODER,
    HW_OVERHEATING,
    HW_OVERLOAD,
    TICK_S,
    LoadTorqueFn,
    ServoPhysics,
)
from .truth import ServoTruth

ERR_RESULT_FAIL = int(ErrorNumber.RESULT_FAIL)
ERR_INSTRUCTION = int(ErrorNumber.INSTRUCTION)
ERR_DATA_LIMIT = int(ErrorNumber.DATA_LIMIT)


class SimulatedServo(ServoTruth, ServoPhysics):
    """A servo on the simulated bus. Subclasses give the control-table semantics."""

    #: item names the generic code needs (overridden by firmware1)
    TORQUE_ENABLE = "Torque Enable"
    SHUTDOWN = "Shutdown"
    REGISTERED = "Registered Instruction"
    TEMPERATURE_LIMIT = "Temperature Limit"
    STATUS_RETURN_LEVEL = "Status Return Level"
    RETURN_DELAY = "Return Delay Time"
    BAUD_RATE = "Baud Rate"

    def __init__(self, model: ServoModel, items: list[Item], *, servo_id: int,
                 on_access: Callable[[], None] | None = None,
                 lock: threading.RLock | None = None) -> None:
        self.model = model
        self.lock = lock or threading.RLock()
        self.memory = Memory(items)
        self.motor = GearMotor(model.motor)
        self.on_access = on_access or (lambda: None)
        #: called when ID, protocol or baud rate change (who hears what on the line)
        self.on_topology_change: Callable[[], None] = lambda: None
        self._topology: tuple[int, int, int] | None = None
        self.muted = False
        #: fault: this servo's statuses stop after their first half (the rest of the
        #: transmission, later servos of a chain included, never reaches the line)
        self.truncates = False
        self._supply_v = model.motor.nominal_voltage_v
        self.sim_time_s = 0.0
        self.boot_until_s = 0.0
        self._load_fn: LoadTorqueFn | None = None
        self._last_load_nm = 0.0
        self._carry_s = 0.0
        self._settled = False
        self._present_dirty = True
        self._polled = False  # Present* read since they were last brought up to date
        self._overload_s = 0.0
        self._registered: tuple[int, bytes] | None = None
        self._backup: dict[str, int] | None = None
        self.packets_seen = 0
        self._hw_errors = 0
        self._saturated_at_rest = False
        self._init_firmware()
        self.memory.set(self.id_item, servo_id)
        self.memory.set("Firmware Version", model.firmware_version)
        self._refresh_cache()
        lo, hi = self.memory.span(self.PRESENT_ITEMS) if self.PRESENT_ITEMS else (0, 0)
        self._present_lo, self._present_hi = lo, hi
        #: address -> size of the STEADY_ITEMS (goal writes a control loop repeats)
        self._steady_sizes = {self.memory.items[n].address: self.memory.items[n].size
                              for n in self.STEADY_ITEMS if n in self.memory.items}
        self.boot()

    # ------------------------------------------------------------------ hooks
    id_item = "ID"

    ctrl: Controller

    def _init_firmware(self) -> None:
        """Create ``self.ctrl`` and the unit constants (firmware classes)."""
        raise NotImplementedError

    def _apply(self, item: Item, value: int) -> None:
        """Side effects of a host write of ``item`` (already stored)."""
        raise NotImplementedError

    def _refresh_present(self) -> None:
        """Copy the simulated state into the read-only Present* items."""
        raise NotImplementedError

    def _on_boot(self) -> None:
        """Firmware-specific part of power-up / reboot."""
        raise NotImplementedError

    def _goal_blocked(self, item: Item) -> bool:
        """True if ``item`` is a goal item frozen by a Bus Watchdog error."""
        return False

    # ------------------------------------------------------------ identity
    #: items copied into Present* by _refresh_present (firmware classes)
    PRESENT_ITEMS: tuple[str, ...] = ()

    #: items whose values _refresh_cache keeps in attributes
    CACHED_ITEMS = frozenset(("ID", "Torque Enable", "Status Return Level", "Return Delay Time",
                              "Baud Rate", "Protocol Type", "Secondary(Shadow) ID",
                              "Temperature Limit", "Min Voltage Limit", "Max Voltage Limit"))

    def _refresh_cache(self) -> None:
        """Re-read the items the hot paths use; call after any change of the table."""
        mem = self.memory
        self._id = mem.get(self.id_item)
        self._torque = mem.get(self.TORQUE_ENABLE) != 0
        self._srl = mem.get(self.STATUS_RETURN_LEVEL)
        self._return_delay_s = mem.get(self.RETURN_DELAY) * 2e-6 + self.model.processing_time_s
        self._baud_bps = baud_rate_bps(mem.get(self.BAUD_RATE), self.model.info.protocol)
        self._protocol = self._read_protocol()
        self._shadow_id = self._read_shadow_id()
        self._temperature_limit_c = mem.get(self.TEMPERATURE_LIMIT)
        self._voltage_limits_01v = (mem.get("Min Voltage Limit"), mem.get("Max Voltage Limit"))
        topology = (self._id, self._protocol, self._baud_bps)
        if topology != self._topology:
            self._topology = topology
            self.on_topology_change()

    def _read_protocol(self) -> int:
        return 2

    def _read_shadow_id(self) -> int:
        return -1

    @property
    def id(self) -> int:
        return self._id

    @property
    def status_return_level(self) -> int:
        return self._srl

    @property
    def shadow_id(self) -> int:
        """Secondary(Shadow) ID, or -1 if none."""
        return self._shadow_id

    @property
    def model_number(self) -> int:
        return self.memory.get("Model Number")

    @property
    def firmware_version(self) -> int:
        return self.memory.get("Firmware Version")

    @property
    def torque_on(self) -> bool:
        return self._torque

    @property
    def hardware_error(self) -> int:
        """Latched hardware error bits (Hardware Error Status layout)."""
        return self._hw_errors

    def _store_hw_errors(self) -> None:
        """Mirror the latched bits into the control table (firmware classes)."""

    @property
    def available(self) -> bool:
        """False while muted or still booting: the servo does not answer."""
        return not self.muted and self.sim_time_s >= self.boot_until_s

    def _set_supply(self, volts: float) -> None:
        """Tell the controller the new bus voltage (firmware classes)."""
        self.ctrl.supply_voltage_v = volts

    # ------------------------------------------------------------ lifecycle
    def boot(self) -> None:
        """Power-up / REBOOT: RAM to defaults, errors cleared, EEPROM kept."""
        eeprom = self.memory.snapshot_eeprom()
        self.memory.load_defaults()
        for name, value in eeprom.items():
            self.memory.set(name, value)
        self._registered = None
        self._overload_s = 0.0
        self._hw_errors = 0
        self._refresh_cache()
        self._on_boot()
        self._refresh_cache()
        self.unsettle()

    def reboot(self) -> None:
        """REBOOT instruction: restart after the boot time (answers nothing meanwhile)."""
        self.boot()
        self.boot_until_s = self.sim_time_s + self.model.boot_time_s

    def factory_reset(self, keep: tuple[str, ...]) -> None:
        """FACTORY_RESET: EEPROM to defaults except the items in ``keep``, then reboot."""
        kept = {name: self.memory.get(name) for name in keep}
        self.memory.load_defaults()
        for name, value in kept.items():
            self.memory.set(name, value)
        self.reboot()

    # ------------------------------------------------------------ host access
    def host_read(self, address: int, length: int) -> bytes:
        """READ as the firmware serves it; raises WriteRefused(Access Error)."""
        if (address < self._present_hi and address + length > self._present_lo) \
                or self.memory.touches_indirect(address, length):
            if self._present_dirty or self._reads_clock_items(address, length):
                self._refresh_present()
            self._polled = True
        return self.memory.read(address, length)

    def _reads_clock_items(self, address: int, length: int) -> bool:
        """True if a read of ``length`` bytes at ``address`` covers an item that moves
        with time alone (without a physics tick: Realtime Tick, the temperature), so
        that Present* must be refreshed even when nothing else changed. Conservative
        here; the X / MX(2.0) firmware narrows it."""
        return True

    def prepare_present(self) -> None:
        """Bring the Present* items up to the physics now, if the host has been reading
        them: the bus calls it in idle time (while a reply is on the modelled wire), so
        the next read finds them current instead of computing them before it can answer.
        The values are those a read would compute at this simulated instant."""
        if self._polled and self._present_dirty:
            self._refresh_present()
            self._polled = False

    def check_write(self, address: int, data: bytes) -> list[tuple[Item, int]]:
        """Validate a host write; raises :class:`WriteRefused`."""
        plan = self.memory.plan_write(address, data, torque_on=self.torque_on)
        for item, value in plan:
            if self._goal_blocked(item):
                raise WriteRefused(4, f"{item.name!r} is read-only after a Bus Watchdog error")
            self._check_limits(item, value)
        return plan

    def _check_limits(self, item: Item, value: int) -> None:
        """Firmware limits that depend on other items (Data Limit Error)."""

    def host_write(self, address: int, data: bytes) -> None:
        """WRITE: check then store and apply; raises :class:`WriteRefused`."""
        self.commit(self.check_write(address, data))

    def group_write(self, address: int, data: bytes) -> None:
        """The write of a SYNC/BULK_WRITE (no status: a refused write is simply dropped)."""
        size = self._steady_sizes.get(address)
        if (size == len(data) and self._torque
                and self.memory.data[address:address + size] == data):
            return  # a goal written again while torque is on: nothing changes (see commit)
        with contextlib.suppress(WriteRefused):
            self.commit(self.check_write(address, data))

    #: items whose rewrite with the value they hold changes nothing while torque is on
    #: (a goal written again: the firmware re-plans the same trajectory)
    STEADY_ITEMS: frozenset[str] = frozenset()

    def commit(self, plan: list[tuple[Item, int]]) -> None:
        """Store and apply a checked write."""
        if len(plan) == 1:
            self._commit_one(*plan[0])
            return
        if self._torque and all(item.name in self.STEADY_ITEMS
                                and self.memory.get(item.name) == value for item, value in plan):
            return  # a control loop holding its goals: nothing moves, the servo may stay at rest
        for item, value in plan:
            self.memory.put(item, value)
        cached = any(item.name in self.CACHED_ITEMS for item, _ in plan)
        if cached:
            self._refresh_cache()
        for item, value in plan:
            self._apply(item, value)
        # _apply may switch torque itself (Drive Mode bit 3: torque on by goal update).
        if cached or self._torque != (self.memory.get(self.TORQUE_ENABLE) != 0):
            self._refresh_cache()
        self.unsettle()

    def _commit_one(self, item: Item, value: int) -> None:
        """:meth:`commit` of a one-item plan (a SYNC_WRITE's goal: the common case),
        the same steps without building generators for one element."""
        name = item.name
        if self._torque and name in self.STEADY_ITEMS and self.memory.get(name) == value:
            return  # a control loop holding its goal: nothing moves
        self.memory.put(item, value)
        cached = name in self.CACHED_ITEMS
        if cached:
            self._refresh_cache()
        self._apply(item, value)
        if cached or self._torque != (self.memory.get(self.TORQUE_ENABLE) != 0):
            self._refresh_cache()
        self.unsettle()

    def reg_write(self, address: int, data: bytes) -> None:
        """REG_WRITE: check now, hold until ACTION; Registered Instruction = 1."""
        self.check_write(address, data)
        self._registered = (address, bytes(data))
        self.memory.set(self.REGISTERED, 1)

    def action(self) -> int:
        """ACTION: run the registered write. Returns an error number (2 if none held)."""
        if self._registered is None:
            return ERR_INSTRUCTION
        address, data = self._registered
        self._registered = None
        self.memory.set(self.REGISTERED, 0)
        try:
            self.host_write(address, data)
        except WriteRefused as exc:
            return exc.error
        return ERR_NONE

    def backup(self, restore: bool) -> int:
        """CONTROL_TABLE_BACKUP store/restore of the EEPROM; torque must be off."""
        if self.torque_on:
            return ERR_RESULT_FAIL
        if not restore:
            self._backup = self.memory.snapshot_eeprom()
            if "Backup Ready" in self.memory.items:
                self.memory.set("Backup Ready", 1)
            return ERR_NONE
        if self._backup is None:
            return ERR_RESULT_FAIL
        for name, value in self._backup.items():
            if name not in ("Model Number", "Model Information", "Firmware Version"):
                self.memory.set(name, value)
        self.reboot()
        return ERR_NONE

    def clear_multi_turn(self) -> int:
        """CLEAR: fold the multi-turn position into one turn; Result Fail while moving."""
        return ERR_INSTRUCTION

    @property
    def protocol(self) -> int:
        """Protocol the servo currently speaks (1 or 2)."""
        return self._protocol

    @property
    def baud_bps(self) -> int:
        """Bit rate selected by the Baud Rate item."""
        return self._baud_bps

    @property
    def return_delay_s(self) -> float:
        """Return Delay Time (2 µs units) plus the firmware's processing time, s."""
        return self._return_delay_s

    def status_error(self, error: int) -> int:
        """ERR byte: error number plus the Alert bit while a hardware error is latched."""
        return error | (0x80 if self.hardware_error else 0)

    # ------------------------------------------------------------ hardware errors
    def _raise_hardware_error(self, bits: int) -> None:
        self._hw_errors |= bits
        self._store_hw_errors()
        if bits & self.memory.get(self.SHUTDOWN) and self.torque_on:
            self.memory.set(self.TORQUE_ENABLE, 0)
            self._refresh_cache()
            self._apply(self.memory.items[self.TORQUE_ENABLE], 0)
        self.unsettle()

    @property
    def shut_down(self) -> bool:
        """True while a hardware error in the Shutdown mask keeps torque off."""
        return bool(self.hardware_error & self.memory.get(self.SHUTDOWN))

    def note_packet(self) -> None:
        """An instruction packet involving this servo arrived (counted in packets_seen)."""
        self.packets_seen += 1

    def feed_watchdog(self) -> None:
        """An instruction packet crossed the bus: restart the Bus Watchdog period
        ("the communication is defined as all the Instruction Packet" [inc:buswatchdog])."""


__all__ = ["ERR_ACCESS", "HW_ELECTRICAL_SHOCK", "HW_INPUT_VOLTAGE", "HW_MOTOR_ENCODER",
           "HW_OVERHEATING", "HW_OVERLOAD", "TICK_S", "SimulatedServo", "WriteRefused"]
