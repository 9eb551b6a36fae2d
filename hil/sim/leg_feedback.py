"""The platform's pose from its leg-length feedback, as the controller measures it (numba-compiled).

The Stewart forward kinematics of platform_motion.stewart (Newton on the six leg lengths, the same rotation
convention R_BP = Rz(yaw) Ry(pitch) Rx(roll)), compiled: every control period of a moving-deck session
needs one, started from the commanded pose, and numpy's small-matrix calls cost milliseconds per solve
where this costs microseconds. hil.sim.loop and hil.sim.compiled call the same function, so their numbers
agree bit for bit.
"""
from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

import platform_motion as pm

TOLERANCE_M = 1e-10  # every leg's length at the pose within this of its measured one
MAX_ITERATIONS = 20


@njit(cache=True, error_model="numpy")
def _newton(base, anchors, neutral_m, legs, q):
    """Newton on the six leg lengths from q (surge, sway, heave, roll, pitch, yaw), in place; converged?"""
    jac = np.empty((6, 6))
    res = np.empty(6)
    for _ in range(MAX_ITERATIONS):
        cr, sr = math.cos(q[3]), math.sin(q[3])
        cp, sp = math.cos(q[4]), math.sin(q[4])
        cy, sy = math.cos(q[5]), math.sin(q[5])
        rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
        drz = np.array([[-sy, -cy, 0.0], [cy, -sy, 0.0], [0.0, 0.0, 0.0]])
        dry = np.array([[-sp, 0.0, cp], [0.0, 0.0, 0.0], [-cp, 0.0, -sp]])
        drx = np.array([[0.0, 0.0, 0.0], [0.0, -sr, -cr], [0.0, cr, -sr]])
        rzy = rz @ ry
        rot = rzy @ rx
        d_roll, d_pitch, d_yaw = rzy @ drx, rz @ dry @ rx, drz @ ry @ rx
        worst = 0.0
        for i in range(6):
            a = anchors[i]
            v = rot @ a
            v[0] += q[0] - base[i, 0]
            v[1] += q[1] - base[i, 1]
            v[2] += neutral_m + q[2] - base[i, 2]
            length = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            u = v / length
            res[i] = length - legs[i]
            worst = max(worst, abs(res[i]))
            jac[i, 0], jac[i, 1], jac[i, 2] = u[0], u[1], u[2]
            jac[i, 3] = u @ (d_roll @ a)
            jac[i, 4] = u @ (d_pitch @ a)
            jac[i, 5] = u @ (d_yaw @ a)
        if worst <= TOLERANCE_M:
            return True
        q -= np.linalg.solve(jac, res)
    return False


@functools.lru_cache(maxsize=8)
def _anchors(geometry: pm.StewartGeometry) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(geometry.base_anchors_m, dtype=np.float64), np.asarray(geometry.platform_anchors_m, dtype=np.float64)


def pose_from_leg_lengths(geometry: pm.StewartGeometry, leg_lengths_m, guess: pm.Pose) -> pm.Pose:
    """The pose whose legs have these lengths, Newton from `guess` (the commanded pose: one or two steps for
    the feedback's noise). Raises platform_motion.ForwardKinematicsError if it does not converge."""
    base, anchors = _anchors(geometry)
    legs = np.asarray(leg_lengths_m, dtype=np.float64)
    q = np.array(guess.as_tuple(), dtype=np.float64)
    if legs.shape != (6,) or not np.all(np.isfinite(legs)) or not _newton(base, anchors, geometry.neutral_height_m,
                                                                            legs, q):
        raise pm.ForwardKinematicsError(f"{geometry.name}: no pose within {TOLERANCE_M} m of the leg lengths "
                                        f"{tuple(legs.tolist())} from {guess}")
    return pm.Pose.from_tuple(q.tolist())
