"""``handctl daemon`` over the HIL test rig (three Dynamixel servos, joint supervisor).

Run as ``python hil_tests/daemon/rig_daemon.py --profile P --endpoints JSON ...``:
the same command-line entry point as ``handctl daemon`` (signals, READY line, exit
statuses), with the rig's hand module in place of a registered hand. Used by the
subprocess tests (kill -9, SIGTERM, systemd notify) and tools/bench_daemon.py.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from daemon_rig import RIG_MODULE

from handctl.commands.daemon import main

if __name__ == "__main__":
    argv = sys.argv[1:]
    if "--supervisor" not in argv:
        argv += ["--supervisor", "daemon_rig:JointSupervisor"]
    sys.exit(main(argv, prog="rig daemon", module=RIG_MODULE))
