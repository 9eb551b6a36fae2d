"""The crane controller's step: tracking (Fig. 5) + swing damping (32) + actuator layer (Fig. 4).

    step(design, state, inputs) -> (state, ControllerOutput)

Pure: no I/O, no clock; time arrives in the inputs. The hot path is plain floats, and step_on (all of
step but the move's reference) compiles under numba as it is (hil.sim.compiled_controller).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

from . import actuator, kinematics, redundancy, swing
from .cylinders import cylinder_arms, cylinder_extensions
from .estimator import (
    ESTIMATE_UNSTARTED,
    EstimatorGains,
    PendulumEstimate,
    estimate_step,
)
from .model import NominalModel
from .trajectory import (
    MinimumJerkMove,
    SwingFreeMove,
    ToolReference,
    TrackingLoop,
    hold,
    swing_free,
)


@dataclass(frozen=True)
class ControllerParams:
    model: NominalModel
    rate_hz: float = 200.0
    kp_per_s: float = 8.0  # tool-point position gain of Fig. 5
    kd: float = 0.0  # tool-point velocity-error gain of Fig. 5 (dimensionless)
    velocity_lower: tuple[float, float, float] = (-0.5, -1.0, -0.35)  # v^L: rad/s, rad/s, m/s
    velocity_upper: tuple[float, float, float] = (0.5, 1.0, 0.35)  # v^U
    null_space_gain: float = 0.5  # k in qd0 = -k W^-1 dh/dq (1/s per unit h-gradient)
    pid: actuator.JointPidGains = actuator.JointPidGains(8.0, 10.0, 0.0, 0.05)
    swing_damping: swing.SwingDampingMode = "lqr4"
    paper_lqr_q: tuple[float, float] = (10.0, 1.0)  # Q on [q4, qd4]
    paper_lqr_r: float = 1.0
    lqr4_q: tuple[float, float, float, float] = (4.0, 1.0, 10.0, 1.0)  # Q on [d, dd, q4, qd4]
    lqr4_r: float = 1.0
    estimator: EstimatorGains = EstimatorGains(0.5, 0.06)
    accel_filter_s: float = 0.02  # low-pass on the command's derivative (~ the actuators' lag)
    max_spool: float = 1.0  # |u| beyond which the whole joint-velocity vector is scaled down
    path_lead_s: float = 0.03  # xd_ref += lead * (planned path + swing-damping acceleration): the actuators' lag
    swing_free_ramp: float = 0.03  # moves planned for the payload (SwingFreeMove) with this ramp share; 0: off
    swing_free_lag_compensation: bool = True  # their velocity reference inverts the nominal tracking loop
    friction_compensation: bool = True  # valve feed-forward adds the oil the nominal friction pressure change needs


@dataclass(frozen=True)
class ControllerDesign:
    """Everything derived once from the parameters (W^-1, LQR gains)."""

    params: ControllerParams
    w_inv: tuple[float, float, float]
    paper_gain: tuple[float, ...]
    lqr4_gain: tuple[float, ...]
    dt_s: float = field(init=False)

    def __post_init__(self):
        object.__setattr__(self, "dt_s", 1.0 / self.params.rate_hz)

    @property
    def swing_gain(self) -> tuple[float, ...]:
        return self.paper_gain if self.params.swing_damping == "paper" else self.lqr4_gain


def design(params: ControllerParams, lqr_gain=swing.lqr_gain) -> ControllerDesign:
    """lqr_gain(a, b, q_diag, r): the Riccati solution's K (a caller may give one that remembers it)."""
    a2, b2 = swing.pendulum_state_space(params.model.payload)
    a4, b4 = swing.offset_pendulum_state_space(params.model.payload)
    return ControllerDesign(
        params=params,
        w_inv=redundancy.inverse_weights(params.velocity_lower, params.velocity_upper),
        paper_gain=lqr_gain(a2, b2, params.paper_lqr_q, params.paper_lqr_r),
        lqr4_gain=lqr_gain(a4, b4, params.lqr4_q, params.lqr4_r),
    )


class ControllerInputs(NamedTuple):
    t_s: float
    measurement_seq: int
    joint_angles_rad: tuple[float, float]  # q1, q2 from the encoders
    telescope_m: float  # q3 from the potentiometer
    gyro_radps: float  # pendulum IMU
    specific_force_mps2: tuple[float, float]  # pendulum IMU: tangential, along the rod
    piston_pressure_Pa: tuple[float, float, float]
    heave_m: float  # platform heave (from leg-length feedback)
    heave_rate_mps: float
    heave_accel_mps2: float
    # The rest of the deck's in-plane motion (docs/conventions.md, "Frames"): surge along W's horizontal and the
    # deck angle phi (= -pitch) about the rotation centre, measured like heave; rates and accelerations as given.
    surge_m: float = 0.0
    surge_rate_mps: float = 0.0
    surge_accel_mps2: float = 0.0
    deck_angle_rad: float = 0.0
    deck_rate_radps: float = 0.0
    deck_accel_radps2: float = 0.0


class ControllerState(NamedTuple):
    move: MinimumJerkMove | SwingFreeMove  # the active tool-point reference, global frame
    pid: actuator.JointPidState
    swing: swing.SwingState
    pendulum: PendulumEstimate
    tool_accel_estimate: tuple[float, float]  # planned tool acceleration in W (vertical less heave), lagged
    last_q: tuple[float, float, float]  # measured joints of the previous step
    started: bool
    friction_N: tuple[float, float, float] = (0.0, 0.0, 0.0)  # nominal friction at the last commanded velocities


class ControllerOutput(NamedTuple):
    u: tuple[float, float, float]
    measurement_seq: int
    x_ref: tuple[float, float]  # local frame, including the compensation offset
    xd_ref: tuple[float, float]
    qd_ref: tuple[float, float, float]
    lqr_accel: float
    lqr_velocity: float
    lqr_offset: float
    q4_estimate: float
    q4_rate_estimate: float
    tool_measured: tuple[float, float]  # local frame
    valve_scale: float


def initial_state(target_global_m: tuple[float, float]) -> ControllerState:
    return ControllerState(
        move=hold(target_global_m),
        pid=actuator.pid_reset((0.0, 0.0, 0.0)),
        swing=swing.SWING_REST,
        pendulum=ESTIMATE_UNSTARTED,
        tool_accel_estimate=(0.0, 0.0),
        last_q=(0.0, 0.0, 0.0),
        started=False,
        friction_N=(0.0, 0.0, 0.0),
    )


def reset_integrators(state: ControllerState) -> ControllerState:
    """What an operator re-arm does: PID and the integral of i_ss start again from the plant."""
    return state._replace(started=False, swing=swing.SWING_REST, tool_accel_estimate=(0.0, 0.0))


def tracking_loop(p: ControllerParams) -> TrackingLoop:
    """This controller's tool-point tracking loop as the planner models it (nominal valves, its own gains)."""
    hyd = p.model.hydraulics
    return TrackingLoop(hyd.spool_natural_freq_hz, hyd.spool_damping, 0.5 / p.rate_hz, p.path_lead_s,
                        p.pid.kp_per_s, p.pid.ki_per_s2)


def plan_move(p: ControllerParams, move: MinimumJerkMove) -> MinimumJerkMove | SwingFreeMove:
    """A move as this controller will follow it: planned for the payload when swing damping is on."""
    if (p.swing_damping == "off" or p.swing_free_ramp <= 0.0 or move.duration_s <= 0.0
            or move.start_m[0] == move.end_m[0]):
        return move
    payload = p.model.payload
    length = payload.inertia_pivot_kgm2 / (payload.mass_kg * payload.com_distance_m)
    return swing_free(move, length, p.swing_free_ramp, loop=tracking_loop(p) if p.swing_free_lag_compensation else None)


def set_move(state: ControllerState, move: MinimumJerkMove | SwingFreeMove) -> ControllerState:
    return state._replace(move=move)


class NonFiniteCommandError(FloatingPointError):
    """The controller produced a non-finite valve command; args = (u0, u1, u2, t_s)."""

    def __str__(self) -> str:
        u0, u1, u2, t_s = self.args
        return f"controller produced a non-finite valve command {(u0, u1, u2)} at t={t_s:.4f} s"


def step(design: ControllerDesign, state: ControllerState, inp: ControllerInputs) -> tuple[ControllerState, ControllerOutput]:
    move = state.move
    return step_on(design, state, inp, move.at(inp.t_s), move.lean(inp.t_s))


def step_on(design: ControllerDesign, state: ControllerState, inp: ControllerInputs, ref: ToolReference,
            lean: tuple[float, float]) -> tuple[ControllerState, ControllerOutput]:
    """step with the move's reference and planned lean at inp.t_s given (numba-compilable: no method calls)."""
    p = design.params
    model = p.model
    geom = model.geometry
    dt = design.dt_s
    q = (inp.joint_angles_rad[0], inp.joint_angles_rad[1], inp.telescope_m)
    pid_state = state.pid if state.started else actuator.pid_reset(q)

    # Pendulum estimate, driven by the tool acceleration the controller itself plans.
    pend = estimate_step(
        model.payload, model.imu_distance_m, p.estimator, state.pendulum, inp.gyro_radps,
        inp.specific_force_mps2[0], inp.specific_force_mps2[1], state.tool_accel_estimate,
        inp.heave_accel_mps2, dt,
    )

    # Swing damping: i_ss integrated into the x1 reference (32).
    # It damps the swing about the lean the reference plans for, not the lean itself.
    # Not before the estimate is aligned: a phantom lean from unlearnt biases is no swing to damp.
    lean_angle, lean_rate = lean
    swing_angle, swing_rate = (pend.q4_rad - lean_angle, pend.rate_radps - lean_rate) if pend.aligned else (0.0, 0.0)
    sw = swing.swing_step(p.swing_damping, design.swing_gain, state.swing, swing_angle, swing_rate, dt)

    # Reference: the path (and the damping's offset) held in W, mapped into the deck frame L through the
    # moving base, x_W = R(phi) (x_L + r0) - r0 + p with p = [surge, heave] (docs/conventions.md):
    # x_L = R^T (x_W - p) + (R^T r0 - r0), written so that a level deck reduces to x_W - p exactly.
    cp, sp = math.cos(inp.deck_angle_rad), math.sin(inp.deck_angle_rad)
    r0x, r0y = geom.base_offset_m
    wx = ref.position_m[0] + sw.offset_m - inp.surge_m
    wz = ref.position_m[1] - inp.heave_m
    x_ref = ((cp * wx + sp * wz) + ((cp * r0x + sp * r0y) - r0x), (cp * wz - sp * wx) + ((cp * r0y - sp * r0x) - r0y))
    # The lead covers the spools' lag on what is planned (fast ramps of a move, the damping's
    # acceleration); the base's motion is tracked without it, which measured better for heave (docs/results.md).
    lead = p.path_lead_s
    vx = ref.velocity_mps[0] + sw.velocity_mps + lead * (ref.accel_mps2[0] + sw.accel_mps2) - inp.surge_rate_mps
    vz = ref.velocity_mps[1] - inp.heave_rate_mps + lead * ref.accel_mps2[1]
    # v_L = R^T (v_W - p_dot) - phi_dot J (x_L + r0), J the quarter turn: the deck's rotation moves L's points.
    phid = inp.deck_rate_radps
    xd_ref = ((cp * vx + sp * vz) + phid * (x_ref[1] + r0y), (cp * vz - sp * vx) - phid * (x_ref[0] + r0x))

    jac = kinematics.jacobian(geom, q[0], q[1], q[2])
    x = kinematics.tool_point(geom, q[0], q[1], q[2])
    xd_cmd1 = xd_ref[0] + p.kp_per_s * (x_ref[0] - x[0])
    xd_cmd2 = xd_ref[1] + p.kp_per_s * (x_ref[1] - x[1])
    if p.kd and state.started:
        lq = state.last_q
        xd_meas = kinematics.tool_velocity(jac, (q[0] - lq[0]) / dt, (q[1] - lq[1]) / dt, (q[2] - lq[2]) / dt)
        xd_cmd1 += p.kd * (xd_ref[0] - xd_meas[0])
        xd_cmd2 += p.kd * (xd_ref[1] - xd_meas[1])

    qd0 = redundancy.null_space_velocity(geom, design.w_inv, q, p.null_space_gain)
    qd_ref = redundancy.weighted_solve(jac, design.w_inv, xd_cmd1, xd_cmd2, qd0)

    correction, integral = actuator.pid_correction(p.pid, pid_state, q, dt)
    arms = cylinder_arms(geom, q[0], q[1])
    hyd = model.hydraulics
    ff = actuator.valve_feedforward
    pressure = inp.piston_pressure_Pa
    v0 = arms[0] * (qd_ref[0] + correction[0])
    v1 = arms[1] * (qd_ref[1] + correction[1])
    v2 = arms[2] * (qd_ref[2] + correction[2])
    if p.friction_compensation:
        # Oil for the chamber pressure the nominal friction adds as the commanded velocities change.
        ext = cylinder_extensions(geom, q)
        f = actuator.friction_force
        friction = (f(hyd, 0, v0), f(hyd, 1, v1), f(hyd, 2, v2))
        if state.started:
            fc, last = actuator.friction_compression_velocity, state.friction_N
            v0 += fc(hyd, 0, ext[0], friction[0] - last[0], dt)
            v1 += fc(hyd, 1, ext[1], friction[1] - last[1], dt)
            v2 += fc(hyd, 2, ext[2], friction[2] - last[2], dt)
    else:
        friction = (0.0, 0.0, 0.0)
    u0 = ff(hyd, 0, v0, pressure[0])
    u1 = ff(hyd, 1, v1, pressure[1])
    u2 = ff(hyd, 2, v2, pressure[2])
    worst = max(abs(u0), abs(u1), abs(u2))
    # Scale the whole joint-velocity vector (u is linear in it) so the tool keeps its direction.
    scale = p.max_spool / worst if worst > p.max_spool else 1.0
    if scale < 1.0:
        u0, u1, u2 = u0 * scale, u1 * scale, u2 * scale
    if not math.isfinite(u0 + u1 + u2):
        raise NonFiniteCommandError(u0, u1, u2, inp.t_s)

    qr = pid_state.q_ref
    q_ref = (qr[0] + scale * qd_ref[0] * dt, qr[1] + scale * qd_ref[1] * dt, qr[2] + scale * qd_ref[2] * dt)
    errors = (qr[0] - q[0], qr[1] - q[1], qr[2] - q[2])
    new_pid = actuator.JointPidState(q_ref, integral, errors)

    # The tool's acceleration as planned in W (path, swing damping: held in W, it feels no more of the deck),
    # vertical less heave as the observer splits it (its gravity is g + heave accel), lagged like the
    # actuators: differencing the command instead would feed its noise into the estimate.
    planned = (scale * (ref.accel_mps2[0] + sw.accel_mps2), scale * ref.accel_mps2[1] - inp.heave_accel_mps2)
    alpha = dt / (p.accel_filter_s + dt)
    prev = state.tool_accel_estimate
    acc = (prev[0] + alpha * (planned[0] - prev[0]), prev[1] + alpha * (planned[1] - prev[1])) if state.started \
        else planned

    new_state = ControllerState(state.move, new_pid, sw, pend, acc, q, True, friction)
    # Positional (keywords cost ~1 us on this path), in ControllerOutput's field order.
    out = ControllerOutput((u0, u1, u2), inp.measurement_seq, x_ref, xd_ref, qd_ref, sw.accel_mps2, sw.velocity_mps,
                           sw.offset_m, pend.q4_rad, pend.rate_radps, x, scale)
    return new_state, out
