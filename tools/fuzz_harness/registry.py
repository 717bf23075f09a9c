"""Every parser and decoder under fuzz, by name (what ``tools/fuzz_parsers.py --parsers``
takes). ``unit`` says what one counted input is: most harnesses count one case; the
line-oriented slcan ones count the lines in a case (a session of commands, a burst of
adapter output)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fuzz_harness import (
    dxl_conversation,
    dxl_other,
    dxl_stream,
    dxl_table,
    hydraulic,
    maestro,
    slcan,
    slcan_host,
    text,
)
from fuzz_harness.common import Harness, show_bytes


@dataclass(frozen=True)
class Entry:
    harness: Harness[Any]
    #: inputs a case counts for (default 1)
    size: Callable[[Any], int] = lambda case: 1
    unit: str = "case"


def _entry(name: str, covers: str, generate: Callable[..., Any], check: Callable[[Any], Any],
           show: Callable[[Any], Any] = repr, size: Callable[[Any], int] | None = None,
           unit: str = "case") -> tuple[str, Entry]:
    harness: Harness[Any] = Harness(name, covers, generate, check, show)
    return name, Entry(harness, size or (lambda case: 1), unit)


HARNESSES: dict[str, Entry] = dict([
    _entry("dxl_p2", "protocols/dynamixel/parser2.py Protocol2Parser",
           lambda r: dxl_stream.generate_stream(r, 2), dxl_stream.check_stream,
           dxl_stream.show_case),
    _entry("dxl_p1", "protocols/dynamixel/parser1.py Protocol1Parser (both directions)",
           lambda r: dxl_stream.generate_stream(r, 1), dxl_stream.check_stream,
           dxl_stream.show_case),
    _entry("dxl_conversation", "protocols/dynamixel/conversation.py Conversation",
           dxl_conversation.generate_conversation, dxl_conversation.check_conversation,
           dxl_conversation.show_case),
    _entry("dxl_group_layout", "protocols/dynamixel/group_layout.py SyncReadLayout check/decode",
           dxl_other.generate_layout, dxl_other.check_layout,
           lambda c: {**c.__dict__, "stream": c.stream.hex()}),
    _entry("dxl_params", "protocols/dynamixel/protocol1.py, protocol2.py decode_* (device side)",
           dxl_other.generate_params, dxl_other.check_params,
           lambda c: {"decoder": c.decoder, "params": c.params.hex()}),
    _entry("dxl_ids", "protocols/dynamixel/ids.py parse_ids", dxl_other.generate_ids,
           dxl_other.check_ids),
    _entry("dxl_control_table", "protocols/dynamixel/control_table.py SI/raw/bytes conversions",
           dxl_table.generate_table, dxl_table.check_table,
           lambda c: {**c.__dict__, "data": c.data.hex(), "value_si": repr(c.value_si)}),
    _entry("maestro_commands", "protocols/servo_pwm/maestro_parser.py CommandParser",
           maestro.generate_commands, maestro.check_commands, maestro.show_command_case),
    _entry("maestro_replies", "protocols/servo_pwm/maestro_parser.py ReplyParser",
           maestro.generate_replies, maestro.check_replies,
           lambda c: {"kinds": [k.__name__ for k in c.kinds], "stream": c.stream.hex()}),
    _entry("hydraulic_frames", "protocols/hydraulic/frames.py decode_frame (+ encoders)",
           hydraulic.generate_frame, hydraulic.check_frame,
           lambda c: {"id": c.arbitration_id, "data": c.data.hex()}),
    _entry("loadcell_map", "protocols/hydraulic/loadcell_map.py LoadCellMap, pack/unpack",
           hydraulic.generate_map, hydraulic.check_map,
           lambda c: show_bytes(c.value) if c.kind == "text" else repr(c)[:2000]),
    _entry("oil_coefficients", "protocols/hydraulic/oil_model.py OilCoefficients.from_mapping",
           hydraulic.generate_coefficients, hydraulic.check_coefficients,
           lambda c: repr(c)[:2000]),
    _entry("endpoint", "protocols/endpoint.py Endpoint.parse / str", text.generate_endpoint,
           text.check_endpoint, lambda c: ascii(c)),
    _entry("fault_spec", "firmware_sim/faults.py parse_fault_spec", text.generate_fault_spec,
           text.check_fault_spec, lambda c: {"table": c.table, "spec": ascii(c.spec)}),
    _entry("backdoor", "firmware_sim/backdoor.py Backdoor.handle_line",
           text.generate_backdoor_line, text.check_backdoor_line, show_bytes),
    _entry("object_spec", "firmware_sim/world/objects.py parse_object_spec",
           text.generate_object_spec, text.check_object_spec, lambda c: ascii(c)),
    _entry("slcan_frame_lines", "firmware_sim/transports/slcan_codec.py parse_frame",
           slcan.generate_frame_line, slcan.check_frame_line, lambda c: ascii(c)),
    _entry("slcan_adapter", "firmware_sim/transports/slcan_pty.py SlcanPtyAdapter on its pty "
           "(command lines, device bus listening)", slcan.generate_adapter_lines,
           slcan.check_adapter_lines, lambda c: [ascii(x) for x in c], size=len,
           unit="command line"),
    _entry("slcan_host", "src/handctl/transports/can_bus.py CanBus/ChunkedSlcanBus on a pty",
           slcan_host.generate_host_case, slcan_host.check_host_case, slcan_host.show_host_case,
           size=lambda c: max(1, len(c.pieces) - 1), unit="adapter line"),
])


def close_rigs() -> None:
    """Stop the pty rigs the slcan harnesses started."""
    if slcan._RIG is not None:
        slcan._RIG.close()
        slcan._RIG = None
    if slcan_host._HOST is not None:
        slcan_host._HOST.close()
        slcan_host._HOST = None
