"""The client loops of tools/bench_dynamixel.py: one control cycle of handctl or of
ROBOTIS's ``dynamixel-sdk`` on a simulator, and the alternating blocks that time them
under the same load (rate, CPU per cycle, p99 cycle time, reply lateness)."""

from __future__ import annotations

import time

from handctl.drivers.dynamixel import DynamixelBus
from handctl.transports.serial_port import WaitMode

PRESENT_POSITION, GOAL_POSITION = 132, 116


# ---------------------------------------------------------------- handctl vs SDK, one simulator
class Loop:
    """One client's control cycle on the simulator (read every servo, write every goal)."""

    name = ""
    failures = 0

    def cycle(self) -> None:
        raise NotImplementedError

    def pause(self) -> None:
        """Let another client use the port (between blocks)."""

    def timed(self) -> tuple[int, float]:
        """(replies timed, seconds late in all) so far; (0, 0) when not known."""
        return 0, 0.0


class HandctlLoop(Loop):
    name = "handctl"

    def __init__(self, bus: DynamixelBus, ids: list[int], items: list[str], fast: bool) -> None:
        self.bus = bus
        self.reader = bus.group_reader(ids, items, fast=fast)
        self.writer = bus.group_writer(ids, "Goal Position")
        self.reader.read()
        self.position = self.reader.column("Present Position")

    def cycle(self) -> None:
        try:
            self.reader.read()
            self.writer.write(self.position)  # hold where they are: goals = positions read
        except Exception:  # a missed reply counts, as for the SDK (its result code)
            self.failures += 1

    def pause(self) -> None:
        # VMIN is the tty's, shared with the SDK's descriptor on the same pty.
        self.bus.port.restore_line_settings()

    def timed(self) -> tuple[int, float]:
        return self.bus.stats.replies_timed, self.bus.stats.late_s_total


class SdkLoop(Loop):
    name = "sdk"

    def __init__(self, path: str, baud: int, ids: list[int], address: int, length: int,
                 fast: bool) -> None:
        from dynamixel_sdk import GroupSyncRead, GroupSyncWrite, PacketHandler, PortHandler

        self.port = PortHandler(path)
        if not (self.port.openPort() and self.port.setBaudRate(baud)):
            raise RuntimeError(f"dynamixel-sdk cannot open {path} at {baud}")
        ph = PacketHandler(2.0)
        self.ids, self.fast = ids, fast
        self.read = GroupSyncRead(self.port, ph, address, length)
        for i in ids:
            self.read.addParam(i)
        self.write = GroupSyncWrite(self.port, ph, GOAL_POSITION, 4)
        self._run_read()
        for i in ids:
            self.write.addParam(i, list(self._position(i).to_bytes(4, "little", signed=True)))
        self.offset = PRESENT_POSITION - address

    def _run_read(self) -> int:
        return int(self.read.fastSyncRead() if self.fast else self.read.txRxPacket())

    def _position(self, servo_id: int) -> int:
        value = int(self.read.getData(servo_id, PRESENT_POSITION, 4))
        return value - (1 << 32) if value >= 1 << 31 else value

    def cycle(self) -> None:
        if self._run_read() != 0:  # COMM_SUCCESS
            self.failures += 1
            return
        for i in self.ids:
            self.write.changeParam(i, list(self._position(i).to_bytes(4, "little", signed=True)))
        self.write.txPacket()

    def close(self) -> None:
        self.port.closePort()


def _blocks(loops: list[Loop], cycles: int, blocks: int = 4) -> dict[str, dict[str, float]]:
    """Alternate blocks of the loops (the same load for each); rate, CPU, p99 per loop."""
    per_block = max(1, cycles // blocks)
    walls: dict[str, list[float]] = {lp.name: [] for lp in loops}
    cpus: dict[str, float] = {lp.name: 0.0 for lp in loops}
    totals: dict[str, float] = {lp.name: 0.0 for lp in loops}
    for lp in loops:
        for _ in range(50):
            lp.cycle()
        lp.failures = 0
        lp.pause()
    late: dict[str, list[float]] = {lp.name: [0.0, 0.0] for lp in loops}
    for _ in range(blocks):
        for lp in loops:
            cycle, record = lp.cycle, walls[lp.name].append
            clock = time.perf_counter
            timed0, late0 = lp.timed()
            cpu0, wall0 = time.process_time(), clock()
            for _ in range(per_block):
                t = clock()
                cycle()
                record(clock() - t)
            cpus[lp.name] += time.process_time() - cpu0
            totals[lp.name] += clock() - wall0
            timed1, late1 = lp.timed()
            late[lp.name][0] += timed1 - timed0
            late[lp.name][1] += late1 - late0
            lp.pause()
    out: dict[str, dict[str, float]] = {}
    for lp in loops:
        cycle_s = sorted(walls[lp.name])
        n = len(cycle_s)
        out[lp.name] = {"rate_hz": round(n / totals[lp.name], 1),
                        "cpu_us_per_cycle": round(cpus[lp.name] / n * 1e6, 1),
                        "cpu_fraction": round(cpus[lp.name] / totals[lp.name], 3),
                        "p99_cycle_us": round(cycle_s[int(0.99 * (n - 1))] * 1e6),
                        "failed_cycles": lp.failures}
        replies, late_s = late[lp.name]
        if replies:
            # how long after its wire-time end (request, turnaround, reply on the
            # wire) the reply was complete at the host: the simulator's share of a
            # cycle plus the OS's wake-up; the rest of a cycle beyond the wire time
            # is the host's own
            out[lp.name]["reply_late_us_mean"] = round(late_s / replies * 1e6, 1)
    return out


class WaitModeLoop(HandctlLoop):
    """The handctl cycle with the port waiting one way (SerialPort.wait)."""

    def __init__(self, bus: DynamixelBus, ids: list[int], mode: WaitMode) -> None:
        super().__init__(bus, ids, ["Present Position"], False)
        self.name = self.mode = mode

    def cycle(self) -> None:
        self.bus.port.wait = self.mode
        super().cycle()

    def pause(self) -> None:
        self.bus.port.wait = "kernel"
        super().pause()


def _wait_loops(bus: DynamixelBus, ids: list[int]) -> list[Loop]:
    modes: tuple[WaitMode, ...] = ("kernel", "chunks", "spin")
    return [WaitModeLoop(bus, ids, mode) for mode in modes]
