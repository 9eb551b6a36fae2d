"""`hil sim` as one numba-compiled closed loop: hil.sim.loop.run's session, bit for bit, from the same code.

What does not depend on the plant is computed first, per chunk of periods, in Python with the functions
hil.sim.loop.run calls (the platform's states, the move's reference and planned lean with the setpoints on
their ticks, the noise of every source drawn from its seeded stream in the order sense() draws it, the
deck pose (surge, heave, pitch) the controller reads from the noisy leg lengths); then one compiled call
runs the chunk's periods: the sensors (hil.plant.sensors.readings), the controller (crane_controller.controller.step_on, compiled
by hil.sim.compiled_controller), the ground truth and the plant (the RK4 kernel of hil.plant.dynamics), and
writes every period's record. Metrics only, the records are the series; with a sink (the recording),
each record becomes hil.sim.loop.run's Period again (tests/test_sim_compiled.py, and the lockstep tests
compare whole recordings). What it cannot play returns None from `run` (`unsupported` says why) and the
caller runs hil.sim.loop.run.
"""
from __future__ import annotations

import dataclasses
import gc
import hashlib
import math
import time
from pathlib import Path

import numpy as np
from numba import njit

import crane_controller as cc
import platform_motion as pm
from crane_controller import controller, prediction
from crane_controller.controller import ControllerOutput
from crane_controller.target_follow import TRACK_START, follow
from crane_controller.trajectory import ToolReference
from hil.plant import dynamics as dyn
from hil.plant import model as plant_model
from hil.plant.mru import NAN_READING, deck_from_reading
from hil.plant.sensors import Measurement, readings
from hil.review.series import SessionSeries
from hil.scenario.build import SessionSetup, controller_design
from hil.scenario.events import apply_setpoint, process_only_events, setpoint_ticks
from hil.sim import compiled_controller
from hil.sim.loop import (
    Period,
    SimResult,
    Sink,
    Timings,
    deck_truth,
    make_noise,
    measured_deck,
    transport_delay_steps,
)
from hil.sim.target import target_sample, target_sensing

CHUNK_PERIODS = 2000  # periods per compiled call: bounds the precomputed arrays, lets progress see the session

# Per-period noise columns, in the order sense() hands them to readings().
N_DRAWS = 7
D_TELESCOPE, D_PRESSURE0, D_PRESSURE1, D_PRESSURE2, D_GYRO, D_ACCEL0, D_ACCEL1 = range(N_DRAWS)

# A period's record: t | measurement (what readings() gives) | command | truth (dynamics.truth_vector).
R_T = 0
R_COUNTS, R_JOINTS, R_TELESCOPE, R_GYRO, R_FORCE, R_PRESSURE = 1, 3, 5, 6, 7, 9
R_U, R_X_REF, R_XD_REF, R_QD_REF, R_LQR, R_Q4E, R_TOOL, R_SCALE = 12, 15, 17, 19, 22, 25, 27, 29
R_TRUTH = 30  # lqr: accel, velocity, offset; q4e: angle, rate
RECORD_WIDTH = R_TRUTH + dyn.N_TRUTH


def unsupported(setup: SessionSetup) -> list[str]:
    """Why this session needs the Python loop (empty: the compiled loop plays it)."""
    sc = setup.scenario
    why = [f"{e} needs the services" for e in process_only_events(setup.loaded)]
    if any(ev.kind == "sensor_fault" for ev in sc.events):
        why.append("sensor faults")
    if transport_delay_steps(setup):
        why.append("a transport delay")
    return why


class OpenLoop:
    """What a session's periods get that does not depend on the plant, chunk by chunk (arrays over k)."""

    def __init__(self, setup: SessionSetup):
        self.setup = setup
        self.noise = make_noise(setup)  # its streams continue from chunk to chunk
        self.setpoints = setpoint_ticks(setup.loaded, setup.control_dt_s)
        self.ctrl = cc.set_move(cc.initial_state(setup.move.start_m), setup.move)  # carries the move only
        self.track = TRACK_START  # ship to ship: the target's track carries over from chunk to chunk
        self.sensing = target_sensing(setup)  # ... and its relative-position sensor (None: the stated motion)
        self.predicted = prediction.initial_state(setup.predictor) if setup.predictor is not None else None

    def chunk(self, k0: int, k1: int) -> None:
        """Periods k0 .. k1 - 1 (the platform also at k1: the plant's step ends there)."""
        setup, dt_c, n = self.setup, self.setup.control_dt_s, k1 - k0
        # The platform at t = 0, then at t_{k-1} + dt, as hil.sim.loop.run computes them (not k dt).
        self.times = [0.0 if k == 0 else (k - 1) * dt_c + dt_c for k in range(k0, k1 + 1)]
        self.platform = plat = pm.platform_states(setup.profile, setup.platform_geometry, self.times)
        tg = setup.target  # ship to ship: the second platform at the same instants
        self.target = pm.platform_states(tg.profile, tg.geometry, self.times) if tg is not None else None
        tilt = plant_model.deck_motion(plat.roll_rad, plat.pitch_rad, plat.pitch_rate_radps, plat.pitch_accel_radps2,
                                       plat.surge_m, plat.surge_accel_mps2)
        self.base = plant_model.base_vectors(plat.heave_accel_mps2, tilt)
        self.heave_m, self.deck_angle_rad, self.surge_m = plat.heave_m, tilt.angle_rad, plat.surge_m
        self.pose = np.column_stack([plat.surge_m, plat.sway_m, plat.heave_m, plat.roll_rad, plat.pitch_rad,
                                     plat.yaw_rad])[:n]  # the series' deck pose (hil.review.series)
        # The in-plane motion the controller is given (hil.sim.loop.controller_inputs): rates as they are, phi = -pitch.
        self.rates = np.column_stack([plat.heave_rate_mps, plat.heave_accel_mps2, plat.surge_rate_mps,
                                      plat.surge_accel_mps2, -plat.pitch_rate_radps, -plat.pitch_accel_radps2])

        noise, spec = self.noise, setup.rig.sensors
        self.draws = np.zeros((n, N_DRAWS))
        legs = plat.leg_lengths_m[:n]
        if noise.enabled:
            st = noise.streams
            self.draws[:, D_TELESCOPE] = spec.telescope_noise_m * st["telescope_pot"].block(n)
            self.draws[:, D_PRESSURE0:D_PRESSURE2 + 1] = spec.pressure_noise_Pa * st["pressure"].block(3 * n).reshape(n, 3)
            self.draws[:, D_GYRO] = spec.gyro_noise_radps * st["imu_gyro"].block(n)
            self.draws[:, D_ACCEL0:D_ACCEL1 + 1] = spec.accel_noise_mps2 * st["imu_accel"].block(2 * n).reshape(n, 2)
            legs = legs + spec.leg_length_noise_m * st["leg_length"].block(legs.size).reshape(legs.shape)
        else:
            legs = legs + 0.0  # sense adds draw() = 0.0 too
        self.legs_measured = legs.tolist()
        if noise.mru is not None:
            # The MRU's readings, period by period as sense() takes them, and the deck the controller makes of them
            # (hil.sim.loop.controller_inputs): pose and rates from the MRU, accelerations as given.
            self.mru = [tuple(noise.mru.sample(deck_truth(plat.state(i)))) for i in range(n)]
            moved = np.array([deck_from_reading(r, setup.mru) for r in self.mru]).reshape(n, 6)
            self.deck_measured = np.ascontiguousarray(moved[:, 0:3])
            self.rates[:n, 0], self.rates[:n, 2], self.rates[:n, 4] = moved[:, 4], moved[:, 3], moved[:, 5]
        else:
            self.mru = [NAN_READING] * n
            # (surge, heave, phi) from the noisy legs, as hil.sim.loop.controller_inputs measures them.
            measured = [measured_deck(setup.platform_geometry, row, plat.state(i).pose)
                        for i, row in enumerate(self.legs_measured)]
            self.deck_measured = np.array([(x, z, -pitch) for x, z, pitch in measured]).reshape(n, 3)
        self.deck_controller = self.deck_measured  # what the controller takes as the deck's (surge, heave, phi)
        if setup.predictor is not None:
            self._predict(n)
        self._reference(k0, k1)

    def _predict(self, n: int) -> None:
        """The deck a horizon ahead, period by period as hil.sim.loop.run predicts it (the same floats in the same
        order: the predictor sees only the measured deck, which does not depend on the plant)."""
        d, rates = self.setup.predictor, self.rates
        measured = self.deck_measured.tolist()
        ahead = np.empty((n, 3))
        for i, (x, z, phi) in enumerate(measured):
            self.predicted, p = prediction.step(d, self.predicted, (x, z, phi, float(rates[i, 2]), float(rates[i, 0]),
                                                                    float(rates[i, 4])))
            ahead[i] = p[0:3]
            rates[i, 2], rates[i, 0], rates[i, 4] = p[3], p[4], p[5]
        self.deck_controller = ahead

    def _reference(self, k0: int, k1: int) -> None:
        """The move's reference and planned lean over periods k0 .. k1 - 1."""
        dt_c, n = self.setup.control_dt_s, k1 - k0
        # The move's reference and planned lean, each setpoint applied on its tick as run() does.
        rows, target_rows = [], []
        target = self.setup.target
        for k in range(k0, k1):
            t = k * dt_c
            if k in self.setpoints:
                sp = self.setpoints[k]
                self.ctrl, _move = apply_setpoint(self.ctrl, t, sp.target_m, sp.move_duration_s)
            move = self.ctrl.move
            ref, lean = move.at(t), move.lean(t)
            if target is not None:  # the reference follows the target point, as hil.sim.loop.run does
                sample = target_sample(target.point_m, t, self.target.state(k - k0))
                measured = self.sensing.measure(sample) if self.sensing is not None else sample
                self.track, ref, _event = follow(target.follow, self.track, t, measured, ref)
                target_rows.append(sample.position_m)  # the truth (the metrics')
            rows.append((*ref.position_m, *ref.velocity_mps, *ref.accel_mps2, *lean))
        self.reference = np.array(rows).reshape(n, 8)  # position 2 | velocity 2 | accel 2 | lean angle, rate
        self.target_m = np.array(target_rows).reshape(n, 2) if target is not None else None


# numba's cache sees only this file's changes; what the loop compiles in from other files goes into its key
# through the closure of _compiled_periods (numba hashes a cached closure's cell contents into the key).
_SOURCES = ("crane_controller", "hil/sim/compiled_controller.py", "hil/plant/dynamics.py", "hil/plant/sensors.py")


def sources_digest() -> str:
    """sha256 over the source of everything the compiled loop is built from."""
    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    for name in _SOURCES:
        path = root / name
        for f in sorted(path.glob("*.py")) if path.is_dir() else [path]:
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def _compiled_periods(digest: str):
    @njit(cache=True, error_model="numpy")
    def periods(k0, x, u, ctrl, design, params, dt_p, substeps, dt_c, base, heave_m, deck_angle_rad, surge_m,
                rates, deck_measured, reference, draws, imu_distance_m, counts_per_rad, telescope_resolution_m,
                gyro_bias, accel_bias0, accel_bias1, records):
        """hil.sim.loop.run's periods k0 .. k0 + len(records) - 1 (the arrays indexed from k0); x and u (the command
        on the valves) advance in place. Returns the controller state and the row whose plant step went
        non-finite (-1: none)."""
        digest  # noqa: B018 (a cell of this closure: the sources' digest keys numba's cache)
        force = np.empty(2)
        for i in range(len(records)):
            k = k0 + i
            t = k * dt_c
            dyn.imu_specific_force(x, u, True, base[i], params, imu_distance_m, force)
            d = draws[i]
            counts, joints, telescope, gyro, specific_force, pressures = readings(
                x, force[0], force[1], counts_per_rad, telescope_resolution_m, d[D_TELESCOPE], d[D_PRESSURE0],
                d[D_PRESSURE1], d[D_PRESSURE2], gyro_bias, d[D_GYRO], accel_bias0, accel_bias1, d[D_ACCEL0],
                d[D_ACCEL1])
            m, v = deck_measured[i], rates[i]
            inp = cc.ControllerInputs(t, k, joints, telescope, gyro, specific_force, pressures, m[1], v[0], v[1], m[0],
                                      v[2], v[3], m[2], v[4], v[5])
            r = reference[i]
            ctrl, out = controller.step_on(design, ctrl, inp, ToolReference((r[0], r[1]), (r[2], r[3]), (r[4], r[5])),
                                           (r[6], r[7]))
            rec = records[i]
            rec[R_T] = t
            rec[R_COUNTS], rec[R_COUNTS + 1] = counts
            rec[R_JOINTS], rec[R_JOINTS + 1] = joints
            rec[R_TELESCOPE], rec[R_GYRO] = telescope, gyro
            rec[R_FORCE], rec[R_FORCE + 1] = specific_force
            rec[R_PRESSURE], rec[R_PRESSURE + 1], rec[R_PRESSURE + 2] = pressures
            rec[R_U], rec[R_U + 1], rec[R_U + 2] = out.u
            rec[R_X_REF], rec[R_X_REF + 1] = out.x_ref
            rec[R_XD_REF], rec[R_XD_REF + 1] = out.xd_ref
            rec[R_QD_REF], rec[R_QD_REF + 1], rec[R_QD_REF + 2] = out.qd_ref
            rec[R_LQR], rec[R_LQR + 1], rec[R_LQR + 2] = out.lqr_accel, out.lqr_velocity, out.lqr_offset
            rec[R_Q4E], rec[R_Q4E + 1] = out.q4_estimate, out.q4_rate_estimate
            rec[R_TOOL], rec[R_TOOL + 1] = out.tool_measured
            rec[R_SCALE] = out.valve_scale
            dyn.truth_vector(x, params, heave_m[i], deck_angle_rad[i], surge_m[i], rec[R_TRUTH:])
            u[0], u[1], u[2] = out.u
            if not dyn.advance_moving(x, u, True, base[i], base[i + 1], params, dt_p, substeps):
                return ctrl, i
        return ctrl, -1
    return periods


_periods = _compiled_periods(sources_digest())


def series_of(records: np.ndarray, deck_pose: np.ndarray, base_offset_m: tuple[float, float],
              deck_measured: np.ndarray | None = None) -> SessionSeries:
    """The series metrics read, from the periods' records and the platform's poses (and the MRU's deck)."""
    tr = records[:, R_TRUTH:]
    col = lambda a: np.ascontiguousarray(a)  # noqa: E731 (columns as the collector gives them: contiguous)
    return SessionSeries(col(records[:, R_T]), col(tr[:, 0:4]), col(tr[:, 10:12]), col(tr[:, 8:10]), col(tr[:, 23]),
                         col(records[:, R_X_REF:R_X_REF + 2]), col(records[:, R_LQR]), col(records[:, R_LQR + 1]),
                         col(records[:, R_LQR + 2]), col(records[:, R_Q4E]), col(records[:, R_U:R_U + 3]),
                         col(records[:, R_SCALE]), deck_pose, base_offset_m, deck_measured)


def _emit(sink: Sink, k0: int, open_loop: OpenLoop, records: np.ndarray) -> None:
    """Each period's record as hil.sim.loop.run's Period, to the sink."""
    for i, v in enumerate(records.tolist()):
        k = k0 + i
        plat = open_loop.platform.state(i)
        meas = Measurement(v[R_T], (int(v[R_COUNTS]), int(v[R_COUNTS + 1])), (v[R_JOINTS], v[R_JOINTS + 1]),
                           v[R_TELESCOPE], v[R_GYRO], (v[R_FORCE], v[R_FORCE + 1]),
                           (v[R_PRESSURE], v[R_PRESSURE + 1], v[R_PRESSURE + 2]), tuple(open_loop.legs_measured[i]),
                           open_loop.mru[i])
        u = (v[R_U], v[R_U + 1], v[R_U + 2])
        out = ControllerOutput(u, k, (v[R_X_REF], v[R_X_REF + 1]), (v[R_XD_REF], v[R_XD_REF + 1]),
                               (v[R_QD_REF], v[R_QD_REF + 1], v[R_QD_REF + 2]), v[R_LQR], v[R_LQR + 1], v[R_LQR + 2],
                               v[R_Q4E], v[R_Q4E + 1], (v[R_TOOL], v[R_TOOL + 1]), v[R_SCALE])
        tgt = open_loop.target.state(i) if open_loop.target is not None else None
        tm = tuple(open_loop.target_m[i].tolist()) if tgt is not None else None
        sink.period(Period(k, v[R_T], plat, meas, out, plant_model.truth_of_vector(v[R_TRUTH:]), u, "ARMED", True, (),
                           tgt, tm))


def run(setup: SessionSetup, sink: Sink | None = None, progress=None) -> tuple[SimResult, SessionSeries] | None:
    """The session's result and series, every period to `sink` too; None when `unsupported(setup)`."""
    if unsupported(setup):
        return None
    dt_c = setup.control_dt_s
    n = int(round(setup.scenario.duration_s / dt_c))
    design = compiled_controller.mirror(controller_design(setup))
    ctrl = compiled_controller.compiled_state(cc.set_move(cc.initial_state(setup.move.start_m), setup.move))
    params = setup.plant_packed
    x = plant_model.initial_state(params, setup.initial_q).x.copy()
    u = np.zeros(3)  # the command on the valves
    records = np.empty((n, RECORD_WIDTH))
    deck_pose = np.empty((n, 6))
    deck_measured = np.empty((n, 3))  # what the controller took as the deck's (surge, heave, phi)
    target_m = np.empty((n, 2)) if setup.target is not None else None  # ship to ship: the followed point in W
    spec = setup.rig.sensors
    counts_per_rad = spec.encoder_counts_per_rev / (2.0 * math.pi)
    open_loop = OpenLoop(setup)
    timings = Timings()
    perf = time.perf_counter
    wall0 = perf()  # as hil.sim.loop.run's: from the first period's work on
    for k0 in range(0, n, CHUNK_PERIODS):
        k1 = min(n, k0 + CHUNK_PERIODS)
        t0 = perf()
        gc_was_on = gc.isenabled()
        gc.disable()  # ~10^4 acyclic temporaries: a full collection over numba's objects would cost more (~80 ms)
        try:
            open_loop.chunk(k0, k1)
        finally:
            if gc_was_on:
                gc.enable()
        t1 = perf()
        ol = open_loop
        deck_pose[k0:k1] = ol.pose
        deck_measured[k0:k1] = ol.deck_measured
        if target_m is not None:
            target_m[k0:k1] = ol.target_m
        ctrl, failed = _periods(
            k0, x, u, ctrl, design, params, setup.plant_dt_s, setup.rig.timing.substeps, dt_c, ol.base, ol.heave_m,
            ol.deck_angle_rad, ol.surge_m, ol.rates, ol.deck_controller, ol.reference, ol.draws,
            spec.imu_distance_m, counts_per_rad, spec.telescope_resolution_m, ol.noise.gyro_bias,
            ol.noise.accel_bias[0], ol.noise.accel_bias[1], records[k0:k1])
        t2 = perf()
        if sink is not None:
            _emit(sink, k0, ol, records[k0:k1] if failed < 0 else records[k0:k0 + failed + 1])
        t3 = perf()
        timings.precompute_s += t1 - t0
        timings.compiled_loop_s += t2 - t1
        timings.recording_s += t3 - t2
        if failed >= 0:  # as plant_model.step reports it
            t_end = (k0 + failed + 1) * dt_c
            raise FloatingPointError(f"plant state became non-finite at t={t_end:.4f} s: {x}")
        if progress is not None:
            progress((k1 - 1) * dt_c)
    timings.wall_s = perf() - wall0
    timings.simulated_s = n * dt_c
    r0 = setup.plant.rig.geometry.base_offset_m  # the plant's truth (its rig may be patched apart)
    series = series_of(records, deck_pose, (float(r0[0]), float(r0[1])), deck_measured if setup.mru is not None else None)
    return SimResult(n, timings), series if target_m is None else dataclasses.replace(series, target_m=target_m)
