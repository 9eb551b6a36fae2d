"""Redundancy resolution: weighted pseudo-inverse (10)-(12) and joint-limit avoidance (14)-(15).

Correction to the paper (docs/conventions.md): eq. (13) as printed climbs h. With the W-weighted
projector of (12) we descend in the W metric, qd0 = -k W^-1 dh/dq, which never raises h.
"""
from __future__ import annotations

from .model import CraneGeometry


class SingularPoseError(ValueError):
    """weighted_solve at a singular pose; args = (det J W^-1 J^T,) so compiled callers can raise it too."""

    def __str__(self) -> str:
        return f"Jacobian is singular (det J W^-1 J^T = {self.args[0]:.3e}): the crane is at a singular pose"


def inverse_weights(velocity_lower: tuple[float, ...], velocity_upper: tuple[float, ...]) -> tuple[float, ...]:
    """Diagonal of W^-1 where W_i = 1 / (v_i^U - v_i^L)^2, eq. (10)."""
    out = []
    for lo, hi in zip(velocity_lower, velocity_upper, strict=True):
        if not hi > lo:
            raise ValueError(f"joint velocity limits must satisfy lower < upper, got [{lo}, {hi}]")
        out.append((hi - lo) ** 2)
    return tuple(out)


def weighted_solve(
    jac: tuple[float, ...],
    w_inv: tuple[float, float, float],
    xd1: float,
    xd2: float,
    qd0: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> tuple[float, float, float]:
    """qd = J_W+ xd + (I - J_W+ J) qd0, eqs. (11)-(12), closed form for a 2x3 J.

    Rewritten as qd = qd0 + J_W+ (xd - J qd0): one 2x2 solve, no matrices.
    """
    j11, j12, j13, j21, j22, j23 = jac
    w1, w2, w3 = w_inv
    # M = J W^-1 J^T (2x2, symmetric)
    m11 = w1 * j11 * j11 + w2 * j12 * j12 + w3 * j13 * j13
    m12 = w1 * j11 * j21 + w2 * j12 * j22 + w3 * j13 * j23
    m22 = w1 * j21 * j21 + w2 * j22 * j22 + w3 * j23 * j23
    det = m11 * m22 - m12 * m12
    if det <= 1e-12 * (m11 * m22 + 1e-300):
        raise SingularPoseError(det)
    r1 = xd1 - (j11 * qd0[0] + j12 * qd0[1] + j13 * qd0[2])
    r2 = xd2 - (j21 * qd0[0] + j22 * qd0[1] + j23 * qd0[2])
    y1 = (m22 * r1 - m12 * r2) / det
    y2 = (m11 * r2 - m12 * r1) / det
    return (
        qd0[0] + w1 * (j11 * y1 + j21 * y2),
        qd0[1] + w2 * (j12 * y1 + j22 * y2),
        qd0[2] + w3 * (j13 * y1 + j23 * y2),
    )


def joint_limit_cost(geometry: CraneGeometry, q: tuple[float, float, float]) -> float:
    """h(q) of eq. (14) with the mid-range a_i of eq. (15): 0 at mid-range, 1/3 per joint at a limit."""
    total = 0.0
    for qi, lo, hi in zip(q, geometry.q_min, geometry.q_max):
        mid = 0.5 * (hi + lo)
        total += ((qi - mid) / (mid - hi)) ** 2
    return total / 3.0


def _limit_gradient(qi: float, lo: float, hi: float) -> float:
    mid = 0.5 * (hi + lo)
    return 2.0 / 3.0 * (qi - mid) / (mid - hi) ** 2


def joint_limit_gradient(geometry: CraneGeometry, q: tuple[float, float, float]) -> tuple[float, float, float]:
    """dh/dq of eq. (14)."""
    lo, hi = geometry.q_min, geometry.q_max
    return (_limit_gradient(q[0], lo[0], hi[0]), _limit_gradient(q[1], lo[1], hi[1]), _limit_gradient(q[2], lo[2], hi[2]))


def null_space_velocity(
    geometry: CraneGeometry, w_inv: tuple[float, float, float], q: tuple[float, float, float], gain: float
) -> tuple[float, float, float]:
    """qd0 = -gain W^-1 dh/dq: steepest descent of h in the W metric."""
    g = joint_limit_gradient(geometry, q)
    return (-gain * w_inv[0] * g[0], -gain * w_inv[1] * g[1], -gain * w_inv[2] * g[2])
