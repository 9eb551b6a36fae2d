"""`hil sim`: one scenario in one process, the same steps the distributed services call.

Per control period k (t = k dt): the platform's state at t, the sensors at t, the controller's
command from them, then the plant integrated over [t, t + dt] with that command (after the
modelled transport delay, the previous command stays on the valves).

hil.sim.compiled plays the same periods as one compiled loop (bit for bit, from the same functions) and
`hil sim` uses it wherever it can; this loop is the reference and plays the rest (sensor faults, delays).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Protocol

import numpy as np

import crane_controller as cc
import platform_motion as pm
from crane_controller import prediction
from crane_controller.controller import ControllerOutput, step_on
from crane_controller.target_follow import TRACK_START, follow
from hil.config import ConfigError
from hil.plant import model as plant_model
from hil.plant.faults import SensorFaults, sensor_fault_events
from hil.plant.model import LEVEL, DeckMotion, PlantInputs, PlantTruth
from hil.plant.mru import DeckTruth, deck_from_reading
from hil.plant.sensors import Measurement, SensorNoise, sense
from hil.scenario.build import SessionSetup, controller_design
from hil.scenario.events import apply_setpoint, process_only_events, setpoint_ticks
from hil.sim.leg_feedback import pose_from_leg_lengths
from hil.sim.target import target_sample, target_sensing


class Period(NamedTuple):
    """Everything one control period produced, in named fields (what sinks record)."""

    k: int
    t_s: float
    platform: pm.PlatformState
    measurement: Measurement
    command: ControllerOutput
    truth: PlantTruth  # at t, before the step
    u_applied: tuple[float, float, float]
    arm_state: str
    load_holding_open: bool
    events: tuple = ()  # FaultEvents of this period's sensing (a planned sensor fault began or ended)
    target: pm.PlatformState | None = None  # ship to ship: the second platform's state at t (target/state)
    target_m: tuple[float, float] | None = None  # ... and the followed point's displacement in W


class Sink(Protocol):
    def period(self, p: Period) -> None: ...


@dataclass
class Timings:
    plant_s: float = 0.0
    controller_s: float = 0.0
    sensors_s: float = 0.0
    recording_s: float = 0.0
    wall_s: float = 0.0
    simulated_s: float = 0.0
    # The compiled loop (hil.sim.compiled) times its two phases instead of the four above:
    precompute_s: float = 0.0  # platform states, references, noise: what does not depend on the plant
    compiled_loop_s: float = 0.0  # sensors + controller + truth + plant, per period, in one compiled call

    def real_time_factor(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s > 0 else float("inf")


@dataclass
class SimResult:
    periods: int
    timings: Timings = field(default_factory=Timings)


def transport_delay_steps(setup: SessionSetup) -> int:
    """Plant substeps of the modelled controller -> plant delay (the previous command stays on)."""
    return min(setup.rig.timing.substeps, int(round(setup.scenario.transport.delay_s / setup.plant_dt_s)))


def make_noise(setup: SessionSetup) -> SensorNoise:
    """The run's sensor noise: one seeded stream per source (the same in every process layout)."""
    sc = setup.scenario
    noise = SensorNoise(sc.seed, setup.rig.sensors, enabled=sc.plant.sensor_noise, mru=setup.mru,
                        control_dt_s=setup.control_dt_s)
    faults = SensorFaults(sc.events, sc.seed, setup.rig.sensors.encoder_counts_per_rev)
    noise.faults = faults if faults else None
    return noise


def sense_period(setup: SessionSetup, noise: SensorNoise, t_s: float, state: plant_model.PlantState,
                 u_applied: tuple[float, float, float], load_holding_open: bool, heave_m: float,
                 heave_accel_mps2: float, leg_lengths_m: tuple[float, ...], tilt: DeckMotion = LEVEL,
                 deck_truth: DeckTruth | None = None) -> Measurement:
    """The sensors at the start of a control period, with the command currently on the valves (the MRU, if any,
    reads `deck_truth`)."""
    return sense(setup.plant_packed, setup.rig.sensors, noise, t_s, state.x, np.asarray(u_applied), load_holding_open,
                 heave_m, heave_accel_mps2, leg_lengths_m, setup.control_dt_s, tilt, deck_truth)


def platform_deck(plat: pm.PlatformState) -> DeckMotion:
    """The deck motion the planar plant feels from a platform state (pitch and surge in plane, roll out of it)."""
    return plant_model.deck_motion_of_pose(plat.pose, plat.velocity, plat.acceleration)


def _tilt_between(a: DeckMotion, b: DeckMotion, f: float) -> DeckMotion:
    """Linear across a period, like the heave acceleration."""
    return DeckMotion(*(x0 + (x1 - x0) * f for x0, x1 in zip(a, b)))


class DeckFeed(NamedTuple):
    """What the platform's state stream gives the controller beyond heave: the commanded pose (the leg
    feedback's forward kinematics starts from it) and the in-plane rates and accelerations."""

    pose: pm.Pose = pm.Pose()
    surge_rate_mps: float = 0.0
    surge_accel_mps2: float = 0.0
    pitch_rate_radps: float = 0.0
    pitch_accel_radps2: float = 0.0


LEVEL_FEED = DeckFeed()


def deck_feed(plat: pm.PlatformState) -> DeckFeed:
    """The DeckFeed of a platform state."""
    return DeckFeed(plat.pose, plat.velocity.x_mps, plat.acceleration.x_mps2, plat.velocity.pitch_radps,
                    plat.acceleration.pitch_radps2)


def deck_feed_of_message(msg) -> DeckFeed:
    """The DeckFeed of a platform/state message (level if it carries no pose)."""
    if len(msg.position) < 3 or len(msg.orientation_rpy) < 3 or len(msg.velocity) < 6 or len(msg.acceleration) < 6:
        return LEVEL_FEED
    (x, y, z), (roll, pitch, yaw) = msg.position, msg.orientation_rpy
    return DeckFeed(pm.Pose(x, y, z, roll, pitch, yaw), msg.velocity[0], msg.acceleration[0], msg.velocity[4],
                    msg.acceleration[4])


def deck_truth(plat: pm.PlatformState) -> DeckTruth:
    """The deck's in-plane motion an MRU reads, from a platform state."""
    p, v = plat.pose, plat.velocity
    return DeckTruth(p.x_m, p.z_m, p.pitch_rad, v.x_mps, v.z_mps, v.pitch_radps)


def deck_truth_of_message(msg) -> DeckTruth:
    """deck_truth of a platform/state message (pure heave if it carries no pose)."""
    if len(msg.position) < 3 or len(msg.orientation_rpy) < 3 or len(msg.velocity) < 6:
        return DeckTruth(0.0, msg.heave, 0.0, 0.0, msg.heave_rate, 0.0)
    return DeckTruth(msg.position[0], msg.position[2], msg.orientation_rpy[1], msg.velocity[0], msg.velocity[2],
                     msg.velocity[4])


def measured_deck(geometry: pm.StewartGeometry, leg_lengths_m, commanded: pm.Pose) -> tuple[float, float, float]:
    """(surge, heave, pitch) of the platform from its (noisy) leg-length feedback.

    A pure-heave pose has a closed form (the legs' mean); any other is found by the forward kinematics from
    the commanded pose (hil.sim.leg_feedback)."""
    p = commanded
    if p.x_m == 0.0 and p.y_m == 0.0 and p.roll_rad == 0.0 and p.pitch_rad == 0.0 and p.yaw_rad == 0.0:
        return 0.0, pm.heave_from_leg_lengths(geometry, leg_lengths_m), 0.0
    pose = pose_from_leg_lengths(geometry, leg_lengths_m, p)
    return pose.x_m, pose.z_m, pose.pitch_rad


class MissingMruReading(ValueError):
    """The scenario reads the deck from an MRU and a measurement carries none."""


def controller_inputs(setup: SessionSetup, k: int, t_s: float, meas: Measurement,
                      heave_rate_mps: float, heave_accel_mps2: float, feed: DeckFeed = LEVEL_FEED) -> cc.ControllerInputs:
    """What the controller gets from a measurement and the platform's state at t (heave, and the rest of the
    deck's in-plane motion in `feed`): pose from the leg feedback, rates as given; or pose and rates from the MRU
    (moved to the rotation centre, hil.plant.mru), accelerations as given."""
    if setup.mru is not None:
        if meas.mru[1] != meas.mru[1]:  # NaN: a rig (or recording) without the MRU the scenario reads
            raise MissingMruReading(f"measurement {k} (t = {t_s:.4f} s) carries no MRU reading, but the scenario reads "
                                    "the deck from one (platform.motion_source = \"mru\"): the rig sends none")
        surge, heave, phi, surge_rate, heave_rate, phi_rate = deck_from_reading(meas.mru, setup.mru)
        return cc.ControllerInputs(t_s, k, meas.joint_angles_rad, meas.telescope_m, meas.gyro_radps,
                                   meas.specific_force_mps2, meas.piston_pressure_Pa, heave, heave_rate,
                                   heave_accel_mps2, surge, surge_rate, feed.surge_accel_mps2, phi, phi_rate,
                                   -feed.pitch_accel_radps2)
    surge, heave_meas, pitch = measured_deck(setup.platform_geometry, meas.leg_lengths_m, feed.pose)
    # Positional, in ControllerInputs' field order (keywords cost ~1 us on this path); phi = -pitch.
    return cc.ControllerInputs(t_s, k, meas.joint_angles_rad, meas.telescope_m, meas.gyro_radps,
                               meas.specific_force_mps2, meas.piston_pressure_Pa, heave_meas, heave_rate_mps,
                               heave_accel_mps2, surge, feed.surge_rate_mps, feed.surge_accel_mps2, -pitch,
                               -feed.pitch_rate_radps, -feed.pitch_accel_radps2)


def advance_plant(setup: SessionSetup, state: plant_model.PlantState, previous_u: tuple[float, float, float],
                  u_applied: tuple[float, float, float], load_holding_open: bool,
                  heave_accel_start_mps2: float, heave_accel_end_mps2: float, delay_steps: int,
                  tilt_start: DeckMotion = LEVEL, tilt_end: DeckMotion = LEVEL) -> plant_model.PlantState:
    """The plant over one control period [t, t + dt]: `previous_u` for the delay, then `u_applied`.

    The heave acceleration and the deck's motion go linearly from their start to their end values."""
    params, dt_p, substeps = setup.plant_packed, setup.plant_dt_s, setup.rig.timing.substeps
    a0, a1 = heave_accel_start_mps2, heave_accel_end_mps2
    if delay_steps:
        mid = a0 + (a1 - a0) * delay_steps / substeps
        tilt_mid = _tilt_between(tilt_start, tilt_end, delay_steps / substeps)
        state = plant_model.step(params, state, PlantInputs(previous_u, load_holding_open, a0, mid, tilt_start,
                                                            tilt_mid), dt_p, delay_steps)
        if delay_steps < substeps:
            state = plant_model.step(params, state, PlantInputs(u_applied, load_holding_open, mid, a1, tilt_mid,
                                                                tilt_end), dt_p, substeps - delay_steps)
        return state
    return plant_model.step(params, state, PlantInputs(u_applied, load_holding_open, a0, a1, tilt_start, tilt_end),
                            dt_p, substeps)


def warm_plant(setup: SessionSetup) -> None:
    """The plant's and sensors' first calls (numba dispatch, its cache) before a session's clock runs.

    Its own noise and state objects: the run's seeded streams are not touched."""
    state = plant_model.initial_state(setup.plant_packed, setup.initial_q)
    legs = pm.leg_lengths(setup.platform_geometry, pm.Pose())
    zero_u = (0.0, 0.0, 0.0)
    for _ in range(3):
        sense_period(setup, make_noise(setup), 0.0, state, zero_u, True, 0.0, 0.0, legs)
        advance_plant(setup, state, zero_u, zero_u, True, 0.0, 0.0, 1)
        plant_model.truth(setup.plant_packed, state, 0.0)


# A tilted deck: the leg feedback's forward kinematics (a numba kernel), never reached by a level pose.
WARM_TILT = pm.Pose(x_m=1e-3, pitch_rad=1e-3)


def warm_leg_feedback(setup: SessionSetup) -> None:
    """The leg feedback's solver (hil.sim.leg_feedback) compiled or loaded before a session's clock runs: a level
    start never calls it, so a pitching scenario would compile it (~7 s on a cold cache) at its first tilted tick."""
    measured_deck(setup.platform_geometry, pm.leg_lengths(setup.platform_geometry, WARM_TILT), WARM_TILT)


def run(setup: SessionSetup, sink: Sink | None = None, progress: Callable[[float], None] | None = None) -> SimResult:
    sc = setup.scenario
    unplayable = process_only_events(setup.loaded)
    if unplayable:
        raise ConfigError(setup.loaded.source, "events", f"{', '.join(unplayable)} need the services as processes "
                          "over Zenoh (stream faults, a killed service): run this scenario with `hil run`")
    setpoints = setpoint_ticks(setup.loaded, setup.control_dt_s)
    params = setup.plant_packed
    dt_c = setup.control_dt_s
    delay_steps = transport_delay_steps(setup)
    design = controller_design(setup)
    noise = make_noise(setup)
    state = plant_model.initial_state(params, setup.initial_q)
    ctrl = cc.set_move(cc.initial_state(setup.move.start_m), setup.move)
    geometry = setup.platform_geometry
    n_periods = int(round(sc.duration_s / dt_c))
    u_applied = (0.0, 0.0, 0.0)
    timings = Timings()
    perf = time.perf_counter
    wall0 = perf()
    plat = pm.platform_state_at(setup.profile, geometry, 0.0)
    tilt = platform_deck(plat)
    target = setup.target  # ship to ship: the second platform, at the platform's instants
    track = TRACK_START
    sensing = target_sensing(setup)  # the relative-position sensor (None: the target's stated motion)
    tgt = pm.platform_state_at(target.profile, target.geometry, 0.0) if target is not None else None
    predictor = setup.predictor
    predicted = prediction.initial_state(predictor) if predictor is not None else None
    for k in range(n_periods):
        t = k * dt_c
        plat_next = pm.platform_state_at(setup.profile, geometry, t + dt_c)
        tilt_next = platform_deck(plat_next)
        t0 = perf()
        meas = sense_period(setup, noise, t, state, u_applied, True, plat.heave_m, plat.heave_accel_mps2,
                            plat.leg_lengths_m, tilt, deck_truth(plat))
        t1 = perf()
        inputs = controller_inputs(setup, k, t, meas, plat.heave_rate_mps, plat.heave_accel_mps2, deck_feed(plat))
        if predictor is not None:  # the deck a horizon ahead, from what was measured so far
            predicted, inputs = prediction.predict_inputs(predictor, predicted, inputs)
        if k in setpoints:  # a scenario's setpoint: the same tick as the controller service
            ctrl, _move = apply_setpoint(ctrl, t, setpoints[k].target_m, setpoints[k].move_duration_s)
        move = ctrl.move
        ref, lean, target_m = move.at(t), move.lean(t), None
        if target is not None:  # the reference follows the target point (crane_controller.target_follow)
            sample = target_sample(target.point_m, t, tgt)
            target_m = sample.position_m  # the truth (the metrics'); the controller follows what is measured
            measured = sensing.measure(sample) if sensing is not None else sample
            track, ref, _event = follow(target.follow, track, t, measured, ref)
        ctrl, out = step_on(design, ctrl, inputs, ref, lean)
        t2 = perf()
        truth = plant_model.truth(params, state, plat.heave_m, tilt.angle_rad, tilt.surge_m)
        previous_u = u_applied
        u_applied = out.u
        if sink is not None:
            sink.period(Period(k, t, plat, meas, out, truth, u_applied, "ARMED", True,
                               tuple(sensor_fault_events(noise.faults, t)), tgt, target_m))
        t3 = perf()
        state = advance_plant(setup, state, previous_u, u_applied, True, plat.heave_accel_mps2,
                              plat_next.heave_accel_mps2, delay_steps, tilt, tilt_next)
        t4 = perf()
        timings.sensors_s += t1 - t0
        timings.controller_s += t2 - t1
        timings.recording_s += t3 - t2
        timings.plant_s += t4 - t3
        plat, tilt = plat_next, tilt_next
        if target is not None:
            tgt = pm.platform_state_at(target.profile, target.geometry, t + dt_c)
        if progress is not None and k % 200 == 0:
            progress(t)
    timings.wall_s = perf() - wall0
    timings.simulated_s = n_periods * dt_c
    return SimResult(n_periods, timings)
