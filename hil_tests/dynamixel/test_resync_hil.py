"""Issue 9 item 3 through the pty: one dropped byte costs one reply, not two.

A regular SYNC_READ of three servos gets three status packets back to back. When a
byte of one is lost, that packet's LEN reaches into the next one; the parser must
resume at the next header that *starts* inside the rejected span even though it ends
after it. Before the fix it searched only inside the span, so the reply after a cut
one was lost too (measured here: 1.42 replies lost per failed read, with the fix 1.03).
"""

from __future__ import annotations

from collections.abc import Callable

from handctl.drivers.dynamixel import DynamixelError

from .conftest import DxlRig, sim_only

READS = 600
IDS = (1, 2, 3)


def test_a_dropped_byte_costs_only_its_own_reply(make_dxl: Callable[..., DxlRig],
                                                 hil_target: object) -> None:
    sim_only(hil_target)
    # 0.3 % of the reply bytes dropped, seeded: about one read in eight loses a byte,
    # almost never two in the same read
    target = make_dxl(ids=IDS, faults="drop=0.003,seed=5", retries=5)
    bus = target.driver
    for servo_id in IDS:
        bus.table(servo_id)  # learn the models (retried)
    bus.retries = 0  # every loss is visible, none hidden by a retry
    failed = lost = 0
    for _ in range(READS):
        try:
            values = bus.sync_read(list(IDS), "Present Position")
        except DynamixelError as exc:
            partial = getattr(exc, "partial", None) or {}
            assert exc.servo_id in IDS and exc.servo_id not in partial
            failed += 1
            lost += len(IDS) - len(partial)
        else:
            assert set(values) == set(IDS)
    assert failed >= 20, f"the fault must cut some reads ({failed} of {READS})"
    # A read can lose two bytes (two replies) now and then; a parser that loses the
    # reply after every cut one averages about 1.4.
    per_read = lost / failed
    print(f"\n{failed} of {READS} reads cut, {per_read:.2f} replies lost per cut read")
    assert per_read <= 1.15
