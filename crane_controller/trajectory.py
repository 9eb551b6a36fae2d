"""Tool-point references in the global frame: hold a point, or a minimum-jerk straight line."""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


class ToolReference(NamedTuple):
    position_m: tuple[float, float]
    velocity_mps: tuple[float, float]
    accel_mps2: tuple[float, float]


class MinimumJerkMove(NamedTuple):
    """From start to end over duration_s beginning at start_s; holds start before, end after."""

    start_m: tuple[float, float]
    end_m: tuple[float, float]
    start_s: float
    duration_s: float

    def at(self, t_s: float) -> ToolReference:
        if self.duration_s <= 0.0 or t_s <= self.start_s:
            tau = 0.0
        elif t_s >= self.start_s + self.duration_s:
            tau = 1.0
        else:
            tau = (t_s - self.start_s) / self.duration_s
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        if 0.0 < tau < 1.0:
            sd = 30.0 * tau * tau * (1.0 - tau) ** 2 / self.duration_s
            sdd = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / self.duration_s**2
        else:
            sd = sdd = 0.0
        dx = self.end_m[0] - self.start_m[0]
        dy = self.end_m[1] - self.start_m[1]
        return ToolReference(
            (self.start_m[0] + s * dx, self.start_m[1] + s * dy),
            (sd * dx, sd * dy),
            (sdd * dx, sdd * dy),
        )

    def lean(self, t_s: float) -> tuple[float, float]:
        """The payload angle this reference plans for (none: the swing damping sees all of q4)."""
        return 0.0, 0.0


def hold(point_m: tuple[float, float], t_s: float = 0.0) -> MinimumJerkMove:
    return MinimumJerkMove(point_m, point_m, t_s, 0.0)


class TrackingLoop(NamedTuple):
    """The controller's nominal tool-point tracking loop, per axis (controller.step_on, Figs. 4-5).

    The valves' spools lag their command as omega^2 / (s^2 + 2 zeta omega s + omega^2), and a
    command computed from the samples at t holds for one control period (on average half of it
    late). The controller adds path_lead * (planned acceleration) to the velocity reference, and
    the joint PID (same gains on every joint) holds the plant to the integral of that command.
    """

    spool_natural_freq_hz: float
    spool_damping: float
    hold_delay_s: float  # half the control period
    path_lead_s: float
    pid_kp_per_s: float
    pid_ki_per_s2: float

    def actuator_inverse(self) -> tuple[float, float]:
        """(g1 s, g2 s^2): 1/G(s) - 1 to second order, G the spool lag and the hold delay."""
        w = 2.0 * math.pi * self.spool_natural_freq_hz
        z, d = self.spool_damping, self.hold_delay_s
        # (1 + 2 z s / w + s^2 / w^2) e^(s d), expanded.
        return 2.0 * z / w + d, 1.0 / w**2 + 2.0 * z * d / w + d * d / 2.0


def velocity_reference_correction(loop: TrackingLoop, dt_s: float, velocity: np.ndarray, accel: np.ndarray,
                                  jerk: np.ndarray) -> np.ndarray:
    """What to add to a planned velocity v_p (samples at dt_s from rest) so that the tool follows the plan.

    With the position reference the plan itself and the planned acceleration as the reference's
    acceleration, the loop of `loop` moves the tool exactly along the plan when the velocity
    reference is v_r = v_p - lead a_p + F(s) v_p, F = s (1/G - 1) / (s + P), P = kp + ki / s:
    the PID's share of the command is then what the spools' lag needs, and the lead cancels.
    F = (g1 s^3 + g2 s^4) / (s^2 + kp s + ki) = q2 s^2 + q1 s + q0 + (proper rest).
    """
    from scipy import signal

    g1, g2 = loop.actuator_inverse()
    den = np.array([1.0, loop.pid_kp_per_s, loop.pid_ki_per_s2])
    quotient, rest = np.polydiv(np.array([g2, g1, 0.0, 0.0, 0.0]), den)
    q2, q1, q0 = quotient
    t = np.arange(len(velocity)) * dt_s
    _, tail, _ = signal.lsim(signal.lti(rest, den), velocity, t, interp=True)
    return -loop.path_lead_s * accel + q2 * jerk + q1 * accel + q0 * velocity + tail


class SwingFreeMove(NamedTuple):
    """A straight move whose x1 is planned for the payload, so it arrives without swinging.

    For the compound pendulum, y = x_P1 + l q4 with l = J_P / (m Lc) (the centre of oscillation)
    is a flat output: y'' = -g q4 (for the light damping here), so the tool x_P1 = y + (l / g) y''.
    y follows a smoothed bang-bang acceleration (septic-smoothstep ramps over `ramp` of the move),
    whose peak is 4.3-4.6 D/T^2 instead of minimum jerk's 5.77 D/T^2: the payload leans less and
    does not overshoot its lean. x2 follows x1 along the line. `lean(t)` is the planned q4 and its
    rate, which the swing damping tracks instead of fighting.

    The lean is set by the tool's quick moves relative to the payload (l/g y'', a few mm at each
    ramp), whose band (3-10 Hz) the tracking loop does not follow as planned (its lead and PID lift
    it up to 2x there). With `loop` given, the velocity reference is corrected by the loop's
    nominal inverse (velocity_reference_correction) so that the tool, and so the payload, moves as
    planned; the correction's tail after the move is kept in `correction`.
    """

    base: MinimumJerkMove
    oscillation_length_m: float  # l = J_P / (m Lc)
    gravity_mps2: float
    # y and its first five derivatives over tau = 0..1, per unit of distance and of T = 1
    table: tuple[tuple[float, ...], ...]
    # x1 velocity-reference correction (m/s) every correction_dt_s from the move's start, through its tail
    correction: tuple[float, ...] = ()
    correction_dt_s: float = 0.0

    @property
    def start_m(self) -> tuple[float, float]:
        return self.base.start_m

    @property
    def end_m(self) -> tuple[float, float]:
        return self.base.end_m

    def _y(self, t_s: float) -> tuple[float, float, float, float, float, float]:
        """Centre-of-oscillation x1 and its derivatives (m, m/s, ..., m/s^5) at t."""
        b = self.base
        d = b.end_m[0] - b.start_m[0]
        if b.duration_s <= 0.0 or t_s <= b.start_s:
            return b.start_m[0], 0.0, 0.0, 0.0, 0.0, 0.0
        if t_s >= b.start_s + b.duration_s:
            return b.end_m[0], 0.0, 0.0, 0.0, 0.0, 0.0
        n = len(self.table[0]) - 1
        pos = (t_s - b.start_s) / b.duration_s * n
        i = min(int(pos), n - 1)
        f = pos - i
        T = b.duration_s
        vals = [col[i] + f * (col[i + 1] - col[i]) for col in self.table]
        return (b.start_m[0] + d * vals[0], d * vals[1] / T, d * vals[2] / T**2, d * vals[3] / T**3,
                d * vals[4] / T**4, d * vals[5] / T**5)

    def planned(self, t_s: float) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float],
                                           tuple[float, float]]:
        """The tool's planned position, velocity, acceleration and jerk (global frame) at t."""
        y, yd, ydd, yddd, ydddd, y5 = self._y(t_s)
        k = self.oscillation_length_m / self.gravity_mps2
        b = self.base
        x1 = (y + k * ydd, yd + k * yddd, ydd + k * ydddd, yddd + k * y5)
        # x2 follows x1 along the line (a line with no x1 travel is not planned for the payload).
        slope = (b.end_m[1] - b.start_m[1]) / (b.end_m[0] - b.start_m[0])
        x2 = (b.start_m[1] + slope * (x1[0] - b.start_m[0]), slope * x1[1], slope * x1[2], slope * x1[3])
        return (x1[0], x2[0]), (x1[1], x2[1]), (x1[2], x2[2]), (x1[3], x2[3])

    def _correction(self, t_s: float) -> float:
        c, dt = self.correction, self.correction_dt_s
        if not c or t_s <= self.base.start_s:
            return 0.0
        pos = (t_s - self.base.start_s) / dt
        i = int(pos)
        if i >= len(c) - 1:
            return 0.0  # the tail has died out (checked where it is computed)
        return c[i] + (pos - i) * (c[i + 1] - c[i])

    def at(self, t_s: float) -> ToolReference:
        position, velocity, accel, _ = self.planned(t_s)
        dv1 = self._correction(t_s)
        b = self.base
        dv2 = dv1 * (b.end_m[1] - b.start_m[1]) / (b.end_m[0] - b.start_m[0])
        return ToolReference(position, (velocity[0] + dv1, velocity[1] + dv2), accel)

    def lean(self, t_s: float) -> tuple[float, float]:
        _, _, ydd, yddd, _, _ = self._y(t_s)
        return -ydd / self.gravity_mps2, -yddd / self.gravity_mps2


def _septic_derivatives(u: float) -> tuple[float, float, float, float]:
    """d/du .. d^4/du^4 of the septic smoothstep 35u^4 - 84u^5 + 70u^6 - 20u^7 (0 outside [0, 1])."""
    if u <= 0.0 or u >= 1.0:
        return 0.0, 0.0, 0.0, 0.0
    return (140.0 * u**3 * (1.0 - u) ** 3, 420.0 * u * u * (1.0 - u) ** 2 * (1.0 - 2.0 * u),
            840.0 * u * (1.0 - 6.0 * u + 10.0 * u * u - 5.0 * u**3), 840.0 * (1.0 - 12.0 * u + 30.0 * u * u - 20.0 * u**3))


CORRECTION_DT_S = 0.001


def correction_tail_s(loop: TrackingLoop) -> float:
    """How long after the move the correction is kept: until the PID's slowest mode has decayed by e^-16."""
    slowest = min(abs(r.real) for r in np.roots([1.0, loop.pid_kp_per_s, loop.pid_ki_per_s2]))
    return 16.0 / slowest


def swing_free(move: MinimumJerkMove, oscillation_length_m: float, ramp: float, gravity_mps2: float = 9.81,
               samples: int = 4001, loop: TrackingLoop | None = None) -> SwingFreeMove:
    """Plan `move` as a SwingFreeMove; `ramp` is each acceleration ramp's share of the move (0 < ramp <= 0.25).

    With `loop`, the velocity reference is corrected for that tracking loop (velocity_reference_correction)."""
    from platform_motion import smoothstep7  # the same C3 ramp the platform profiles use

    if not 0.0 < ramp <= 0.25:
        raise ValueError(f"swing-free ramp must be in (0, 0.25] of the move, got {ramp}")
    if move.end_m[0] == move.start_m[0]:
        raise ValueError("a swing-free move needs x1 travel (a vertical line does not swing the payload)")
    tau = np.linspace(0.0, 1.0, samples)
    acc = np.zeros(samples)
    jerk = np.zeros(samples)
    snap = np.zeros(samples)
    crackle = np.zeros(samples)
    # +1 ramp up at 0, -2 across the middle, +1 back to zero at the end (velocity ends at 0).
    for weight, start in ((1.0, 0.0), (-2.0, 0.5 - ramp / 2.0), (1.0, 1.0 - ramp)):
        for j, u in enumerate((tau - start) / ramp):
            s, s1, s2 = smoothstep7(min(max(u, 0.0), 1.0))
            acc[j] += weight * s
            jerk[j] += weight * s1 / ramp
            snap[j] += weight * s2 / ramp**2
            crackle[j] += weight * _septic_derivatives(u)[2] / ramp**3
    dt = tau[1] - tau[0]
    vel = np.concatenate(([0.0], np.cumsum((acc[1:] + acc[:-1]) * dt / 2.0)))
    pos = np.concatenate(([0.0], np.cumsum((vel[1:] + vel[:-1]) * dt / 2.0)))
    scale = 1.0 / pos[-1]  # unit distance in unit time
    cols = tuple(tuple(float(v) for v in col * scale) for col in (pos, vel, acc, jerk, snap, crackle))
    plan = SwingFreeMove(move, oscillation_length_m, gravity_mps2, cols)
    if loop is None:
        return plan
    t = move.start_s + np.arange(0.0, move.duration_s + correction_tail_s(loop), CORRECTION_DT_S)
    x1 = np.array([[d[0] for d in plan.planned(float(ti))[1:]] for ti in t])  # velocity, accel, jerk
    dv = velocity_reference_correction(loop, CORRECTION_DT_S, x1[:, 0], x1[:, 1], x1[:, 2])
    return plan._replace(correction=tuple(float(v) for v in dv), correction_dt_s=CORRECTION_DT_S)
