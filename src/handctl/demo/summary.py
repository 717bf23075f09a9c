"""The demo's summary: what was planned and achieved, how the loop ran, what went wrong.

:func:`build_summary` turns the program's result, the daemon's final ``status``
and the event stream into one JSON-able dict (``summary.json`` in the output
directory, ``--json`` on stdout); :func:`render_text` prints it for a person.

Faults are the supervisor's ``fault`` events (a transition into a fault state:
hold, safe, stopped) and the daemon's lifecycle faults; for each, *how it was
handled* is the supervisor transition that followed it (a thaw back to the
paused phase, a release, a recovery). Warnings (a late cycle, one bad read) do
not change the state; they are counted by kind.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from dataclasses import asdict
from pathlib import Path
from typing import Any

from handctl.demo.context import ProgramResult
from handctl.demo.observe import Event


def loop_figures(loop: dict[str, Any]) -> dict[str, Any]:
    """The loop's rate and misses from ``status`` ``loop`` (handctl.daemon.stats)."""
    period = ((loop.get("cycle") or {}).get("period_s") or {}).get("mean")
    lateness = loop.get("lateness_s") or {}
    return {
        "rate_hz": loop.get("rate_hz"),
        "achieved_hz": (1.0 / period) if period else math.nan,
        "cycles": loop.get("cycles"),
        "misses": loop.get("misses"),
        "miss_fraction": loop.get("miss_fraction"),
        "skipped": loop.get("skipped"),
        "pauses": loop.get("pauses"),
        "lateness_p50_ms": 1e3 * float(lateness.get("p50") or math.nan),
        "lateness_p99_ms": 1e3 * float(lateness.get("p99") or math.nan),
        "lateness_worst_ms": 1e3 * float(lateness.get("worst") or math.nan),
        "scheduling": loop.get("scheduling") or {},
    }


def _kind_of(message: str) -> str:
    """A warning's message without its numbers (so like warnings group together)."""
    return re.sub(r"-?\d+(\.\d+)?", "N", message.split(";")[0])[:80]


def faults_and_handling(events: list[Event]) -> tuple[list[dict[str, Any]], dict[str, int]]:
    """(faults with how each was handled, warning counts by kind)."""
    faults: list[dict[str, Any]] = []
    warnings: Counter[str] = Counter()
    t0 = float(events[0].get("t_s", 0.0)) if events else 0.0
    for i, ev in enumerate(events):
        kind = ev.get("kind")
        if kind == "warning":
            warnings[_kind_of(str(ev.get("message", "")))] += 1
            continue
        is_lifecycle_fault = ev.get("origin") == "lifecycle" and ev.get("to") == "fault"
        if kind != "fault" and not is_lifecycle_fault:
            continue
        handled = "not resolved before the end"
        daemon_level = ev.get("to") is None  # a daemon fault: its lifecycle handles it
        for later in events[i + 1:]:
            if daemon_level and later.get("kind") == "lifecycle" and \
                    later.get("from") == "fault":
                after_s = float(later["t_s"]) - float(ev["t_s"])
                handled = f"{later.get('message')} (+{after_s:.2f} s)"
                break
            if not daemon_level and later.get("kind") in ("transition", "fault") and \
                    later.get("from") == ev.get("to"):
                after_s = float(later["t_s"]) - float(ev["t_s"])
                handled = f"{later.get('message')} (+{after_s:.2f} s)"
                break
        faults.append({"t_s": round(float(ev.get("t_s", t0)) - t0, 3),
                       "state": ev.get("to") or "daemon fault",
                       "message": ev.get("message", ""),
                       "handled": handled})
    return faults, dict(warnings.most_common())


def build_summary(profile: str, result: ProgramResult, status: dict[str, Any],
                  events: list[Event], *, wall_s: float, out_dir: Path,
                  files: dict[str, str | None]) -> dict[str, Any]:
    """The whole summary as a JSON-able dict (see the module docstring)."""
    faults, warnings = faults_and_handling(events)
    phases = []
    for p in result.phases:
        d = asdict(p)
        d["duration_s"] = round(p.ended_s - p.started_s, 3)
        phases.append(d)
    sup = status.get("supervisor") or {}
    return {
        "profile": profile,
        "ok": result.ok,
        "reason": result.failure or next(
            (f"{c.what}: error {c.error} outside tolerance {c.tolerance}"
             for c in result.comparisons if not c.ok), ""),
        "wall_s": round(wall_s, 2),
        "phases": phases,
        "comparisons": [{**asdict(c), "ok": c.ok} for c in result.comparisons],
        "notes": result.notes,
        "loop": loop_figures(status.get("loop") or {}),
        "faults": faults,
        "warnings": warnings,
        "supervisor": {"status": sup.get("status"), "severity": sup.get("severity")},
        "lifecycle": (status.get("lifecycle") or {}).get("state"),
        "truth": result.truth,
        "out_dir": str(out_dir),
        "files": files,
    }


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.2f}"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_fmt(v)}" for k, v in value.items()) + "}"
    return str(value)


def render_text(summary: dict[str, Any]) -> str:
    """The summary for a terminal."""
    lines = [f"handctl demo --profile {summary['profile']}: "
             f"{'OK' if summary['ok'] else 'FAILED'} in {summary['wall_s']:.1f} s"]
    if summary["reason"]:
        lines.append(f"  reason: {summary['reason']}")
    for note in summary["notes"]:
        lines.append(f"  note: {note}")
    lines.append("  phases:")
    for p in summary["phases"]:
        lines.append(f"    {p['name']:<11} {'ok' if p['ok'] else 'FAILED':<6} "
                     f"{p['duration_s']:5.2f} s  {p['ended_by']}")
        for note in p.get("notes") or []:
            lines.append(f"                {note}")
    for c in summary["comparisons"]:
        lines.append(f"  {c['what']}:")
        lines.append(f"    planned  {_fmt(c['planned'])}")
        lines.append(f"    achieved {_fmt(c['achieved'])}")
        lines.append(f"    error    {_fmt(c['error'])} (tolerance {_fmt(c['tolerance'])}) "
                     f"{'ok' if c['ok'] else 'OUT OF TOLERANCE'}")
    lp = summary["loop"]
    lines.append(f"  loop: {lp['achieved_hz']:.1f} of {lp['rate_hz']} Hz, "
                 f"{lp['cycles']} cycles, {lp['misses']} deadline misses "
                 f"({100 * float(lp['miss_fraction'] or 0):.1f} %), {lp['skipped']} skipped, "
                 f"lateness p99 {lp['lateness_p99_ms']:.2f} ms, worst "
                 f"{lp['lateness_worst_ms']:.2f} ms")
    if lp.get("scheduling"):
        lines.append("  scheduling: " + ", ".join(f"{k} {v}"
                                                  for k, v in lp["scheduling"].items()))
    if summary["faults"]:
        lines.append(f"  faults ({len(summary['faults'])}):")
        for f in summary["faults"]:
            lines.append(f"    t={f['t_s']:.2f} s -> {f['state']}: {f['message'][:150]}")
            lines.append(f"      handled: {f['handled'][:150]}")
    else:
        lines.append("  faults: none")
    if summary["warnings"]:
        shown = ", ".join(f"{k} x{n}" for k, n in list(summary["warnings"].items())[:4])
        lines.append(f"  warnings: {sum(summary['warnings'].values())} ({shown})")
    for label, path in summary["files"].items():
        if path:
            lines.append(f"  {label}: {path}")
    return "\n".join(lines)
