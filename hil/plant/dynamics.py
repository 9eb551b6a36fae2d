"""The rig's equations of motion, compiled with numba (the plant's hot path).

State x (17): q1, q2, q3, q4 | their rates | spools 1-3 | spool rates | piston pressures 1-3.
q4 is the payload's absolute angle, so the crane and the pendulum are one 4-DOF system: Kane's
equations over links 1-3 and the payload give M(q) qdd = tau + gravity - velocity terms, and the
q4 row is exactly eq. (24) (the crane feels the payload's reaction, the pendulum the tool-point
acceleration including heave, eqs. (25)-(26)).

The base is a moving frame (docs/conventions.md, "Frames"): the deck surges by x(t), heaves by z(t)
and turns in the crane's plane by phi(t) (= -pitch: the crane plane is the platform's x-z plane)
about the platform's rotation centre, joint 1 sitting at r0 = (bx0, by0) on the deck from it. The
equations are written in the in-plane global axes (non-rotating, origin following joint 1):
q1, q2, q3 are measured on the deck, so link angles enter as q1 + phi, q1 - q2 + phi and the
links' angular rates as w + phi_dot; d/dphi of any crane point is its q1 column, so phi_ddot
adds cols_q1 * phi_ddot to each body's acceleration and I * phi_ddot to each link's angular one.
q4 stays the payload's absolute angle from the (in-plane) gravity vertical: the pendulum hangs by
gravity, not by the deck. Gravity, surge and heave together are the apparent gravity
(-xdd, -(g + zdd) cos(roll)) - a_B, a_B the acceleration of joint 1 from turning about the centre;
the out-of-plane angle (roll) only scales the in-plane gravity by cos(roll), a documented
approximation (the out-of-plane motion and its rates are not modelled: a planar plant).
With xdd = phi = phi_dot = phi_ddot = 0 and cos(roll) = 1 every operation below reduces exactly
(x + 0.0, 1.0 * x, x - (+0.0)) to the pure-heave model's, so its numbers stay bit-identical.
Per cylinder: 2nd-order spool, orifice flow (17)-(18) with supply on the
rod side, null leakage, piston-chamber pressure through bulk modulus and volume, a load-holding
valve that blocks the piston port when closed, smooth Coulomb + viscous friction, end stops.
Fixed-step RK4; the fastest pole (telescope oil column near its end, ~1.8e3 rad/s) gives
|lambda dt| ~ 0.9 at 2 kHz, inside RK4's stability region.
"""
from __future__ import annotations

import math

import numpy as np
from numba import (
    njit,  # error_model="numpy": a division by zero gives inf/nan, which step() reports
)

GRAVITY_MPS2 = 9.81
N_STATE = 17
Q, QD, SPOOL, SPOOL_RATE, PRESSURE = 0, 4, 8, 11, 14

PARAM_NAMES = (
    "l1", "l2", "qmin0", "qmin1", "qmin2", "qmax0", "qmax1", "qmax2",
    "cyl1_a", "cyl1_b", "cyl1_phi", "cyl2_a", "cyl2_b", "cyl2_phi",
    "m1", "d1", "i1", "m2", "d2", "i2", "m3", "d3", "i3",
    "lc", "mc", "jc", "bp",
    "ps", "beta", "pt", "plam",
    "qn0", "qn1", "qn2", "dpn", "wspool", "zspool", "cleak",
    "ap0", "ap1", "ap2", "ar0", "ar1", "ar2", "v00", "v01", "v02",
    "fc0", "fc1", "fc2", "fv0", "fv1", "fv2", "vs0", "vs1", "vs2",
    "ks0", "ks1", "ks2", "cs0", "cs1", "cs2",
    "lmin0", "lmin1", "stroke0", "stroke1", "stroke2",
    "bx0", "by0",
)
P = {name: i for i, name in enumerate(PARAM_NAMES)}
N_PARAMS = len(PARAM_NAMES)
# numba freezes module-level ints at compile time: name every index once.
(L1, L2, QMIN0, QMIN1, QMIN2, QMAX0, QMAX1, QMAX2, C1A, C1B, C1PHI, C2A, C2B, C2PHI,
 M1, D1, I1, M2, D2, I2, M3, D3, I3, LC, MC, JC, BP, PS, BETA, PT, PLAM,
 QN0, QN1, QN2, DPN, WSP, ZSP, CLEAK, AP0, AP1, AP2, AR0, AR1, AR2, V00, V01, V02,
 FC0, FC1, FC2, FV0, FV1, FV2, VS0, VS1, VS2, KS0, KS1, KS2, CS0, CS1, CS2,
 LMIN0, LMIN1, STROKE0, STROKE1, STROKE2, BX0, BY0) = range(N_PARAMS)

# The base's motion at one instant, one flat vector (the kernels take it as an array):
# heave acceleration, in-plane deck angle phi, its rate and acceleration, cos(out-of-plane angle), surge
# acceleration (W's in-plane horizontal).
N_BASE = 6
B_HEAVE_ACCEL, B_ANGLE, B_RATE, B_ACCEL, B_COS_TILT, B_SURGE_ACCEL = range(N_BASE)


@njit(cache=True, inline="always", error_model="numpy")
def apparent_gravity(base, p):
    """In-plane (gravity - a_B): surge, heave scaled by cos(roll), and joint 1 turning about the centre at r0."""
    phi, phid, phidd = base[B_ANGLE], base[B_RATE], base[B_ACCEL]
    g_eff = (GRAVITY_MPS2 + base[B_HEAVE_ACCEL]) * base[B_COS_TILT]
    cp, sp = math.cos(phi), math.sin(phi)
    rx = cp * p[BX0] - sp * p[BY0]
    ry = sp * p[BX0] + cp * p[BY0]
    ab0 = -phidd * ry - phid * phid * rx
    ab1 = phidd * rx - phid * phid * ry
    return (0.0 - base[B_SURGE_ACCEL]) - ab0, -g_eff - ab1  # exactly (+0.0, -(g + zdd)) without rotation or surge


@njit(cache=True, inline="always", error_model="numpy")
def _signed_root(dp, plam):
    """sign(dp) sqrt(|dp|), linear below plam so the flow law stays Lipschitz at zero drop."""
    if dp > plam:
        return math.sqrt(dp)
    if dp < -plam:
        return -math.sqrt(-dp)
    return dp / math.sqrt(plam)


@njit(cache=True, inline="always", error_model="numpy")
def pin_to_pin_m(a_m, b_m, included_angle_rad):
    """A revolute joint's cylinder length: its pins a_m and b_m from the joint, at this included angle."""
    return math.sqrt(a_m * a_m + b_m * b_m - 2.0 * a_m * b_m * math.cos(included_angle_rad))


@njit(cache=True, inline="always", error_model="numpy")
def _cylinder(x, p, i):
    """Cylinder i: moment arm (dl/dq), extension from the retracted end, velocity."""
    if i == 2:
        return 1.0, x[Q + 2] - p[QMIN2], x[QD + 2]
    a = p[C1A + 3 * i]
    b = p[C1B + 3 * i]
    ang = x[Q + i] + p[C1PHI + 3 * i]
    length = pin_to_pin_m(a, b, ang)
    arm = a * b * math.sin(ang) / length
    return arm, length - p[LMIN0 + i], arm * x[QD + i]


@njit(cache=True, error_model="numpy")
def cylinder_kinematics(x, p, out):
    """Per cylinder: moment arm (dl/dq), extension from the retracted end, velocity -> out[3][3]."""
    for i in range(3):
        out[i, 0], out[i, 1], out[i, 2] = _cylinder(x, p, i)


@njit(cache=True, inline="always", error_model="numpy")
def _actuator(x, u, lhv_open, p, i):
    """Cylinder i's joint torque, piston-pressure rate and spool acceleration."""
    arm, ext, vel = _cylinder(x, p, i)
    pres = x[PRESSURE + i]
    force = pres * p[AP0 + i] - p[PS] * p[AR0 + i]
    force -= p[FC0 + i] * math.tanh(vel / p[VS0 + i]) + p[FV0 + i] * vel
    if ext < 0.0:
        stop = -p[KS0 + i] * ext - p[CS0 + i] * vel
        force += stop if stop > 0.0 else 0.0
    elif ext > p[STROKE0 + i]:
        stop = -p[KS0 + i] * (ext - p[STROKE0 + i]) - p[CS0 + i] * vel
        force += stop if stop < 0.0 else 0.0

    # Valve and chamber: the valve meters the piston side; the rod side sees supply.
    spool = x[SPOOL + i]
    if spool >= 0.0:
        q_valve = p[QN0 + i] * spool * _signed_root(p[PS] - pres, p[PLAM]) / math.sqrt(p[DPN])
    else:
        q_valve = p[QN0 + i] * spool * _signed_root(pres - p[PT], p[PLAM]) / math.sqrt(p[DPN])
    q_leak = p[CLEAK] * ((p[PS] - pres) - (pres - p[PT]))
    q_in = q_valve + q_leak if lhv_open else 0.0
    volume = p[V00 + i] + p[AP0 + i] * (ext if ext > 0.0 else 0.0)
    dp = p[BETA] / volume * (q_in - p[AP0 + i] * vel)
    if pres <= 0.0 and dp < 0.0:
        dp = 0.0  # cavitation: the chamber cannot go below vapour pressure (~0)
    w = p[WSP]
    spool_accel = w * w * (u[i] - spool) - 2.0 * p[ZSP] * w * x[SPOOL_RATE + i]
    return arm * force, dp, spool_accel


@njit(cache=True, inline="always", error_model="numpy")
def _add_body(a, mass, inertia, c0x, c0y, c1x, c1y, c2x, c2y, c3x, c3y, o0, o1, o2, o3, e0, e1):
    """One body's share of M (upper triangle, row-major) and of the right-hand side, a = (M 10 | rhs 4).

    Columns c_j = d(body point)/dq_j, o_j its angular rate per qd_j, (e0, e1) = apparent gravity - bias."""
    return (
        a[0] + (mass * (c0x * c0x + c0y * c0y) + inertia * o0 * o0),
        a[1] + (mass * (c0x * c1x + c0y * c1y) + inertia * o0 * o1),
        a[2] + (mass * (c0x * c2x + c0y * c2y) + inertia * o0 * o2),
        a[3] + (mass * (c0x * c3x + c0y * c3y) + inertia * o0 * o3),
        a[4] + (mass * (c1x * c1x + c1y * c1y) + inertia * o1 * o1),
        a[5] + (mass * (c1x * c2x + c1y * c2y) + inertia * o1 * o2),
        a[6] + (mass * (c1x * c3x + c1y * c3y) + inertia * o1 * o3),
        a[7] + (mass * (c2x * c2x + c2y * c2y) + inertia * o2 * o2),
        a[8] + (mass * (c2x * c3x + c2y * c3y) + inertia * o2 * o3),
        a[9] + (mass * (c3x * c3x + c3y * c3y) + inertia * o3 * o3),
        a[10] + mass * (c0x * e0 + c0y * e1),
        a[11] + mass * (c1x * e0 + c1y * e1),
        a[12] + mass * (c2x * e0 + c2y * e1),
        a[13] + mass * (c3x * e0 + c3y * e1),
    )


@njit(cache=True, inline="always", error_model="numpy")
def _turning(a, inertia, o0, o1, o2, o3, phidd):
    """A link's angular inertia against the deck's angular acceleration, off the right-hand side."""
    return (a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10] - inertia * o0 * phidd,
            a[11] - inertia * o1 * phidd, a[12] - inertia * o2 * phidd, a[13] - inertia * o3 * phidd)


@njit(cache=True, inline="always", error_model="numpy")
def _solve_spd4(a):
    """LDL^T solve of M qdd = rhs, a = (M upper triangle 10 | rhs 4), M symmetric positive-definite.

    No square roots and three reciprocals: the solve is one serial chain, and divisions are its slow links."""
    m00, m01, m02, m03, m11, m12, m13, m22, m23, m33, b0, b1, b2, b3 = a
    i0 = 1.0 / m00
    l10, l20, l30 = m01 * i0, m02 * i0, m03 * i0
    i1 = 1.0 / (m11 - l10 * m01)
    e21 = m12 - l20 * m01  # l21 d1
    e31 = m13 - l30 * m01  # l31 d1
    l21, l31 = e21 * i1, e31 * i1
    i2 = 1.0 / (m22 - l20 * m02 - l21 * e21)
    e32 = m23 - l30 * m02 - l31 * e21  # l32 d2
    l32 = e32 * i2
    d3 = m33 - l30 * m03 - l31 * e31 - l32 * e32
    y1 = b1 - l10 * b0
    y2 = b2 - l20 * b0 - l21 * y1
    y3 = b3 - l30 * b0 - l31 * y1 - l32 * y2
    z3 = y3 / d3
    z2 = y2 * i2 - l32 * z3
    z1 = y1 * i1 - l21 * z2 - l31 * z3
    z0 = b0 * i0 - l10 * z1 - l20 * z2 - l30 * z3
    return z0, z1, z2, z3


@njit(cache=True, error_model="numpy")
def derivatives(x, u, lhv_open, base, p, dx, tool_accel):
    """dx = f(x) with the base moving by `base` (N_BASE); tool_accel[2]: the tool point's acceleration
    relative to joint 1, in-plane global axes (= the local one without rotation).

    Scalars throughout (no scratch arrays): the compiler keeps them in registers.
    """
    tau0, dp0, sa0 = _actuator(x, u, lhv_open, p, 0)
    tau1, dp1, sa1 = _actuator(x, u, lhv_open, p, 1)
    tau2, dp2, sa2 = _actuator(x, u, lhv_open, p, 2)

    q1, q2, q3, q4 = x[Q], x[Q + 1], x[Q + 2], x[Q + 3]
    phi, phid, phidd = base[B_ANGLE], base[B_RATE], base[B_ACCEL]
    # Absolute link angles and rates (deck angle added); q4 is absolute already.
    w1, w2, w3, w4 = x[QD] + phid, x[QD + 1], x[QD + 2], x[QD + 3]
    c1, s1 = math.cos(q1 + phi), math.sin(q1 + phi)
    th = q1 - q2 + phi
    wt = x[QD] - w2 + phid
    ct, st = math.cos(th), math.sin(th)
    c4, s4 = math.cos(q4), math.sin(q4)
    l1 = p[L1]
    lc = p[LC]
    grav0, grav1 = apparent_gravity(base, p)
    turning = phidd != 0.0  # the deck's angular acceleration: d(point)/dphi is the q1 column
    a = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, tau0, tau1, tau2, 0.0 - p[BP] * w4)

    # Link 1: its centre of mass at d1 along it.
    d = p[D1]
    c0x, c0y = -d * s1, d * c1
    bias0, bias1 = -d * w1 * w1 * c1, -d * w1 * w1 * s1
    if turning:
        bias0 += phidd * c0x
        bias1 += phidd * c0y
        a = _turning(a, p[I1], 1.0, 0.0, 0.0, 0.0, phidd)
    a = _add_body(a, p[M1], p[I1], c0x, c0y, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
                  grav0 - bias0, grav1 - bias1)

    # Links 2, 3 and the payload's pivot P: at s along link 2 (s moves with q3 for the telescope and P).
    pb0 = pb1 = 0.0
    pc00 = pc01 = pc10 = pc11 = pc20 = pc21 = 0.0
    for body in range(1, 4):
        if body == 1:
            mass, inertia, s, sd = p[M2], p[I2], p[D2], 0.0
        elif body == 2:
            mass, inertia, s, sd = p[M3], p[I3], p[D3] + q3, w3
        else:
            mass, inertia, s, sd = p[MC], p[JC], p[L2] + q3, w3
        c0x = -l1 * s1 - s * st
        c0y = l1 * c1 + s * ct
        c1x = s * st
        c1y = -s * ct
        c2x, c2y = (ct, st) if body >= 2 else (0.0, 0.0)
        bias0 = -l1 * w1 * w1 * c1 - 2.0 * sd * wt * st - s * wt * wt * ct
        bias1 = -l1 * w1 * w1 * s1 + 2.0 * sd * wt * ct - s * wt * wt * st
        if body == 3:
            c3x, c3y = lc * c4, lc * s4
            bias0 += -lc * w4 * w4 * s4
            bias1 += lc * w4 * w4 * c4
            o0, o1, o3 = 0.0, 0.0, 1.0
        else:
            c3x, c3y = 0.0, 0.0
            o0, o1, o3 = 1.0, -1.0, 0.0
        if turning:
            bias0 += phidd * c0x
            bias1 += phidd * c0y
            if body < 3:
                a = _turning(a, inertia, o0, o1, 0.0, o3, phidd)
        a = _add_body(a, mass, inertia, c0x, c0y, c1x, c1y, c2x, c2y, c3x, c3y, o0, o1, 0.0, o3,
                      grav0 - bias0, grav1 - bias1)
        if body == 3:
            pb0, pb1 = bias0 + lc * w4 * w4 * s4, bias1 - lc * w4 * w4 * c4
            pc00, pc01, pc10, pc11, pc20, pc21 = c0x, c0y, c1x, c1y, c2x, c2y
    qdd0, qdd1, qdd2, qdd3 = _solve_spd4(a)

    dx[PRESSURE], dx[PRESSURE + 1], dx[PRESSURE + 2] = dp0, dp1, dp2
    dx[SPOOL_RATE], dx[SPOOL_RATE + 1], dx[SPOOL_RATE + 2] = sa0, sa1, sa2
    for i in range(3):
        dx[SPOOL + i] = x[SPOOL_RATE + i]
    for j in range(4):
        dx[Q + j] = x[QD + j]
    dx[QD], dx[QD + 1], dx[QD + 2], dx[QD + 3] = qdd0, qdd1, qdd2, qdd3
    # Tool point P: the payload's columns without the q4 one, and its bias without the swing term.
    tool_accel[0] = pc00 * qdd0 + pc10 * qdd1 + pc20 * qdd2 + pb0
    tool_accel[1] = pc01 * qdd0 + pc11 * qdd1 + pc21 * qdd2 + pb1


# derivatives for the RK4 loop, inlined there (passing its seven arrays per stage costs ~10 % of the step);
# elsewhere a plain call, as numba-inlining its body everywhere multiplies the compile time.
_derivatives_inlined = njit(inline="always", error_model="numpy")(derivatives.py_func)


@njit(cache=True, error_model="numpy")
def advance_moving(x, u, lhv_open, base_start, base_end, p, dt, steps):
    """RK4 over `steps` steps of dt with the command held; the base motion (N_BASE) linear across the span.

    Returns whether x is still finite (one NaN or inf anywhere makes the sum non-finite)."""
    k = np.empty((4, N_STATE))  # the four stages' slopes
    tmp = np.empty(N_STATE)
    acc = np.empty(2)
    bases = np.empty((3, N_BASE))  # the base at the step's start, middle and end
    for n in range(steps):
        f0 = n / steps
        fm = (n + 0.5) / steps
        f1 = (n + 1.0) / steps
        for i in range(N_BASE):
            bases[0, i] = base_start[i] + (base_end[i] - base_start[i]) * f0
            bases[1, i] = base_start[i] + (base_end[i] - base_start[i]) * fm
            bases[2, i] = base_start[i] + (base_end[i] - base_start[i]) * f1
        tmp[:] = x
        for stage in range(4):  # one call site: the inlined derivatives compiled once, not four times
            _derivatives_inlined(tmp, u, lhv_open, bases[(stage + 1) // 2], p, k[stage], acc)
            if stage < 3:
                h = 0.5 * dt if stage < 2 else dt
                for i in range(N_STATE):
                    tmp[i] = x[i] + h * k[stage, i]
        for i in range(N_STATE):
            x[i] += dt / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
        for i in range(3):
            # Spool end stops and the cavitation floor are hard limits, not dynamics.
            if x[SPOOL + i] > 1.0:
                x[SPOOL + i] = 1.0
                if x[SPOOL_RATE + i] > 0.0:
                    x[SPOOL_RATE + i] = 0.0
            elif x[SPOOL + i] < -1.0:
                x[SPOOL + i] = -1.0
                if x[SPOOL_RATE + i] < 0.0:
                    x[SPOOL_RATE + i] = 0.0
            if x[PRESSURE + i] < 0.0:
                x[PRESSURE + i] = 0.0
    return math.isfinite(x.sum())


@njit(cache=True, inline="always", error_model="numpy")
def heave_only(heave_accel):
    """The base vector of a pure-heave deck."""
    b = np.zeros(N_BASE)
    b[B_HEAVE_ACCEL] = heave_accel
    b[B_COS_TILT] = 1.0
    return b


@njit(cache=True, error_model="numpy")
def advance(x, u, lhv_open, heave_accel_start, heave_accel_end, p, dt, steps):
    """advance_moving for a deck that only heaves (heave accel linear across the span)."""
    return advance_moving(x, u, lhv_open, heave_only(heave_accel_start), heave_only(heave_accel_end), p, dt, steps)


@njit(cache=True, error_model="numpy")
def accelerations_moving(x, u, lhv_open, base, p, tool_accel):
    """qdd (4) at state x with the base moving by `base`, and the tool point's acceleration into tool_accel."""
    dx = np.empty(N_STATE)
    derivatives(x, u, lhv_open, base, p, dx, tool_accel)
    return dx[QD:QD + 4].copy()


@njit(cache=True, error_model="numpy")
def accelerations(x, u, lhv_open, heave_accel, p, tool_accel):
    """accelerations_moving for a deck that only heaves."""
    return accelerations_moving(x, u, lhv_open, heave_only(heave_accel), p, tool_accel)


N_TRUTH = 26  # q 4 | qd 4 | tool_local 2 | tool_global 2 | payload_global 2 | spool 3 | p_piston 3 | cylinder ext 3 | heave | deck angle | surge


@njit(cache=True, error_model="numpy")
def truth_vector(x, p, heave_m, deck_angle, surge_m, out):
    """The ground truth of state x as one flat vector (see N_TRUTH for the layout).

    global = R(phi) (local + r0) - r0 + [surge, heave]: W's origin is joint 1 at the neutral pose."""
    q1, q2, q3, q4 = x[Q], x[Q + 1], x[Q + 2], x[Q + 3]
    reach = p[L2] + q3
    th = q1 - q2
    tx = p[L1] * math.cos(q1) + reach * math.cos(th)
    ty = p[L1] * math.sin(q1) + reach * math.sin(th)
    for i in range(8):
        out[i] = x[i]
    out[8], out[9] = tx, ty
    cp, sp = math.cos(deck_angle), math.sin(deck_angle)
    ox = (cp * p[BX0] - sp * p[BY0]) - p[BX0]  # joint 1's displacement by the deck's turn (0 at phi = 0)
    oy = (sp * p[BX0] + cp * p[BY0]) - p[BY0]
    out[10] = ((cp * tx - sp * ty) + ox) + surge_m
    out[11] = (sp * tx + cp * ty) + oy + heave_m
    out[12] = out[10] + p[LC] * math.sin(q4)  # q4 absolute: the payload hangs from P in W
    out[13] = out[11] - p[LC] * math.cos(q4)
    for i in range(3):
        out[14 + i] = x[SPOOL + i]
        out[17 + i] = x[PRESSURE + i]
    cyl = np.empty((3, 3))
    cylinder_kinematics(x, p, cyl)
    for i in range(3):
        out[20 + i] = cyl[i, 1]
    out[23] = heave_m
    out[24] = deck_angle
    out[25] = surge_m


@njit(cache=True, error_model="numpy")
def imu_specific_force(x, u, lhv_open, base, p, imu_distance_m, out):
    """Pendulum IMU specific force [tangential, along the rod] at state x (no noise), into out[2].

    f = a_imu - g = (a_P - a_B) + r (qdd4 t + qd4^2 n) - G, G the apparent gravity, in the pendulum's
    axes t = [c4, s4], n = [-s4, c4] (q4 absolute): the IMU feels the absolute motion, deck turn included.
    """
    dx = np.empty(N_STATE)
    acc = np.empty(2)
    derivatives(x, u, lhv_open, base, p, dx, acc)
    q4, w4 = x[Q + 3], x[QD + 3]
    c4, s4 = math.cos(q4), math.sin(q4)
    grav0, grav1 = apparent_gravity(base, p)
    out[0] = acc[0] * c4 + acc[1] * s4 + imu_distance_m * dx[QD + 3] - grav1 * s4 - grav0 * c4
    out[1] = -acc[0] * s4 + acc[1] * c4 + imu_distance_m * w4 * w4 - grav1 * c4 + grav0 * s4
