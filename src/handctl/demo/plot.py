"""The demo's plot: the object's pose (ground truth) and the joints (recording) over time.

Joint states come from the daemon's MCAP recording (``/hand/state``: every
cycle's measured positions and efforts, NaN where nothing is measured — the
Heidari servos — in which case the commanded setpoints of ``/hand/command``
are drawn instead, labelled so). The object's pose comes from the simulator's
truth, sampled by the demo. Both are stamped with the system-wide monotonic
clock (the daemon's ``t_s`` and the demo's ``time.monotonic()``), so they share
one time axis. The phases of the user program are shaded; the planned pose is
drawn dashed. matplotlib with the Agg backend (no display needed); the file is
written atomically.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from handctl.demo.context import ProgramResult
from handctl.demo.observe import TruthSample, object_pose
from handctl.fileio import atomic_write_bytes


def joint_series(recording: Path) -> dict[str, Any]:
    """``t_s`` (n), ``joints`` (names), ``position`` / ``effort`` (n x joints) from
    ``/hand/state``, and ``commanded`` {joint: (t_s, position)} from ``/hand/command``."""
    from handctl.daemon.telemetry import read_recording

    records, _complete = read_recording(recording)
    t: list[float] = []
    pos: list[list[float]] = []
    eff: list[list[float]] = []
    joints: list[str] = []
    commanded: dict[str, tuple[list[float], list[float]]] = {}
    for rec in records:
        if rec.topic == "/hand/state":
            msg = rec.json()
            if "joints" not in msg:
                continue
            joints = list(msg["joints"])
            t.append(float(msg["t_s"]))
            pos.append([math.nan if v is None else float(v) for v in msg["position"]])
            eff.append([math.nan if v is None else float(v) for v in msg["effort"]])
        elif rec.topic == "/hand/command":
            msg = rec.json()
            for name, sp in (msg.get("setpoints") or {}).items():
                value = sp.get("position") if isinstance(sp, dict) else None
                if value is not None:
                    ts, vs = commanded.setdefault(name, ([], []))
                    ts.append(float(msg["t_s"]))
                    vs.append(float(value))
    return {"t_s": np.asarray(t), "joints": joints,
            "position": np.asarray(pos).reshape(len(t), len(joints)),
            "effort": np.asarray(eff).reshape(len(t), len(joints)),
            "commanded": commanded, "messages": len(records)}


def _scaled(unit: str) -> tuple[float, str]:
    """Plot scale and unit for a joint's unit (rad -> deg, m -> mm)."""
    return {"rad": (180.0 / math.pi, "deg"), "m": (1e3, "mm")}.get(unit, (1.0, unit))


def plot_demo(path: Path, hand: str, series: dict[str, Any], truth: Sequence[TruthSample],
              result: ProgramResult, t0: float, units: dict[str, str] | None = None) -> Path:
    """Write the figure to ``path`` (PNG); ``t0`` (monotonic s) is the time axis's zero:
    the program's start, which the phases' times are relative to. ``units``: joint ->
    its unit (``rad`` drawn in degrees, ``m`` in mm)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    ax_pos, ax_ang, ax_joint = axes
    if truth:
        tt = np.array([s.t_s - t0 for s in truth])
        poses = [object_pose(hand, s.truth) for s in truth]
        width = max(len(p["position_mm"]) for p in poses)
        xyz = np.array([p["position_mm"] + [math.nan] * (width - len(p["position_mm"]))
                        for p in poses])
        for k, axis in enumerate("xyz"[:width]):
            ax_pos.plot(tt, xyz[:, k], label=f"object {axis} (truth)")
        if hand == "heidari":
            # the object is fixed by design; what the world shows is the tendons' pull
            for key in ("thumb_tension_n", "index_tension_n"):
                ax_ang.plot(tt, [float(s.truth.get(key, math.nan)) for s in truth],
                            label=f"{key.split('_')[0]} tendon tension (truth)")
            ax_ang.set_ylabel("tendon tension, N")
        else:
            ax_ang.plot(tt, [p["angle_deg"] for p in poses], label="object angle (truth)")
            ax_ang.set_ylabel("object angle, deg")
    planned_drawn: set[tuple[float, ...]] = set()
    for c in result.comparisons:
        planned = c.planned.get("pose")
        if isinstance(planned, list) and len(planned) == 3 and \
                tuple(planned) not in planned_drawn:
            planned_drawn.add(tuple(planned))
            for k, axis in enumerate("xy"):
                ax_pos.axhline(planned[k], ls="--", lw=0.8, color=f"C{k}",
                               label=f"planned {axis}")
            ax_ang.axhline(planned[2], ls="--", lw=0.8, color="C0", label="planned yaw")
    t_s = series["t_s"] - t0
    measured = series["position"]
    shown_units: set[str] = set()
    for j, name in enumerate(series["joints"]):
        scale, unit = _scaled((units or {}).get(name, "rad"))
        column = measured[:, j] if measured.size else np.array([])
        finite = np.isfinite(column) if column.size else np.zeros(0, dtype=bool)
        if finite.any():
            # cycles whose read did not reach the joint (NaN) are left out, not drawn as 0
            ax_joint.plot(t_s[finite], scale * column[finite],
                          label=f"{name} (measured, {unit})")
            shown_units.add(unit)
        elif name in series["commanded"]:
            ts, vs = series["commanded"][name]
            ax_joint.step(np.asarray(ts) - t0, scale * np.asarray(vs), where="post",
                          label=f"{name} (commanded, {unit}; no feedback)")
            shown_units.add(unit)
    for ax in axes:
        for k, p in enumerate(result.phases):
            ax.axvspan(p.started_s, p.ended_s, color=f"C{k % 10}", alpha=0.08)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    for p in result.phases:
        ax_pos.text(p.started_s, ax_pos.get_ylim()[1], p.name,
                    va="top", fontsize=8)
    ax_pos.set_ylabel("object position, mm")
    ax_joint.set_ylabel(f"joint position, {' / '.join(sorted(shown_units)) or 'deg'}")
    ax_joint.set_xlabel("time since the program started, s")
    fig.suptitle(f"handctl demo --profile {hand}")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return path

