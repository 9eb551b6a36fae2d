"""Metrics of a session, computed from its series (in memory or read back from the MCAP).

A (hold, payload released): time until |q4| stays below 1 deg, its peak, the tool point's largest
excursion. B (line): deviation from the line during the move (RMS, max), peak swing during the
move, residual swing from two pendulum periods after arrival. C (heave): compensation efficiency
= 1 - RMS(global vertical tool deviation) / RMS(heave) and the pendulum's RMS and peak, both after
the first 10 s, and beside it the motion-compensation efficiency of any deck motion (heave, pitch,
surge: hil.review.motion), per axis, with the out-of-plane part apart. Every session: the tool point's lasting offset from its final target (what the
paper's LQR form leaves behind).
"""
from __future__ import annotations

import math

import numpy as np

from hil.review.motion import motion_metrics, pose_ceiling_metrics, ship_to_ship_metrics
from hil.review.series import SessionSeries
from hil.scenario.schema import Scenario

SETTLE_DEG = 1.0
RESIDUAL_DEG = 0.5
HEAVE_SKIP_S = 10.0


def pendulum_period_s(com_distance_m: float, mass_kg: float, inertia_com_kgm2: float, g: float = 9.81) -> float:
    """Small-angle period 2 pi sqrt(J_P / (m g Lc))."""
    jp = inertia_com_kgm2 + mass_kg * com_distance_m**2
    return 2.0 * math.pi * math.sqrt(jp / (mass_kg * g * com_distance_m))


def settle_time_s(t: np.ndarray, value: np.ndarray, threshold: float, after_s: float = 0.0) -> float | None:
    """First time after which |value| stays below threshold (None if it never does by the end)."""
    sel = t >= after_s
    t, v = t[sel], np.abs(value[sel])
    if len(t) == 0 or v[-1] >= threshold:
        return None
    above = np.nonzero(v >= threshold)[0]
    return float(t[0]) if len(above) == 0 else float(t[above[-1] + 1])


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")


class NoSamplesError(ValueError):
    """A session with no periods recorded: there is nothing to judge."""


def compute(series: SessionSeries, scenario: Scenario, period_s: float) -> dict:
    t = series.t_s
    if len(t) == 0:
        raise NoSamplesError(f"scenario {scenario.name}: the recording holds no control period "
                             "(no plant/state samples), so there are no metrics")
    q4_deg = np.degrees(series.q[:, 3])
    task = scenario.task
    final_target = np.array(task.end_m if task.kind == "line" else task.point_m)
    out: dict = {
        "scenario": scenario.name,
        "swing_damping": scenario.controller.swing_damping,
        "prediction": (f"{scenario.controller.prediction}, surge/heave/angle "
                       + "/".join(f"{1000.0 * h:g}" for h in scenario.controller.prediction_horizon_s) + " ms ahead"
                       if scenario.controller.prediction != "off" else "off"),
        "duration_s": float(t[-1] + (t[1] - t[0])) if len(t) > 1 else 0.0,
        "pendulum_period_s": period_s,
        "q4_peak_deg": float(np.max(np.abs(q4_deg))),
        "q4_estimate_rms_error_deg": _rms(np.degrees(series.q4_estimate_rad - series.q[:, 3])),
        "valve_saturated_fraction": float(np.mean(series.valve_scale < 1.0)),
    }
    tail = t >= t[-1] - max(1.0, 0.1 * t[-1])
    offset = series.tool_global_m[tail] - final_target
    out["lasting_tool_offset_m"] = float(np.linalg.norm(np.mean(offset, axis=0)))
    out["lasting_lqr_velocity_mps"] = float(np.mean(series.lqr_velocity_mps[tail]))

    if task.kind == "hold" and scenario.platform.profile == "none":
        settle = settle_time_s(t, q4_deg, SETTLE_DEG)
        out["A_settle_time_s"] = settle
        out["A_settle_periods"] = None if settle is None else settle / period_s
        out["A_q4_peak_deg"] = out["q4_peak_deg"]
        out["A_tool_excursion_max_m"] = float(np.max(np.linalg.norm(series.tool_global_m - final_target, axis=1)))
    if task.kind == "line":
        start, end = np.array(task.point_m), np.array(task.end_m)
        d = (end - start) / np.linalg.norm(end - start)
        normal = np.array([-d[1], d[0]])
        t_arrive = task.move_start_s + task.move_duration_s
        during = (t >= task.move_start_s) & (t <= t_arrive)
        deviation = (series.tool_global_m - start) @ normal
        out["B_line_deviation_rms_m"] = _rms(deviation[during])
        out["B_line_deviation_max_m"] = float(np.max(np.abs(deviation[during])))
        out["B_swing_peak_during_move_deg"] = float(np.max(np.abs(q4_deg[during])))
        after = t >= t_arrive + 2.0 * period_s
        out["B_residual_swing_deg"] = float(np.max(np.abs(q4_deg[after]))) if np.any(after) else None
        settle = settle_time_s(t, q4_deg, RESIDUAL_DEG, after_s=t_arrive)
        out["B_residual_settle_after_arrival_s"] = None if settle is None else settle - t_arrive
    if scenario.platform.profile != "none" and not np.any(t >= HEAVE_SKIP_S):
        out["C_note"] = f"session shorter than {HEAVE_SKIP_S:.0f} s: C metrics need time after the ramp-in"
    elif scenario.platform.profile != "none":
        late = t >= HEAVE_SKIP_S
        vertical_dev = series.tool_global_m[late, 1] - final_target[1]
        heave_rms = _rms(series.heave_m[late])
        out["C_heave_rms_m"] = heave_rms
        out["C_tool_vertical_rms_m"] = _rms(vertical_dev)
        out["C_tool_horizontal_rms_m"] = _rms(series.tool_global_m[late, 0] - final_target[0])
        out["C_efficiency"] = 1.0 - _rms(vertical_dev) / heave_rms if heave_rms > 0 else None
        # Beside it, the motion metric that means the same for any deck motion (hil.review.motion).
        out.update(motion_metrics(series.tool_global_m[late], series.tool_local_m[late], final_target,
                                  series.deck_pose[late], series.base_offset_m))
        if series.deck_measured is not None:  # the MRU's ceiling (hil.review.motion.pose_ceiling_metrics)
            out.update(pose_ceiling_metrics(series.tool_global_m[late], final_target, series.deck_pose[late],
                                            series.deck_measured[late], series.base_offset_m))
        out["C_q4_rms_deg"] = _rms(q4_deg[late])
        out["C_q4_peak_deg"] = float(np.max(np.abs(q4_deg[late]))) if np.any(late) else None
    if series.target_m is not None and len(t) > 2:  # ship to ship: the tool follows the second vessel's point
        # After the ramp-in as the C metrics; a session too short for that is judged whole (S2S_window_start_s says).
        start = HEAVE_SKIP_S if np.any(t >= HEAVE_SKIP_S) and np.sum(t >= HEAVE_SKIP_S) > 2 else float(t[0])
        w = t >= start
        out["S2S_window_start_s"] = start
        out.update(ship_to_ship_metrics(t[w], series.tool_global_m[w], series.target_m[w], final_target,
                                        series.deck_pose[w], series.base_offset_m))
    return out


def format_table(metrics: dict) -> str:
    lines = []
    width = max(len(k) for k in metrics)
    for key, value in metrics.items():
        if isinstance(value, float):
            text = f"{value:.6g}"
        else:
            text = "-" if value is None else str(value)
        lines.append(f"{key:<{width}}  {text}")
    return "\n".join(lines)
