"""``handctl dxl``: talk to a Dynamixel bus from the shell.

    handctl dxl scan    --port P [--baud B] [--protocol 1|2] [--ids 1-20 | --max-id N]
                        [--all-bauds] [--both-protocols] [--json]
    handctl dxl ping    --port P ID
    handctl dxl read    --port P ID ITEM [--raw] [--json]
    handctl dxl write   --port P ID ITEM VALUE [--raw]
    handctl dxl monitor --port P --ids 1,2,3 [--rate HZ] [--count N] [--json]
    handctl dxl reboot  --port P ID
    handctl dxl recover --port P ID
    handctl dxl items   --model XM430-W350|MX-64 [--protocol 1|2]
    handctl dxl demo    [--model M] [--ids 1,2,3] [--baud B] [--cycles N]

Values are in SI units (rad, rad/s, A, V, °C, s, %) unless ``--raw``. The
defaults match a servo out of the box: 57600 bps, Protocol 2.0. ``--port``
takes a device path or an endpoint (``serial:/dev/ttyUSB0?baud=1000000``).
Exit status: 0 ok, 1 a device or runtime failure, 2 a usage error (one line
on stderr naming the bad argument).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence

from handctl.cli_support import (
    ArgumentParser,
    UsageError,
    add_json_flag,
    endpoint_setting,
    finite_float,
    float_range,
    int_range,
    nonnegative_int,
    positive_int,
    print_json,
    serial_port,
)
from handctl.cli_support import run as cli_run
from handctl.drivers.dynamixel import (
    DynamixelBus,
    DynamixelError,
    HardwareError,
    PingResult,
    UnsupportedError,
)
from handctl.drivers.dynamixel.discovery import discover
from handctl.errors import LimitError
from protocols.dynamixel.control_table import ControlTable
from protocols.dynamixel.errors import ControlTableError
from protocols.dynamixel.ids import MAX_SERVO_ID
from protocols.dynamixel.ids import parse_ids as parse_id_list
from protocols.endpoint import Endpoint

MONITOR_ITEMS = ("Present Position", "Present Velocity", "Present Current",
                 "Present Input Voltage", "Present Temperature")

servo_id = int_range(0, MAX_SERVO_ID)
#: A servo out of the box (e-manual): 57600 bps.
DEFAULT_BAUD = 57600


def parse_ids(text: str) -> list[int]:
    """``"1,2,5-7"`` -> [1, 2, 5, 6, 7] (IDs 0..252), for argparse."""
    try:
        return parse_id_list(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def _parser(prog: str) -> ArgumentParser:
    parser = ArgumentParser(prog=prog, description="Dynamixel bus tools.")
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION",
                                parser_class=ArgumentParser)

    def bus_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--port", type=serial_port, required=True,
                       help="serial port, endpoint or pyserial URL")
        p.add_argument("--baud", type=positive_int, default=None,
                       help=f"bit/s (default: the endpoint's, else {DEFAULT_BAUD})")
        p.add_argument("--protocol", type=int, choices=(1, 2), default=2)
        p.add_argument("--echo", action="store_true",
                       help="the adapter echoes our bytes (half-duplex without tristate buffer)")
        p.add_argument("--host-latency-ms", type=float_range(0, 60_000, unit="ms"), default=20.0,
                       help="USB/OS latency added to every timeout (FTDI default timer: 16 ms)")
        p.add_argument("--return-delay-us", type=float_range(0, 1e6, unit="µs"), default=500.0,
                       help="servo Return Delay Time assumed for timeouts (default 500)")
        p.add_argument("--retries", type=nonnegative_int, default=2)
        p.add_argument("--status-return-level", type=int, choices=(0, 1, 2), default=2,
                       help="what the servos answer: 2 all (default), 1 PING and reads, "
                            "0 PING only")

    p = sub.add_parser("scan", help="find the servos on the bus")
    bus_args(p)
    p.add_argument("--ids", type=parse_ids, default=None, help="IDs to ping (default: all)")
    p.add_argument("--max-id", type=servo_id, default=MAX_SERVO_ID,
                   help="highest ID a broadcast scan waits for (default 252; lower is faster)")
    p.add_argument("--all-bauds", action="store_true", help="try every standard baud rate")
    p.add_argument("--both-protocols", action="store_true", help="try Protocol 1.0 and 2.0")
    add_json_flag(p)
    p = sub.add_parser("ping", help="ping one servo")
    bus_args(p)
    p.add_argument("id", type=servo_id)
    p = sub.add_parser("read", help="read a control-table item")
    bus_args(p)
    p.add_argument("id", type=servo_id)
    p.add_argument("item", help='item name, e.g. "Present Position"')
    p.add_argument("--raw", action="store_true", help="print the raw register value only")
    add_json_flag(p)
    p = sub.add_parser("write", help="write a control-table item")
    bus_args(p)
    p.add_argument("id", type=servo_id)
    p.add_argument("item")
    p.add_argument("value", type=finite_float, help="value in SI units (or raw with --raw)")
    p.add_argument("--raw", action="store_true", help="VALUE is the raw register value")
    p = sub.add_parser("monitor", help="print present state of servos at a fixed rate")
    bus_args(p)
    p.add_argument("--ids", type=parse_ids, required=True)
    p.add_argument("--rate", type=float_range(1 / 86400, 10_000, include_low=True, unit="Hz"),
                   default=10.0, help="lines per second (one a day .. 10000)")
    p.add_argument("--count", type=nonnegative_int, default=0,
                   help="stop after N samples (0 = until Ctrl-C)")
    add_json_flag(p)
    for name, text in (("reboot", "reboot a servo"),
                       ("recover", "recover a servo after a hardware error")):
        p = sub.add_parser(name, help=text)
        bus_args(p)
        p.add_argument("id", type=servo_id)
    p = sub.add_parser("items", help="list a model's control table")
    p.add_argument("--model", required=True, help="e.g. XM430-W350 or MX-64")
    p.add_argument("--protocol", type=int, choices=(1, 2), default=2)
    p = sub.add_parser("demo", help="the Dynamixel stack end to end on the simulator",
                       add_help=False)
    p.add_argument("rest", nargs=argparse.REMAINDER)
    return parser


def _open(args: argparse.Namespace) -> DynamixelBus:
    return DynamixelBus(args.port, args.baud, args.protocol, echo=args.echo,
                        host_latency_s=args.host_latency_ms / 1000.0,
                        return_delay_s=args.return_delay_us / 1e6, retries=args.retries,
                        status_return_level=args.status_return_level)


def _found(r: PingResult, baud: int, protocol: int) -> dict[str, object]:
    return {"id": r.id, "model": r.model_name, "model_number": r.model_number,
            "firmware": r.firmware, "baud": baud, "protocol": protocol}


def _print_found(found: Sequence[dict[str, object]]) -> None:
    for f in found:
        fw = "-" if f["firmware"] is None else str(f["firmware"])
        print(f"  id {f['id']:3d}  {f['model']!s:<12} model {f['model_number']:5d}  firmware "
              f"{fw:>3}  {f['baud']} bps  protocol {f['protocol']}.0")


def _scan(args: argparse.Namespace) -> int:
    protocols = (2, 1) if args.both_protocols else (args.protocol,)
    bauds = None if args.all_bauds else [args.baud]

    def progress(baud: int, protocol: int) -> None:
        print(f"scanning {args.port} at {baud} bps, protocol {protocol}.0 ...", file=sys.stderr)

    # Progress goes to a terminal only (the handctl convention, cli_support.progress).
    show = None if args.json or not sys.stderr.isatty() else progress

    t0 = time.monotonic()
    found = [_found(f.servo, f.baud, f.protocol)
             for f in discover(args.port, bauds=bauds, protocols=protocols, ids=args.ids,
                               max_id=args.max_id, host_latency_s=args.host_latency_ms / 1000.0,
                               progress=show)]
    if args.json:
        print_json({"port": args.port, "servos": found,
                    "seconds": round(time.monotonic() - t0, 3)})
    else:
        _print_found(found)
    if not found:
        print(f"no servo answered on {args.port} (check power and wiring; try --all-bauds "
              "and --both-protocols; an adapter without tristate buffer needs --echo)",
              file=sys.stderr)
        return 1
    return 0


def _monitor(args: argparse.Namespace) -> int:
    with _open(args) as bus:
        tables = {i: bus.table(i) for i in args.ids}
        if not args.json:
            print("time_s  id " + " ".join(f"{n.replace('Present ', ''):>14}"
                                           for n in MONITOR_ITEMS) + "  alert")
        period = 1.0 / args.rate
        start = next_t = time.monotonic()
        samples = 0
        try:
            while not args.count or samples < args.count:
                data = bus.sync_read_data(args.ids, list(MONITOR_ITEMS)) if bus.protocol == 2 \
                    else None
                t = time.monotonic() - start
                for sid in args.ids:
                    table = tables[sid]
                    values: dict[str, float | None] = {}
                    for name in MONITOR_ITEMS:
                        if name not in table:
                            values[name] = None
                            continue
                        if data is None:
                            raw = bus.read(sid, name)
                        else:
                            start_addr = min(table.item(n).address for n in MONITOR_ITEMS)
                            raw = data[sid].raw(table, name, start_addr)
                        values[name] = table.from_raw(name, raw)
                    alert = data is not None and data[sid].alert
                    if args.json:  # one JSON object per line (JSON Lines)
                        print(json.dumps({"t_s": round(t, 4), "id": sid, "alert": alert,
                                          **values}), flush=True)
                    else:
                        shown = " ".join(f"{'-':>14}" if v is None else f"{v:14.4f}"
                                         for v in values.values())
                        print(f"{t:6.2f} {sid:3d} {shown}  {'ALERT' if alert else ''}")
                samples += 1
                next_t += period
                time.sleep(max(0.0, next_t - time.monotonic()))
        except KeyboardInterrupt:
            pass
    return 0


def _items(args: argparse.Namespace) -> int:
    table = ControlTable.by_name(args.model, protocol=args.protocol)
    print(f"{table.model_name} (model {table.model_number}, protocol {table.protocol}.0)")
    for item in table.items():
        print(f"  {item.address:4d} {item.size}  {item.access:<2} {item.area:<6} "
              f"{item.name:<28} default {item.default!s:>6}  range "
              f"{item.minimum}..{item.maximum}  {item.unit}")
    return 0


def _on_bus(args: argparse.Namespace) -> int:
    with _open(args) as bus:
        if args.action == "ping":
            _print_found([_found(bus.ping(args.id), args.baud, args.protocol)])
        elif args.action == "read":
            raw = bus.read(args.id, args.item)
            table = bus.table(args.id)
            item = table.item(args.item)
            if args.json:
                print_json({"id": args.id, "item": item.name, "raw": raw,
                            "value": table.from_raw(item.name, raw), "unit": item.unit})
            elif args.raw:
                print(raw)
            else:
                print(f"{table.from_raw(item.name, raw):.6g} {item.unit}  (raw {raw})")
        elif args.action == "write":
            if args.raw:
                bus.write(args.id, args.item, int(args.value))
            else:
                bus.write_value(args.id, args.item, args.value)
            print(f"servo {args.id}: {args.item} written")
        elif args.action == "reboot":
            bus.reboot(args.id)
            print(f"servo {args.id}: rebooted and answering")
        elif args.action == "recover":
            report = bus.recover(args.id)
            causes = ", ".join(report.causes) or "no hardware error bits set"
            print(f"servo {args.id}: recovered in {report.duration_s * 1e3:.0f} ms ({causes}); "
                  "torque on")
    return 0


def run(args: argparse.Namespace) -> int:
    """Execute a parsed ``dxl`` command."""
    if args.action == "items":
        return _items(args)
    if args.action == "scan":
        return _scan(args)
    if args.action == "monitor":
        return _monitor(args)
    if args.action == "write" and args.raw and args.value != int(args.value):
        raise UsageError(f"argument value: a raw value is an integer, got {args.value:g} "
                         "(drop --raw to give it in SI units)")
    return _on_bus(args)


def main(argv: list[str], prog: str = "handctl dxl") -> int:
    """Entry point: parse ``argv`` and run; exit 0 ok, 1 device error, 2 usage error."""
    if argv[:1] == ["demo"]:
        from handctl.commands import dxl_demo

        return dxl_demo.main(argv[1:], prog=f"{prog} demo")
    args = _parser(prog).parse_args(argv)

    def body() -> int:
        if getattr(args, "port", None) is not None:
            args.baud = endpoint_setting(args.port, "baud", args.baud, DEFAULT_BAUD, "--baud")
            if getattr(args, "all_bauds", False) and "baud" in Endpoint.parse(args.port).params:
                raise UsageError(f"argument --all-bauds: the endpoint {args.port} fixes the "
                                 "baud rate")
        try:
            return run(args)
        except HardwareError as exc:
            # The library's advice names the API; a shell user needs the command.
            raise DynamixelError(exc.servo_id, f"{exc.summary}; torque is off until a "
                                 "REBOOT: run `handctl dxl recover --port "
                                 f"{args.port} {exc.servo_id}`", device=exc.device or "") \
                from exc
        except LimitError as exc:
            raise UsageError(str(exc)) from exc  # a value the user gave is outside its limits
        except UnsupportedError as exc:
            # what the servos cannot answer (--status-return-level 0, Protocol 1.0's missing
            # instructions) is refused before anything is sent: the command line's to fix
            raise UsageError(str(exc)) from exc
        except (KeyError, ControlTableError) as exc:
            message = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
            raise UsageError(message) from exc

    return cli_run(prog, body)
