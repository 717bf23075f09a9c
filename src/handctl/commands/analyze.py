"""``handctl analyze NAME``: reproductions of the seeds' tables and figures.

Each analysis is a thin command module ``handctl.commands.analyze_<name>`` providing
``main(argv, prog) -> int`` over a library module in :mod:`handctl.analysis` (or, for
the grasp tester, :mod:`handctl.grasp.tester`); it is imported only when chosen.
"""

from __future__ import annotations

import importlib

from handctl.cli_support import EXIT_USAGE, fail

#: analysis -> (module, one-line help)
ANALYSES: dict[str, tuple[str, str]] = {
    "grasp-tester": ("handctl.commands.analyze_grasp_tester",
                     "Edwards's grasp tester vs the thesis's Appendix 1 (seed 000)"),
    "srrs-workspace": ("handctl.commands.analyze_srrs_workspace",
                       "3-RRS hand: friction-stable workspace and transmission index (seed 002)"),
    "ruth-map": ("handctl.commands.analyze_ruth_map",
                 "RUTH five-bar palm: workspace, manipulation map, Table 1 (seed 003)"),
    "grasp-forces": ("handctl.commands.analyze_grasp_forces",
                     "grasp-force distribution, placement and 4-finger regrasping (seed 004)"),
    "grasp-range": ("handctl.commands.analyze_grasp_range",
                    "two-finger tendon gripper: max x_c/l over rest angles (seed 001)"),
}


def main(argv: list[str], prog: str = "handctl analyze") -> int:
    """Dispatch to the chosen analysis."""
    if argv[:1] in (["-h"], ["--help"]):
        print(f"usage: {prog} ANALYSIS [ARGS...]\n\nanalyses:")
        for name, (_, text) in ANALYSES.items():
            print(f"  {name:<15} {text}")
        return 0
    if not argv or argv[0] not in ANALYSES:
        what = f"unknown analysis {argv[0]!r}" if argv else "no analysis given"
        return fail(prog, f"{what}; choose from {', '.join(ANALYSES)} (see --help)", EXIT_USAGE)
    name = argv[0]
    module = importlib.import_module(ANALYSES[name][0])
    result: int = module.main(argv[1:], prog=f"{prog} {name}")
    return result
