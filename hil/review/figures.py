"""The paper's result figures (Figs. 8-11) drawn from recordings, with matplotlib's Agg backend.

Fig. 8: q4 with and without swing damping, the compensation signal (lqr_velocity) on the right
axis. Figs. 9-10: tool point x1, x2 in L (reference dashed, measured solid) with q4 below.
Fig. 11: tracking under heave in W: heave, the tool's global vertical deviation, q4.
Ship to ship: the target's motion relative to the crane (what it has to make) and the tool's error relative to
the target, per axis in W's x-z plane (hil.review.motion.ship_to_ship_metrics).
Several recordings of a kind are overlaid, labelled by scenario name.
"""
from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hil.review.session import ReviewSession  # noqa: E402

FIGURE_FILES = {"fig08": "fig08_swing_damping.png", "fig09_10": "fig09_10_line_tracking.png",
                "fig11": "fig11_heave_tracking.png", "ship_to_ship": "ship_to_ship_relative.png"}
_DPI = 110
# The paper's colours for one recording of each kind; more recordings take the cycle.
_OFF_COLOR, _ON_COLOR, _CONTROL_COLOR = "tab:red", "tab:blue", "tab:green"


def _colors(sessions: Sequence[ReviewSession]) -> list[str]:
    if len(sessions) <= 2 and len({s.scenario.controller.swing_damping == "off" for s in sessions}) == len(sessions):
        return [_OFF_COLOR if s.scenario.controller.swing_damping == "off" else _ON_COLOR for s in sessions]
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return [cycle[i % len(cycle)] for i in range(len(sessions))]


def legend_names(sessions: Sequence[ReviewSession]) -> dict[int, str]:
    """The scenario name, or with the file name where two recordings share a scenario."""
    counts = Counter(s.name for s in sessions)
    return {id(s): s.name if counts[s.name] == 1 else f"{s.name} [{s.path.name}]" for s in sessions}


def _label(s: ReviewSession, names: dict[int, str]) -> str:
    return f"{names[id(s)]} (swing damping {s.scenario.controller.swing_damping})"


def fig08(sessions: Sequence[ReviewSession], path: Path, names: dict[int, str] | None = None) -> Path:
    names = names or legend_names(sessions)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    right = ax.twinx()
    # Undamped runs first so the damped ones are drawn on top of them.
    ordered = sorted(zip(sessions, _colors(sessions)), key=lambda sc: sc[0].scenario.controller.swing_damping != "off")
    for s, color in ordered:
        t = s.series.t_s
        ax.plot(t, np.degrees(s.series.q[:, 3]), color=color, lw=1.3, label=f"q4, {_label(s, names)}")
        if s.scenario.controller.swing_damping != "off":
            right.plot(t, s.series.lqr_velocity_mps, color=_CONTROL_COLOR if len(sessions) <= 2 else color,
                       lw=1.0, ls="--", label=f"lqr_velocity, {names[id(s)]}")
    ax.axhline(0.0, color="0.6", lw=0.6)
    damped = [s.series.t_s[-1] for s in sessions if s.scenario.controller.swing_damping != "off"]
    longest = max(s.series.t_s[-1] for s in sessions)
    if damped and max(damped) < longest:  # compare over the damped run's window
        ax.set_xlim(0.0, max(damped))
        ax.set_xlabel(f"session time [s]  (shown: the first {max(damped):.1f} s of {longest:.1f} s)"
                      + _mark_session([ax], sessions))
    else:
        ax.set_xlabel("session time [s]" + _mark_session([ax], sessions))
    ax.set_ylabel("pendulum angle q4 [deg]")
    right.set_ylabel("compensation: lqr_velocity [m/s]")
    _align_zero(ax, right)
    _legend(ax, right)
    ax.set_title("Fig. 8: free pendulum oscillation q4 with and without compensation")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def fig09_10(sessions: Sequence[ReviewSession], path: Path, names: dict[int, str] | None = None) -> Path:
    names = names or legend_names(sessions)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    colors = _colors(sessions)
    for s, color in zip(sessions, colors):
        t = s.series.t_s
        for i, ax in enumerate(axes[:2]):
            ax.plot(t, s.series.x_ref_local_m[:, i], color=color, lw=1.0, ls="--", label=f"reference, {names[id(s)]}")
            ax.plot(t, s.series.tool_local_m[:, i], color=color, lw=1.5, label=f"measured, {_label(s, names)}")
        axes[2].plot(t, np.degrees(s.series.q[:, 3]), color=color if len(sessions) > 1 else "black", lw=1.2,
                     label=f"q4, {names[id(s)]}")
    task = sessions[0].scenario.task
    for ax in axes:
        ax.axvspan(task.move_start_s, task.move_start_s + task.move_duration_s, color="0.9", zorder=0)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("x1 (local) [m]")
    axes[1].set_ylabel("x2 (local) [m]")
    axes[2].set_ylabel("pendulum angle q4 [deg]")
    axes[2].set_xlabel("session time [s]  (grey: the move)" + _mark_session(axes, sessions))
    axes[0].legend(fontsize=7, loc="best")
    axes[2].legend(fontsize=7, loc="best")
    axes[0].set_title("Figs. 9-10: tool-point tracking of a straight line, reference and measured")
    return _save(fig, path)


def fig11(sessions: Sequence[ReviewSession], path: Path, names: dict[int, str] | None = None) -> Path:
    names = names or legend_names(sessions)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    colors = _colors(sessions) if len(sessions) > 1 else [_ON_COLOR]
    for s, color in zip(sessions, colors):
        t = s.series.t_s
        target_z = s.scenario.task.point_m[1]
        deviation = s.series.tool_global_m[:, 1] - target_z
        axes[0].plot(t, s.series.heave_m, color="tab:red" if len(sessions) == 1 else color, lw=1.0, ls=":",
                     label=f"heave, {names[id(s)]}")
        axes[0].plot(t, deviation, color=color, lw=1.4, label=f"tool global vertical - target, {_label(s, names)}")
        axes[1].plot(t, 1e3 * deviation, color=color, lw=1.1, label=f"tool global vertical - target, {names[id(s)]}")
        horizontal = s.series.tool_global_m[:, 0] - s.scenario.task.point_m[0]  # what pitch and surge move
        axes[1].plot(t, 1e3 * horizontal, color=color, lw=0.9, ls="--", label=f"... horizontal, {names[id(s)]}")
        axes[2].plot(t, np.degrees(s.series.q[:, 3]), color="black" if len(sessions) == 1 else color, lw=1.1,
                     label=f"q4, {names[id(s)]}")
    return _finish_w_frame(fig, axes, sessions, path, "vertical [m]", "tool error in W [mm]",
                           "Fig. 11: tracking with heave motion, global frame")


def ship_to_ship(sessions: Sequence[ReviewSession], path: Path, names: dict[int, str] | None = None) -> Path:
    from hil.review.motion import deck_deviation

    names = names or legend_names(sessions)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    colors = _colors(sessions) if len(sessions) > 1 else [_ON_COLOR]
    for s, color in zip(sessions, colors):
        t, sr = s.series.t_s, s.series
        hold = np.asarray(s.scenario.task.point_m, dtype=float)
        relative = sr.target_m - deck_deviation(hold, sr.deck_pose, sr.base_offset_m)
        error = sr.tool_global_m - (hold + sr.target_m)
        for i, (axis, ls) in enumerate((("horizontal", "--"), ("vertical", "-"))):
            axes[0].plot(t, 1e3 * relative[:, i], color=color, lw=1.0, ls=ls, label=f"{axis}, {names[id(s)]}")
            axes[1].plot(t, 1e3 * error[:, i], color=color, lw=1.0, ls=ls, label=f"{axis}, {names[id(s)]}")
        axes[2].plot(t, np.degrees(sr.q[:, 3]), color="black" if len(sessions) == 1 else color, lw=1.1,
                     label=f"q4, {names[id(s)]}")
    return _finish_w_frame(fig, axes, sessions, path, "target relative to crane [mm]", "tool - target in W [mm]",
                           "Ship to ship: relative motion and the tool's residual, global frame")


def _finish_w_frame(fig, axes, sessions: Sequence[ReviewSession], path: Path, top_label: str, middle_label: str,
                    title: str) -> Path:
    """The three stacked W-frame axes of fig11 and ship_to_ship: labels (q4 at the bottom), session marks, legends."""
    axes[0].set_ylabel(top_label)
    axes[1].set_ylabel(middle_label)
    axes[2].set_ylabel("pendulum angle q4 [deg]")
    axes[2].set_xlabel("session time [s]" + _mark_session(axes, sessions))
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[0].set_title(title)
    return _save(fig, path)


_DRAW = {"fig08": fig08, "fig09_10": fig09_10, "fig11": fig11, "ship_to_ship": ship_to_ship}


def write_figures(sessions: Sequence[ReviewSession], out_dir: Path) -> dict[str, Path]:
    """Every figure that applies to at least one session; a figure overlays all the sessions
    it applies to. Returns {figure kind: PNG path}."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = {}
    for kind, draw in _DRAW.items():
        chosen = [s for s in sessions if kind in s.figure_kinds and len(s.series.t_s) > 1
                  and (kind != "ship_to_ship" or s.series.target_m is not None)]
        if chosen:
            written[kind] = draw(chosen, out_dir / FIGURE_FILES[kind], legend_names(chosen))
    return written


_SAFE_COLOR, _MISSED_COLOR, _LOST_COLOR = "tab:red", "tab:orange", "0.3"


def _mark_session(axes, sessions: Sequence[ReviewSession]) -> str:
    """Shade every SAFE stretch and every run of missed deadlines on each axis; the x-label's note."""
    safe = missed = lost = False
    for s in sessions:
        v = s.verdict
        gone = s.damage_intervals() if s.damaged or s.truncated else []
        for ax in axes:
            for a, b in v.safe_intervals:
                ax.axvspan(a, max(b, a + 0.005), color=_SAFE_COLOR, alpha=0.12, lw=0, zorder=0)
            for a, b in v.missed_intervals:
                ax.axvspan(a, max(b, a + 0.005), color=_MISSED_COLOR, alpha=0.35, lw=0, zorder=0)
            for a, b in gone:
                ax.axvspan(a, max(b, a + 0.005), color=_LOST_COLOR, alpha=0.3, lw=0, zorder=0, hatch="//")
        safe, missed, lost = safe or bool(v.safe_intervals), missed or bool(v.missed_intervals), lost or bool(gone)
    notes = [what for what, shown in (("red: adapter SAFE", safe), ("orange: deadlines missed", missed),
                                      ("grey hatched: recording lost (damaged)", lost)) if shown]
    return f"  ({'; '.join(notes)})" if notes else ""


def _align_zero(left, right) -> None:
    """Put zero at the same height on both axes so the signals compare at a glance."""
    lo, hi = left.get_ylim()
    rlo, rhi = right.get_ylim()
    if lo < 0 < hi and rhi > rlo:
        frac = -lo / (hi - lo)
        span = max(abs(rlo) / max(frac, 1e-9), abs(rhi) / max(1 - frac, 1e-9))
        right.set_ylim(-frac * span, (1 - frac) * span)


def _legend(left, right) -> None:
    handles, labels = left.get_legend_handles_labels()
    h2, l2 = right.get_legend_handles_labels()
    left.legend(handles + h2, labels + l2, fontsize=8, loc="upper right")


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path
