"""A bus that does not answer this cycle keeps the hardware faults its last read reported.

A bus busy with a job (a recovery: reboot, restore) contributes its last sample with
a "still busy" fault; the hardware fault of that last read must stay in it, or the
supervisor's ``recovery_done`` (no hardware fault from the rebooted unit) could pass
while the recovery is still running (found with the TUM hand's hung-drive recovery).
"""

from __future__ import annotations

import time

from daemon_rig import RigHand, dxl_group

from handctl.daemon.plant import Plant


def test_a_busy_bus_keeps_the_hardware_fault_of_its_last_read() -> None:
    from firmware_sim.devices.dynamixel import SimulatedDynamixelBus
    from firmware_sim.devices.dynamixel.servo import HW_OVERHEATING

    sim = SimulatedDynamixelBus(model="XM430-W350", ids=[1, 2, 3], baud=1_000_000)
    try:
        group = dxl_group(sim.path)
        sim.servos[2].inject_hardware_error(HW_OVERHEATING)  # after the rig's set-up
        plant = Plant(RigHand({"dxl": group}, loop_rate_hz=100.0, safe_state="torque_off"))
        try:
            samples, died = plant.read(time.monotonic() + 0.5, 0.0005)
            assert not died
            hardware = [f for f in samples["dxl"].faults if f.kind == "hardware"]
            assert [f.joint for f in hardware] == ["j2"], samples["dxl"].faults
            # the bus is busy with a slow job (as with a recovery): this cycle's read is not
            # made, the last sample stands in for it with the hardware fault kept
            owner = plant.owners["dxl"]
            job = owner.submit(lambda g: time.sleep(0.3), "recovering j2")
            t_end = time.monotonic() + 2.0
            while owner.current is None and time.monotonic() < t_end:
                time.sleep(0.001)  # the owner thread has picked the job up
            samples, _ = plant.read(time.monotonic() + 0.01, 0.0005)
            kinds = sorted(f.kind for f in samples["dxl"].faults)
            assert kinds == ["hardware", "timeout"], samples["dxl"].faults
            assert any("still recovering j2" in f.message for f in samples["dxl"].faults)
            job.wait(time.monotonic() + 2.0)
        finally:
            plant.close()
    finally:
        sim.close()
