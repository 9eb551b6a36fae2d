"""From a loaded scenario to the objects a session runs: plant truth, controller design, platform."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import platform_motion as pm
from crane_controller import (
    ControllerParams,
    NominalModel,
    design,
    plan_move,
    workspace,
)
from crane_controller import prediction
from crane_controller.actuator import JointPidGains
from crane_controller.target_follow import FollowParams
from crane_controller.estimator import EstimatorGains
from crane_controller.model import (
    CraneGeometry,
    HydraulicModel,
    PayloadModel,
    RevoluteCylinderMount,
)
from crane_controller.trajectory import MinimumJerkMove, SwingFreeMove, hold
from hil.config import ConfigError, merge
from hil.plant import mru, relative_sensor
from hil.plant.model import PlantParams
from hil.plant.mru import MruParams
from hil.plant.params import REFERENCE_RIG_FILE, Rig, load_rig
from hil.plant.relative_sensor import RelativeSensorParams
from hil.scenario import gain_cache
from hil.plant.sensor_timing import SensorTimingError
from hil.scenario.events import compose_motion, spec_name
from hil.scenario.profile_files import load_mcap_record
from hil.scenario.schema import LoadedScenario, Scenario
from platform_motion.profile_spec import build_profile, check_motion
from platform_motion.schedule import MotionSchedule

PLATFORM_GEOMETRY = {"EM1500": pm.EM1500_GEOMETRY, "EM8000": pm.EM8000_GEOMETRY}
PLATFORM_ENVELOPE = {"EM1500": pm.EM1500_ENVELOPE, "EM8000": pm.EM8000_ENVELOPE}


@dataclass(frozen=True)
class TargetSetup:
    """Ship to ship: the second platform's motion and the point on its deck the tool follows ([target])."""

    profile: pm.HeaveProfile
    geometry: pm.StewartGeometry
    envelope: pm.Envelope  # its limits: what a target/state may carry (hil.messages.codec.platform_in)
    point_m: tuple[float, float]  # on the second deck: x, z from its rotation centre
    follow: FollowParams
    name: str  # the profile's name, as platform/state's `profile` carries it
    sensor: RelativeSensorParams | None = None  # target.sensor at the rig's scale (None: "truth")


@dataclass(frozen=True)
class SessionSetup:
    loaded: LoadedScenario
    rig: Rig
    plant: PlantParams
    plant_packed: np.ndarray
    controller: ControllerParams
    platform_geometry: pm.StewartGeometry
    profile: pm.HeaveProfile  # the whole session's motion: schedule.motion
    move: MinimumJerkMove | SwingFreeMove
    initial_q: tuple[float, float, float, float]
    schedule: MotionSchedule | None = None  # the base profile and the scenario's inject/stop events
    mru: MruParams | None = None  # platform.motion_source = "mru": the preset at the rig's scale
    target: TargetSetup | None = None  # ship to ship: the second platform, its followed point (target/state)
    predictor: prediction.PredictorDesign | None = None  # controller.prediction = "ar": the deck's predictor

    @property
    def envelope(self) -> pm.Envelope:
        return PLATFORM_ENVELOPE[self.scenario.platform.geometry]

    @property
    def scenario(self) -> Scenario:
        return self.loaded.scenario

    @property
    def control_dt_s(self) -> float:
        return 1.0 / self.rig.timing.control_rate_hz

    @property
    def plant_dt_s(self) -> float:
        return 1.0 / self.rig.timing.plant_rate_hz


def nominal_model(rig: Rig) -> NominalModel:
    """The controller's own model: the rig's nominal numbers, never the perturbed plant."""
    g = rig.geometry
    return NominalModel(
        geometry=CraneGeometry(
            g.link1_length_m, g.link2_length_m, g.q_min, g.q_max,
            RevoluteCylinderMount(g.cylinder1.a_m, g.cylinder1.b_m, g.cylinder1.phi_rad),
            RevoluteCylinderMount(g.cylinder2.a_m, g.cylinder2.b_m, g.cylinder2.phi_rad),
            (float(g.base_offset_m[0]), float(g.base_offset_m[1])),
        ),
        payload=PayloadModel(rig.payload.com_distance_m, rig.payload.mass_kg, rig.payload.inertia_com_kgm2,
                             rig.payload.damping_Nms),
        hydraulics=HydraulicModel(
            supply_pressure_Pa=rig.hydraulics.supply_pressure_Pa,
            valve_nominal_flow_m3ps=(rig.valves.nominal_flow_m3ps,) * 3,
            valve_nominal_drop_Pa=rig.valves.nominal_drop_Pa,
            piston_area_m2=rig.cylinders.piston_area_m2,
            spool_natural_freq_hz=rig.valves.spool_natural_freq_hz,
            spool_damping=rig.valves.spool_damping,
            bulk_modulus_Pa=rig.hydraulics.bulk_modulus_Pa,
            dead_volume_m3=tuple(float(v) for v in rig.cylinders.dead_volume_m3),
            coulomb_friction_N=tuple(float(v) for v in rig.cylinders.coulomb_friction_N),
            viscous_friction_Nspm=tuple(float(v) for v in rig.cylinders.viscous_friction_Nspm),
            friction_smoothing_mps=tuple(float(v) for v in rig.cylinders.friction_smoothing_mps),
        ),
        imu_distance_m=rig.sensors.imu_distance_m,
        encoder_counts_per_rev=rig.sensors.encoder_counts_per_rev,
    )


def controller_params(sc: Scenario, rig: Rig) -> ControllerParams:
    c = sc.controller
    return ControllerParams(
        model=nominal_model(rig),
        rate_hz=rig.timing.control_rate_hz,
        kp_per_s=c.kp_per_s,
        kd=c.kd,
        velocity_lower=tuple(-v for v in c.velocity_limits),
        velocity_upper=c.velocity_limits,
        null_space_gain=c.null_space_gain,
        pid=JointPidGains(c.pid_kp_per_s, c.pid_ki_per_s2, c.pid_kd, c.pid_integral_limit),
        swing_damping=c.swing_damping,
        paper_lqr_q=c.paper_lqr_q,
        paper_lqr_r=c.paper_lqr_r,
        lqr4_q=c.lqr4_q,
        lqr4_r=c.lqr4_r,
        estimator=EstimatorGains(c.estimator_angle_gain, c.estimator_bias_gain,
                                 accel_bias_per_s=c.estimator_accel_bias_per_s,
                                 gyro_bias_still_per_s=c.estimator_gyro_bias_still_per_s,
                                 align_s=c.estimator_align_s),
        swing_free_ramp=c.swing_free_ramp,
        swing_free_lag_compensation=c.swing_free_lag_compensation,
        friction_compensation=c.friction_compensation,
        path_lead_s=c.path_lead_s,
    )


def inverse_kinematics(rig: Rig, point_m: tuple[float, float], q3_m: float, source: str) -> tuple[float, float, float]:
    """Joints for a local tool point with the telescope at q3 (link 2 folded down: q2 > 0)."""
    g = rig.geometry
    q = workspace.joints_for(g.link1_length_m, g.link2_length_m, point_m, q3_m)
    if q is None:
        raise ConfigError(source, "task.point_m", f"{list(point_m)} m is out of the crane's reach with q3 = {q3_m} m")
    for i, name in enumerate(("q1", "q2", "q3")):
        if not g.q_min[i] <= q[i] <= g.q_max[i]:
            raise ConfigError(source, "task.point_m",
                              f"{list(point_m)} m needs {name} = {q[i]:.4f}, outside [{g.q_min[i]}, {g.q_max[i]}]")
    return q


def spec_profile(loaded: LoadedScenario) -> pm.HeaveProfile:
    """The profile of a scenario's [platform.spec] table; its relative files start at the scenario's directory."""
    spec = loaded.scenario.platform.spec
    if spec is None:
        raise ConfigError(loaded.source, "platform.spec", "platform.profile = 'spec' needs a [platform.spec] table "
                          "(kind = \"sine\" | \"multisine\" | \"jonswap\" | \"pm\" | \"csv\" | \"mcap\", ...)")
    return build_profile(spec, base_dir=Path(loaded.source).resolve().parent, mcap_loader=load_mcap_record)


def rigs(loaded: LoadedScenario) -> tuple[Rig, Rig]:
    """The controller's nominal rig and the plant's true one ([plant.rig] patched over it)."""
    rig_file = loaded.scenario.rig_file or REFERENCE_RIG_FILE
    rig = load_rig(rig_file, loaded.rig_patch, patch_source=loaded.source)
    true_rig = rig if not loaded.plant_rig_patch else load_rig(
        rig_file, merge(loaded.rig_patch, loaded.plant_rig_patch, patch_source=loaded.source), patch_source=loaded.source)
    return rig, true_rig


def build(loaded: LoadedScenario) -> SessionSetup:
    sc = loaded.scenario
    rig, true_rig = rigs(loaded)  # the controller's nominal model, the plant's truth
    plant = PlantParams(true_rig, sc.plant.valve_flow_scale, sc.plant.payload_mass_scale)
    if sc.platform.profile == "sine" and sc.platform.amplitude_m > 0.0:
        profile: pm.HeaveProfile = pm.SineHeave(
            sc.platform.amplitude_m, sc.platform.frequency_hz, sc.platform.phase_rad,
            ramp_in_s=sc.platform.ramp_s, start_s=sc.platform.start_s,
        )
    elif sc.platform.profile == "spec":
        profile = spec_profile(loaded)
    else:
        profile = pm.NeutralHeave()
    if sc.platform.spec is not None and sc.platform.profile != "spec":
        raise ConfigError(loaded.source, "platform.spec", f"is given but platform.profile is {sc.platform.profile!r}, "
                          "not 'spec'; set profile = \"spec\" or remove the table")
    geometry = PLATFORM_GEOMETRY[sc.platform.geometry]
    envelope = PLATFORM_ENVELOPE[sc.platform.geometry]
    base_name = spec_name(sc.platform.spec) if sc.platform.profile == "spec" else type(profile).__name__
    schedule = MotionSchedule(profile, base_name)
    switches = [ev for ev in sc.events if ev.kind in ("inject", "stop")]
    first_switch_s = min((ev.at_s for ev in switches), default=sc.duration_s)
    # Checked before anything moves: over the session (up to the first switch, which checks the rest
    # itself), at the control rate, with roll and pitch where the profile has them.
    check = check_motion if sc.platform.profile == "spec" or switches else pm.check_profile
    violation = check(envelope, geometry, profile, rate_hz=rig.timing.control_rate_hz,
                      end_s=sc.duration_s if not switches else first_switch_s)
    if violation is not None:
        raise pm.EnvelopeError(violation)
    if switches:
        schedule = compose_motion(loaded, profile, base_name, geometry, envelope, 1.0 / rig.timing.control_rate_hz)
        profile = schedule.motion
    for i, ev in enumerate(sc.events):
        if ev.kind == "setpoint":
            g = rig.geometry
            why = workspace.why_unreachable(g.link1_length_m, g.link2_length_m, g.q_min, g.q_max, ev.target_m,
                                            workspace.heave_range(profile, sc.duration_s))
            if why:
                raise ConfigError(loaded.source, f"events[{i}].target_m", why)
    t = sc.task
    move = MinimumJerkMove(t.point_m, t.end_m, t.move_start_s, t.move_duration_s) if t.kind == "line" else hold(t.point_m)
    heave0 = profile.sample(0.0).heave_m
    q = inverse_kinematics(rig, (t.point_m[0], t.point_m[1] - heave0), sc.plant.initial_q3_m, loaded.source)
    if t.kind == "line":
        inverse_kinematics(rig, t.end_m, sc.plant.initial_q3_m, loaded.source)  # the end must be reachable too
    ctrl = controller_params(sc, rig)
    return SessionSetup(mru=mru_params(loaded, rig), target=target_setup(loaded, rig),
                        predictor=predictor_design(loaded, rig),
        loaded=loaded, rig=rig, plant=plant, plant_packed=plant.packed(), controller=ctrl,
        platform_geometry=geometry, profile=profile, move=plan_move(ctrl, move),
        initial_q=(q[0], q[1], q[2], math.radians(sc.plant.initial_q4_deg)), schedule=schedule,
    )


def target_setup(loaded: LoadedScenario, rig: Rig) -> TargetSetup | None:
    """The scenario's second platform ([target]), its motion checked against that platform's envelope over the
    whole session before anything moves (None: no ship to ship)."""
    sc = loaded.scenario
    t = sc.target
    if t is None:
        return None
    if t.spec is None:
        raise ConfigError(loaded.source, "target.spec", "ship to ship needs a [target.spec] table: the second "
                          "platform's motion (kind = \"pm\" | \"jonswap\" | \"sine\" | ..., as [platform.spec])")
    try:
        profile = build_profile(t.spec, base_dir=Path(loaded.source).resolve().parent, mcap_loader=load_mcap_record)
    except (pm.ProfileError, ValueError) as exc:
        raise ConfigError(loaded.source, "target.spec", str(exc)) from None
    geometry = PLATFORM_GEOMETRY[t.geometry]
    violation = check_motion(PLATFORM_ENVELOPE[t.geometry], geometry, profile, rate_hz=rig.timing.control_rate_hz,
                             end_s=sc.duration_s)
    if violation is not None:
        raise ConfigError(loaded.source, "target.spec", f"beyond the {t.geometry} envelope: {violation.describe()}")
    return TargetSetup(profile, geometry, PLATFORM_ENVELOPE[t.geometry], (float(t.point_m[0]), float(t.point_m[1])),
                       FollowParams(t.stale_after_s, t.stale_hold_s, t.resume_s), spec_name(t.spec),
                       target_sensor_params(loaded, rig))


def target_sensor_params(loaded: LoadedScenario, rig: Rig) -> RelativeSensorParams | None:
    """The [target] sensor's preset at the rig's scale (None: "truth", the target's stated motion)."""
    preset = loaded.scenario.target.sensor
    if preset == relative_sensor.TRUTH:
        return None
    if rig.target_sensor is None:
        raise ConfigError(loaded.source, "target.sensor", f"is {preset!r} but the rig file has no [target_sensor] table")
    try:
        return relative_sensor.rig_params(rig.target_sensor, preset, 1.0 / rig.timing.control_rate_hz)
    except SensorTimingError as exc:
        raise ConfigError(loaded.source, f"rig.{exc.args[0]}", exc.args[1]) from None


def mru_params(loaded: LoadedScenario, rig: Rig) -> MruParams | None:
    """The scenario's MRU preset at the rig's scale (None: the deck is read from the legs)."""
    sc = loaded.scenario
    if sc.platform.motion_source != "mru":
        return None
    if rig.mru is None:
        raise ConfigError(loaded.source, "platform.motion_source", "is \"mru\" but the rig file has no [mru] table")
    try:
        return mru.rig_params(rig.mru, sc.platform.mru_preset, 1.0 / rig.timing.control_rate_hz,
                              rig.geometry.base_offset_m)
    except SensorTimingError as exc:
        raise ConfigError(loaded.source, f"rig.{exc.args[0]}", exc.args[1]) from None


MAX_PREDICTION_HORIZON_S = 0.5  # a horizon beyond the loop's lag and any MRU's delay: a typo, not a design


def predictor_design(loaded: LoadedScenario, rig: Rig) -> prediction.PredictorDesign | None:
    """The scenario's deck-motion predictor (None: controller.prediction = "off"); its timing on the control grid."""
    c = loaded.scenario.controller
    if c.prediction == "off":
        return None
    dt = 1.0 / rig.timing.control_rate_hz

    def periods(key: str) -> int:
        value = getattr(c, key)
        n = round(value / dt)
        if n < 1 or abs(n * dt - value) > 1e-9:
            raise ConfigError(loaded.source, f"controller.{key}", f"{value} s is not a whole number (>= 1) of control "
                              f"periods ({dt} s): the predictor runs once per control period")
        return int(n)

    for axis, h in zip(("surge", "heave", "deck angle"), c.prediction_horizon_s):
        if not (math.isfinite(h) and 0.0 <= h <= MAX_PREDICTION_HORIZON_S):
            raise ConfigError(loaded.source, "controller.prediction_horizon_s", f"the {axis}'s horizon {h!r} s is "
                              f"outside [0, {MAX_PREDICTION_HORIZON_S}] s")
    return prediction.design(c.prediction_horizon_s, periods("prediction_tap_spacing_s"), c.prediction_order,
                             c.prediction_memory_s, c.prediction_min_fit_s, dt)


def controller_design(setup: SessionSetup):
    """The controller's design for `setup`, its LQR gains from this machine's cache (gain_cache)."""
    return design(setup.controller, lqr_gain=gain_cache.lqr_gain)
