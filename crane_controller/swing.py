"""Swing damping of the unactuated q4 by LQR, eqs. (27)-(32), and our default 4-state form.

Paper form (as printed, with the corrections of docs/conventions.md: B a column, i_ss = -K x_ss,
i_ss = xdd_P1): x_ss = [q4, qd4]; the integral of i_ss is added to xd_ref's x1 component.
It knows no tool position, so the integral settles at a leftover velocity that the Kp loop
turns into a lasting tool offset (kept, and shown in the metrics).

Default form "lqr4": x = [d, dd, q4, qd4], where d is the compensation's offset of the x1
reference from the path (dd_dot = i). The offset and its rate are fed to both x_ref and
xd_ref, so the tracking loop follows them instead of fighting them, and the LQR brings the
offset back to zero: no lasting tool offset.
"""
from __future__ import annotations

from typing import Literal, NamedTuple

import numpy as np

from .model import GRAVITY_MPS2, PayloadModel

SwingDampingMode = Literal["lqr4", "paper", "off"]


def pendulum_state_space(payload: PayloadModel) -> tuple[np.ndarray, np.ndarray]:
    """A, B of eqs. (29)-(30), linearised about q4 = 0 with input xdd_P1."""
    jp = payload.inertia_pivot_kgm2
    mgl = payload.mass_kg * GRAVITY_MPS2 * payload.com_distance_m
    a = np.array([[0.0, 1.0], [-mgl / jp, -payload.damping_Nms / jp]])
    b = np.array([[0.0], [-payload.mass_kg * payload.com_distance_m / jp]])
    return a, b


def offset_pendulum_state_space(payload: PayloadModel) -> tuple[np.ndarray, np.ndarray]:
    """A, B on [d, dd, q4, qd4] with input i = xdd_P1 (= d's acceleration)."""
    a2, b2 = pendulum_state_space(payload)
    a = np.zeros((4, 4))
    a[0, 1] = 1.0
    a[2:, 2:] = a2
    b = np.array([[0.0], [1.0], [b2[0, 0]], [b2[1, 0]]])
    return a, b


def lqr_gain(a: np.ndarray, b: np.ndarray, q_diag: tuple[float, ...], r: float) -> tuple[float, ...]:
    """K of eq. (31) from python-control's Riccati solver."""
    import control  # imported here: design time only, never in the loop

    k, _, _ = control.lqr(a, b, np.diag(q_diag), np.array([[r]]))
    return tuple(float(v) for v in np.asarray(k).ravel())


class SwingState(NamedTuple):
    velocity_mps: float  # integral of i_ss (the compensation velocity)
    offset_m: float  # integral of that (lqr4 only)
    accel_mps2: float  # the last i_ss


SWING_REST = SwingState(0.0, 0.0, 0.0)


def swing_step(
    mode: str, gain: tuple[float, ...], state: SwingState, q4: float, qd4: float, dt_s: float
) -> SwingState:
    if mode == "off":
        return SWING_REST
    if mode == "paper":
        accel = -(gain[0] * q4 + gain[1] * qd4)
        return SwingState(state.velocity_mps + accel * dt_s, 0.0, accel)
    accel = -(gain[0] * state.offset_m + gain[1] * state.velocity_mps + gain[2] * q4 + gain[3] * qd4)
    velocity = state.velocity_mps + accel * dt_s
    # Semi-implicit: the offset integrates the updated velocity (keeps the double integrator stable).
    return SwingState(velocity, state.offset_m + velocity * dt_s, accel)
