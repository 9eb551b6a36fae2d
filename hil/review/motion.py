"""Motion-compensation efficiency for any deck motion, in W's x-z plane (the crane's plane).

    D(t) = R_WL(t) (x_ref,L(t) + r0) - r0 + p(t) - x_ref,W(t)

is the tool-point deviation the deck's motion would cause if the joints followed the reference in the
deck frame only (an uncompensated crane: x_ref,L takes the reference's coordinates in L), R_WL the deck's
in-plane rotation by phi = -pitch, p = [surge, heave] (docs/conventions.md, "Frames"). With e = tool - x_ref,W:

    efficiency = 1 - RMS(|e|) / RMS(|D|),

and per axis (horizontal, vertical) only where that axis's RMS(D) is at least 1 mm, else its residual in
mm. For pure heave D = [0, heave], so the vertical part is the heave-compensation efficiency.

The deck pose the controller is given limits what any tracking can reach: with the MRU as the motion source
(hil.plant.mru), `pose_error_at_tool` is where a perfectly tracking crane would put the tool from that
measured pose (its heave, surge and angle errors, the filter's and the latency's included) minus x_ref,W, and
the preset's ceiling is 1 - RMS(|that|) / RMS(|D|).

A planar crane cannot act out of its plane: the tool's displacement along the platform's y (sway, and what
roll and yaw turn out of the plane, by the full rigid transform of pose.py) is reported apart, as RMS.
"""
from __future__ import annotations

import math

import numpy as np

MIN_AXIS_DEVIATION_M = 1.0e-3  # below this RMS(D) an axis's efficiency means nothing: its residual instead


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")


def deck_deviation(x_ref_w: np.ndarray, deck_pose: np.ndarray, base_offset_m: tuple[float, float]) -> np.ndarray:
    """D (n, 2) of the reference x_ref_w (n, 2 or 2) held in W on a deck at deck_pose (n, 6, pose.py order)."""
    phi = -deck_pose[:, 4]
    c, s = np.cos(phi), np.sin(phi)
    r0 = np.asarray(base_offset_m, dtype=float)
    ref = np.broadcast_to(np.asarray(x_ref_w, dtype=float), (len(phi), 2))
    a0, a1 = ref[:, 0] + r0[0], ref[:, 1] + r0[1]
    d0 = (c * a0 - s * a1) - r0[0] + deck_pose[:, 0] - ref[:, 0]
    d1 = (s * a0 + c * a1) - r0[1] + deck_pose[:, 2] - ref[:, 1]
    return np.column_stack([d0, d1])


def out_of_plane_m(tool_local_m: np.ndarray, deck_pose: np.ndarray, base_offset_m: tuple[float, float]) -> np.ndarray:
    """The tool point's displacement out of the crane's plane (the platform's y, m): P_B = p + R_BP (tool_L + r0)."""
    roll, pitch, yaw = deck_pose[:, 3], deck_pose[:, 4], deck_pose[:, 5]
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    ax = tool_local_m[:, 0] + base_offset_m[0]  # the crane's plane is the deck's x-z plane: a_y = 0
    az = tool_local_m[:, 1] + base_offset_m[1]
    return deck_pose[:, 1] + sy * cp * ax + (sy * sp * cr - cy * sr) * az  # row y of Rz Ry Rx


def motion_metrics(tool_global_m: np.ndarray, tool_local_m: np.ndarray, x_ref_w: np.ndarray, deck_pose: np.ndarray,
                   base_offset_m: tuple[float, float]) -> dict:
    """The C_motion_* metrics over the rows given (the caller picks the window)."""
    d = deck_deviation(x_ref_w, deck_pose, base_offset_m)
    e = tool_global_m - np.broadcast_to(np.asarray(x_ref_w, dtype=float), tool_global_m.shape)
    d_rms = _rms(np.linalg.norm(d, axis=1))
    out: dict = {
        "C_motion_efficiency": 1.0 - _rms(np.linalg.norm(e, axis=1)) / d_rms if d_rms > 0.0 else None,
        "C_motion_deviation_rms_m": d_rms,
    }
    for axis, name in ((0, "horizontal"), (1, "vertical")):
        d_axis, e_axis = _rms(d[:, axis]), _rms(e[:, axis])
        out[f"C_motion_efficiency_{name}"] = 1.0 - e_axis / d_axis if d_axis >= MIN_AXIS_DEVIATION_M else None
        out[f"C_motion_residual_{name}_mm"] = 1000.0 * e_axis
        out[f"C_motion_deviation_{name}_rms_m"] = d_axis
    y = out_of_plane_m(tool_local_m, deck_pose, base_offset_m)
    out["C_motion_out_of_plane_rms_mm"] = 1000.0 * _rms(y) if not math.isnan(_rms(y)) else None
    return out


def pose_error_at_tool(x_ref_w: np.ndarray, deck_pose: np.ndarray, deck_measured: np.ndarray,
                       base_offset_m: tuple[float, float]) -> np.ndarray:
    """(n, 2) tool error in W of a crane that holds x_ref_w exactly in the deck frame the measured pose gives:
    x_L = R(phi_m)^T (x_ref,W - p_m + r0) - r0 (the controller's mapping), put back on the true deck,
    R(phi) (x_L + r0) - r0 + p, less x_ref,W. deck_measured: (n, 3) surge, heave, phi."""
    ref = np.broadcast_to(np.asarray(x_ref_w, dtype=float), (len(deck_pose), 2))
    r0 = np.asarray(base_offset_m, dtype=float)
    cm, sm = np.cos(deck_measured[:, 2]), np.sin(deck_measured[:, 2])
    w0, w1 = ref[:, 0] - deck_measured[:, 0] + r0[0], ref[:, 1] - deck_measured[:, 1] + r0[1]
    l0, l1 = cm * w0 + sm * w1, -sm * w0 + cm * w1  # x_L + r0
    phi = -deck_pose[:, 4]
    c, s = np.cos(phi), np.sin(phi)
    return np.column_stack([c * l0 - s * l1 - r0[0] + deck_pose[:, 0] - ref[:, 0],
                            s * l0 + c * l1 - r0[1] + deck_pose[:, 2] - ref[:, 1]])


def pose_ceiling_metrics(tool_global_m: np.ndarray, x_ref_w: np.ndarray, deck_pose: np.ndarray,
                         deck_measured: np.ndarray, base_offset_m: tuple[float, float]) -> dict:
    """The C_mru_* metrics: the ceiling the measured pose allows, and the residual against it."""
    d_rms = _rms(np.linalg.norm(deck_deviation(x_ref_w, deck_pose, base_offset_m), axis=1))
    err = pose_error_at_tool(x_ref_w, deck_pose, deck_measured, base_offset_m)
    err_rms = _rms(np.linalg.norm(err, axis=1))
    e = tool_global_m - np.broadcast_to(np.asarray(x_ref_w, dtype=float), tool_global_m.shape)
    residual = _rms(np.linalg.norm(e, axis=1))
    return {
        "C_mru_ceiling": 1.0 - err_rms / d_rms if d_rms > 0.0 else None,
        "C_mru_tool_error_rms_mm": 1000.0 * err_rms,  # the pose error seen at the tool
        "C_mru_tool_error_horizontal_rms_mm": 1000.0 * _rms(err[:, 0]),
        "C_mru_tool_error_vertical_rms_mm": 1000.0 * _rms(err[:, 1]),
        "C_mru_residual_over_ceiling": residual / err_rms if err_rms > 0.0 else None,  # the target: <= 1.5
    }


def ship_to_ship_metrics(t_s: np.ndarray, tool_global_m: np.ndarray, target_m: np.ndarray, x_ref_w: np.ndarray,
                         deck_pose: np.ndarray, base_offset_m: tuple[float, float]) -> dict:
    """The S2S_* metrics of a tool point following a point on a second vessel, in the crane's plane.

    The target in W is x_ref,W + target_m (the followed point's displacement from neutral). The relative motion
    is the target's motion relative to a crane whose joints stay put on its own moving deck: target - (the tool
    such a crane would carry, x_ref,W + D), so target_m - D; what the crane has to make. The relative error is
    tool - target. Their ratio is the ship-to-ship residual (the target: <= 3 %)."""
    target_w = np.broadcast_to(np.asarray(x_ref_w, dtype=float), target_m.shape) + target_m
    relative = target_m - deck_deviation(x_ref_w, deck_pose, base_offset_m)
    e = tool_global_m - target_w
    m_rms, e_rms = _rms(np.linalg.norm(relative, axis=1)), _rms(np.linalg.norm(e, axis=1))
    speed = np.linalg.norm(np.gradient(relative, t_s, axis=0), axis=1) if len(t_s) > 2 else np.zeros(len(t_s))
    out: dict = {
        "S2S_relative_motion_rms_mm": 1000.0 * m_rms,
        "S2S_relative_error_rms_mm": 1000.0 * e_rms,
        "S2S_error_over_motion": e_rms / m_rms if m_rms > 0.0 else None,  # the target: <= 0.03
        "S2S_target_motion_rms_mm": 1000.0 * _rms(np.linalg.norm(target_m, axis=1)),
        "S2S_relative_speed_rms_mps": _rms(speed),
        "S2S_relative_speed_peak_mps": float(np.max(speed)) if len(speed) else float("nan"),
    }
    for axis, name in ((0, "horizontal"), (1, "vertical")):
        m_axis, e_axis = _rms(relative[:, axis]), _rms(e[:, axis])
        out[f"S2S_relative_motion_{name}_rms_mm"] = 1000.0 * m_axis
        out[f"S2S_relative_error_{name}_rms_mm"] = 1000.0 * e_axis
        out[f"S2S_error_over_motion_{name}"] = e_axis / m_axis if m_axis >= MIN_AXIS_DEVIATION_M else None
    return out
