"""``handctl calibrate oil``: identify a hydraulic drive's oil-model coefficients.

    handctl calibrate oil --can CHANNEL --node N --loadcell URL [--sim]
                          [--profile configs/tum.toml] [--out DIR] [--quick] [--json] ...

Presses the bending bar with drive N in cycles (several amplitudes, speeds,
pull-back depths and, with ``--bar-positions K``, bar positions the operator
sets when asked), records every sample, fits k1..k4, F_R0, c (+ offset, hose
loss), prints each coefficient with its uncertainty, the held-out RMS errors
next to a model without stiction and the held-out error per unseen speed,
amplitude and bar position, saves a Fig. 6.8-style plot and writes the
coefficients into the profile atomically, only after a good fit. ``--json``
prints the same report as one JSON document on stdout (progress stays on
stderr).

With ``--sim`` it starts ``python -m firmware_sim hydraulic`` itself and
connects to the endpoints on its READY line exactly as to hardware
(slcan pseudo-terminal, Modbus TCP on 127.0.0.1); the simulator's backdoor
plays the operator who moves the bar.

Exit statuses (the handctl convention): 0 written (or ``--no-write`` and
good); 1 a device or runtime failure, the excitation or identification
failed, or the fit was refused (nothing written); 2 usage or profile error.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import TextIO

from handctl.backdoor import SimulatorBackdoor
from handctl.calibration.excitation import ExcitationPlan
from handctl.calibration.run import (
    DEFAULT_MAX_ERROR,
    CalibrationResult,
    finish_calibration,
    format_report,
    result_dict,
    run_calibration,
)
from handctl.calibration.session import Progress, read_record
from handctl.calibration.sim_backdoor import bar_mover
from handctl.cli_support import (
    EXIT_FAILURE,
    EXIT_OK,
    ArgumentParser,
    UsageError,
    add_json_flag,
    input_file,
    int_range,
    output_dir,
    positive_float,
    positive_int,
    print_json,
    run,
)
from handctl.drivers.hydraulic import DriveNetwork
from handctl.drivers.loadcell import DEFAULT_MAP, LoadCell
from handctl.hands.tum import TumProfile, load_profile
from handctl.simlaunch import SimulatorProcess
from handctl.transports.can_bus import CanBus

DEFAULT_PROFILE = Path("configs/tum.toml")


def _can_spec(text: str) -> str:
    """``INTERFACE:CHANNEL`` a CanBus opens (checked here, so a typo is a usage error)."""
    from handctl.transports.can_bus import BusSpec, CanOpenError

    try:
        BusSpec.parse(text)
    except CanOpenError as exc:
        raise argparse.ArgumentTypeError(exc.why) from None
    return text


def _modbus_url(text: str) -> str:
    """``tcp://HOST:PORT[?unit=N]`` of the load cell (checked here, as --can)."""
    from handctl.drivers.loadcell import LoadCellError, parse_modbus_url

    try:
        parse_modbus_url(text)
    except LoadCellError as exc:
        raise argparse.ArgumentTypeError(exc.why) from None
    return text


def _fraction(text: str) -> float:
    value = positive_float(text)
    if value >= 1.0:
        raise argparse.ArgumentTypeError(f"must be a fraction between 0 and 1, got {text!r}")
    return value


def _parser(prog: str) -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog=prog, description="Identify a hydraulic drive's oil-model coefficients "
                               "(docs/hydraulic_calibration.md).")
    sub = parser.add_subparsers(dest="what", required=True, parser_class=ArgumentParser)
    oil = sub.add_parser("oil", help="fit k1..k4, F_R0, c of one hydraulic drive")
    oil.add_argument("--can", type=_can_spec, help="CAN bus INTERFACE:CHANNEL (slcan:/dev/"
                                                   "ttyACM0, socketcan:can0, virtual:NAME)")
    oil.add_argument("--node", type=int_range(1, 127), required=True,
                     help="CAN node id of the drive (1..127)")
    oil.add_argument("--loadcell", type=_modbus_url,
                     help="load-cell transmitter, tcp://HOST:PORT[?unit=N]")
    oil.add_argument("--sim", action="store_true",
                     help="start the simulator (python -m firmware_sim hydraulic) and use it")
    oil.add_argument("--profile", type=input_file, default=DEFAULT_PROFILE,
                     help=f"hand profile to read and update (default {DEFAULT_PROFILE})")
    oil.add_argument("--drive", help="drive name in the profile (default: the drive with --node)")
    oil.add_argument("--out", type=output_dir, default=Path("calibration_out"),
                     help="directory for the record (CSV), plot (PNG) and summary (JSON)")
    oil.add_argument("--quick", action="store_true",
                     help="short excitation (2 amplitudes, 2 speeds, 2 cycles) for smoke tests")
    oil.add_argument("--cycles", type=positive_int, default=None,
                     help="cycles per setup (default: the recommended plan's)")
    oil.add_argument("--bar-positions", type=positive_int, default=None,
                     help="bar positions to calibrate at; the operator moves the bar when "
                          "asked (with --sim the simulator moves it, 2 mm apart; default: the "
                          "recommended plan's, see docs/hydraulic_calibration.md)")
    oil.add_argument("--max-force-n", type=positive_float, default=None,
                     help="peak force of the largest cycles (default 0.8 × the profile limit)")
    oil.add_argument("--max-error", type=_fraction, default=DEFAULT_MAX_ERROR,
                     help="accept the fit only if the held-out force RMS is below this "
                          "fraction of the force range (default 0.08: the recommended plan "
                          "holds out fast cycles too, docs/hydraulic_calibration.md)")
    oil.add_argument("--sim-faults", default="",
                     help="with --sim: fault spec passed to the simulator's --faults, e.g. "
                          "loadcell_dead or stale=1")
    oil.add_argument("--refit", type=input_file, metavar="RECORD.csv",
                     help="no hardware: fit a record saved by an earlier run again")
    oil.add_argument("--no-write", action="store_true", help="fit and report, never write")
    oil.add_argument("--no-tare", action="store_true", help="do not tare the load cell first")
    add_json_flag(oil)
    return parser


def _progress(stream: TextIO) -> Callable[[Progress], None]:
    last = [0.0]

    def show(p: Progress) -> None:
        now = time.monotonic()
        if now - last[0] < 0.5:
            return
        last[0] = now
        print(f"  setup {p.setup:>2}/{p.setups}  cycle {p.cycle:>3}/{p.cycles}  "
              f"{p.phase:<8} F = {p.force_n:6.2f} N  x_A = {p.x_a_m * 1e3:6.3f} mm  "
              f"p = {p.pressure_bar:6.2f} bar", file=stream, flush=True)
    return show


def _drive_name(args: argparse.Namespace, profile: TumProfile) -> str:
    name = args.drive or profile.drive_for_node(args.node)
    if name is None:
        raise UsageError(f"no drive with node {args.node} in {args.profile}; known nodes: "
                         f"{sorted(e.node for e in profile.drive.values())}")
    entry = profile.drive_named(name, str(args.profile))
    if entry.node != args.node:
        raise UsageError(f"drive {name} has node {entry.node} in the profile, not {args.node}")
    return name


def _plan(args: argparse.Namespace, profile: TumProfile, drive_name: str) -> ExcitationPlan:
    limits = profile.limits_for(drive_name)
    max_force = args.max_force_n if args.max_force_n is not None else 0.8 * limits.max_force_n
    if not max_force <= limits.max_force_n:
        raise UsageError(f"--max-force-n {max_force:g} outside 0..{limits.max_force_n:g} N "
                         f"(profile limit)")
    if args.quick:
        return ExcitationPlan.quick(max_force_n=max_force,
                                    max_pressure_bar=limits.max_pressure_bar,
                                    bar_positions=args.bar_positions or 1)
    return ExcitationPlan.recommended(max_force_n=max_force,
                                      max_pressure_bar=limits.max_pressure_bar,
                                      cycles=args.cycles, bar_positions=args.bar_positions)


def main(argv: list[str], prog: str = "handctl calibrate") -> int:
    """Entry point (see the module docstring)."""
    args = _parser(prog).parse_args(argv)
    return run(prog, lambda: _calibrate(args))


def _calibrate(args: argparse.Namespace) -> int:
    profile = load_profile(args.profile)
    drive_name = _drive_name(args, profile)
    if args.refit is not None:
        try:
            record = read_record(args.refit)
        except (OSError, ValueError) as exc:
            raise UsageError(f"cannot read record {args.refit}: {exc}") from None
        result = finish_calibration(record, args.refit, drive_name=drive_name, node=args.node,
                                    profile_path=None if args.no_write else args.profile,
                                    max_error_fraction=args.max_error)
        return _report(result, drive_name, args.profile, args.json)
    if not args.sim and (not args.can or not args.loadcell):
        raise UsageError("give --can and --loadcell (or --sim)")
    if args.can and not args.sim:
        from handctl.transports.can_bus import BusSpec

        announced = BusSpec.parse(args.can).bitrate_bps
        if announced is not None and announced != profile.can.bitrate_bps:
            raise UsageError(f"argument --can: the endpoint says bitrate={announced}, the "
                             f"profile's bus runs at {profile.can.bitrate_bps}")
    plan = _plan(args, profile, drive_name)
    err = sys.stderr
    n_bars = 1 + max(s.bar_position for s in plan.setups)

    def ask_operator(index: int) -> None:
        input(f"move the bending bar to position {index + 1} of {n_bars}, then press Enter: ")

    move_bar: Callable[[int], None] | None = ask_operator if n_bars > 1 else None
    with ExitStack() as stack:
        can_spec, loadcell_url = args.can, args.loadcell
        if args.sim:
            sim = stack.enter_context(SimulatorProcess(
                ["hydraulic", "--drives", str(args.node), "--bar-drive", str(args.node),
                 "--bitrate", str(profile.can.bitrate_bps),
                 "--rate-hz", str(profile.can.rate_hz),
                 # A stalled host must not keep the motor pushing: 0.1 s watchdog.
                 "--command-timeout-s", "0.1",
                 *(["--faults", args.sim_faults] if args.sim_faults else [])]))
            can_spec, loadcell_url = sim.endpoints["can"], sim.endpoints["loadcell"]
            print(f"simulator: CAN {can_spec}, load cell {loadcell_url}", file=err)
            if n_bars > 1:
                # The simulator's "operator" moves its bar over the backdoor.
                backdoor = stack.enter_context(SimulatorBackdoor(sim.endpoints["backdoor"]))
                move_bar = bar_mover(backdoor, args.node,
                                     log=lambda text: print(text, file=err))
        bus = CanBus(can_spec, bitrate_bps=profile.can.bitrate_bps)
        network = stack.enter_context(DriveNetwork(bus))
        # The session limits on the load cell and the x_F reference, not on the
        # (uncalibrated) estimates.
        drive = profile.make_drive(network, drive_name, guard=False)
        cell = profile.loadcell
        loadcell = stack.enter_context(LoadCell(
            loadcell_url, register_map=dataclasses.replace(DEFAULT_MAP, word_order=cell.word_order),
            device_id=cell.unit, timeout_s=cell.timeout_s))
        first = drive.read(timeout_s=1.0)
        force0 = loadcell.read().net_force_n
        print(f"drive {drive_name} (node {args.node}): x_A = {first.x_a_raw_m * 1e3:.3f} mm, "
              f"p = {first.pressure_raw_bar:.2f} bar, state {first.state.name.lower()}; "
              f"load cell {force0:.2f} N", file=err)
        print(f"excitation: {len(plan.setups)} setups, "
              f"{sum(s.cycles for s in plan.setups)} cycles, {n_bars} bar position(s), peak "
              f"{max(s.peak_force_n for s in plan.setups):.1f} N", file=err)
        result = run_calibration(
            drive, loadcell, drive_name=drive_name, plan=plan,
            limits=profile.limits_for(drive_name), out_dir=args.out,
            profile_path=None if args.no_write else args.profile,
            max_error_fraction=args.max_error, tare=not args.no_tare,
            bar_mover=move_bar, progress=_progress(err), log=err)
    return _report(result, drive_name, args.profile, args.json)


def _report(result: CalibrationResult, drive_name: str, profile: Path, as_json: bool) -> int:
    status = EXIT_FAILURE if result.refused else EXIT_OK
    if as_json:
        print_json(result_dict(result, drive_name, profile))
        return status
    print(format_report(result.fit, drive_name, result.splits))
    print(f"record  {result.record_path}\nplot    {result.plot_path}\n"
          f"summary {result.summary_path}")
    print(f"excitation {result.excitation_s:.1f} s, fit {result.fit_s:.2f} s")
    if result.refused:
        print("fit NOT accepted, profile unchanged:\n  - " + "\n  - ".join(result.refused))
    elif result.written:
        print(f"coefficients of {drive_name} written to {profile}")
    else:
        print("fit accepted; --no-write: profile unchanged")
    return status
