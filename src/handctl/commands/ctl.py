"""``handctl ctl METHOD [PARAMS]``: one request to the control daemon's API.

Examples::

    handctl ctl status
    handctl ctl activate
    handctl ctl move_to '{"pose": {"tendon": 0.5}}'
    handctl ctl move_to pose='{"tendon": 0.5}'        # KEY=VALUE, VALUE as JSON or text
    handctl ctl emergency_stop
    handctl ctl subscribe '{"topics": ["state"], "rate_hz": 5}' --count 10
    handctl ctl list_methods
    handctl ctl --zenoh configs/zenoh/planner.json5 hands/ruth grasp   # over zenoh

With ``--zenoh CONFIG`` the first word is the hand's key ``hands/<name>`` and the
request goes over zenoh to that daemon's bridge (docs/fleet.md) instead of the Unix
socket: the same methods, the same validation, the same refusals and exit statuses.
``subscribe`` is a socket method; on zenoh subscribe to ``hands/<name>/state``.

Prints the result as JSON (``subscribe``: the initial values, then one
``notify`` per line until ``--count`` or Ctrl-C). A refused request is one
line on stderr with the daemon's reason and the bad field, e.g.
``handctl ctl: invalid params: move_to.pose.tendon: ... (code -32602)``.

Exit status: 0 done; 2 the request itself was wrong (bad PARAMS, unknown
method, invalid or out-of-limit parameters: nothing moved); 1 anything else
(no daemon, not allowed in its present state, a device failure, a timeout).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from handctl.cli_support import (
    EXIT_FAILURE,
    EXIT_OK,
    EXIT_USAGE,
    ArgumentParser,
    fail,
    float_range,
    input_file,
    positive_int,
    run,
)

#: JSON-RPC errors that mean "the request was wrong" (exit 2)
_USAGE_CODES = {-32700, -32600, -32601, -32602}


def parse_params(items: list[str]) -> dict[str, Any]:
    """One JSON object, or ``KEY=VALUE`` words (VALUE parsed as JSON, else a string)."""
    if not items:
        return {}
    if len(items) == 1 and items[0].lstrip().startswith("{"):
        try:
            value = json.loads(items[0])
        except json.JSONDecodeError as exc:
            raise argparse.ArgumentTypeError(f"PARAMS is not valid JSON: {exc.msg} at "
                                             f"character {exc.pos}") from None
        if not isinstance(value, dict):
            raise argparse.ArgumentTypeError("PARAMS must be a JSON object")
        return value
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise argparse.ArgumentTypeError(f"expected a JSON object or KEY=VALUE, got "
                                             f"{item!r}")
        try:
            out[key] = json.loads(text)
        except json.JSONDecodeError:
            out[key] = text
    return out


def build_parser(prog: str) -> ArgumentParser:
    from handctl.daemon.client import default_socket

    p = ArgumentParser(prog=prog, description="Send one request to the control daemon.")
    p.add_argument("method", help="API method (`list_methods` lists them)")
    p.add_argument("params", nargs="*", help="a JSON object, or KEY=VALUE words")
    p.add_argument("--socket", type=Path, default=None,
                   help=f"daemon socket (default {default_socket(client=True)})")
    # bounded: socket.settimeout(1e308) raises OverflowError
    p.add_argument("--timeout", type=float_range(0, 86400, include_low=False, unit="s"),
                   default=35.0, metavar="S",
                   help="wait at most S seconds for the reply (default 35, at most a day)")
    p.add_argument("--count", type=positive_int, default=None,
                   help="subscribe: stop after this many notifications")
    p.add_argument("--compact", action="store_true", help="one-line JSON output")
    p.add_argument("--zenoh", type=input_file, default=None, metavar="CONFIG",
                   help="send over zenoh with this config: then the words are "
                        "hands/<name> METHOD [PARAMS] (docs/fleet.md)")
    return p


def main(argv: list[str], prog: str = "handctl ctl") -> int:
    parser = build_parser(prog)
    # intermixed: `ctl move_to --socket S '{...}'` is as valid as `ctl move_to '{...}' --socket S`
    args = parser.parse_intermixed_args(argv)
    hand = None
    if args.zenoh is not None:  # words: hands/<name> METHOD [PARAMS]
        from handctl.fleet.keys import parse_target

        if not args.params:
            parser.error("with --zenoh: expected hands/<name> METHOD [PARAMS]")
        try:
            hand = parse_target(args.method)
        except ValueError as exc:
            parser.error(f"hand: {exc}")
        args.method, args.params = args.params[0], args.params[1:]
    try:
        params = parse_params(args.params)
    except argparse.ArgumentTypeError as exc:
        parser.error(str(exc))

    def dump(obj: Any) -> None:
        print(json.dumps(obj, separators=(",", ":")) if args.compact
              else json.dumps(obj, indent=2), flush=True)

    def over_zenoh() -> int:
        from handctl.daemon.client import ApiError
        from handctl.fleet.client import FleetClient

        assert hand is not None
        with FleetClient(args.zenoh, timeout_s=args.timeout) as fleet:
            try:
                dump(fleet.call(hand, args.method, params))
            except ApiError as exc:
                status = EXIT_USAGE if exc.code in _USAGE_CODES else EXIT_FAILURE
                return fail(prog, f"{exc.error_message} (code {exc.code})", status)
        return EXIT_OK

    def body() -> int:
        from handctl.daemon.client import ApiError, DaemonClient

        if hand is not None:
            return over_zenoh()

        with DaemonClient(args.socket, timeout_s=args.timeout) as client:
            try:
                result = client.call(args.method, params)
            except ApiError as exc:
                status = EXIT_USAGE if exc.code in _USAGE_CODES else EXIT_FAILURE
                return fail(prog, f"{exc.error_message} (code {exc.code})", status)
            except TimeoutError as exc:
                return fail(prog, f"{args.method}: {exc}")
            dump(result)
            if args.method != "subscribe":
                return EXIT_OK
            seen = 0
            while args.count is None or seen < args.count:
                while client.notifications and (args.count is None or seen < args.count):
                    dump(client.notifications.popleft())
                    seen += 1
                if args.count is not None and seen >= args.count:
                    break
                try:
                    msg = client.read_message(timeout_s=args.timeout)
                except TimeoutError:
                    return fail(prog, f"no notification within {args.timeout:g} s")
                dump(msg)
                seen += 1
        return EXIT_OK

    try:
        return run(prog, body)
    except BrokenPipeError:  # `handctl ctl subscribe | head`
        sys.stderr.close()
        return EXIT_OK
