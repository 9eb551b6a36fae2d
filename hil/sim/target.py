"""Ship to ship in a session: the target point's sample from the second platform's state (in `hil sim` and in
the controller service alike, so both follow the same numbers), what the relative-position sensor makes of it,
and the reference it makes."""
from __future__ import annotations

import platform_motion as pm
from crane_controller.target_follow import TargetSample, lead_sample, point_motion
from hil.plant.relative_sensor import RelativeSensorModel, RelativeSensorParams
from hil.plant.sensors import NoiseStream

TARGET_SENSOR_STREAM = "target_sensor"  # its noise stream's name (hil.plant.sensors.NoiseStream), seeded by `seed`


def target_sample(point_m: tuple[float, float], t_s: float, st: pm.PlatformState) -> TargetSample:
    """The followed point's displacement in W (and its rates) on the second platform at state `st`, stamped t_s."""
    p, v, a = st.pose, st.velocity, st.acceleration
    pos, vel, acc = point_motion(point_m, p.x_m, p.z_m, p.pitch_rad, v.x_mps, v.z_mps, v.pitch_radps, a.x_mps2,
                                 a.z_mps2, a.pitch_radps2)
    return TargetSample(t_s, pos, vel, acc)


def target_sample_of_message(point_m: tuple[float, float], msg) -> TargetSample:
    """target_sample of a target/state message (heave_hil.PlatformState, checked by codec.platform_in)."""
    (x, _y, z), pitch = msg.position, msg.orientation_rpy[1]
    v, a = msg.velocity, msg.acceleration
    pos, vel, acc = point_motion(point_m, x, z, pitch, v[0], v[2], v[4], a[0], a[2], a[4])
    return TargetSample(msg.header.t, pos, vel, acc)


class TargetSensing:
    """The relative-position sensor between the target's stated motion and the controller: `measure` once per
    control period, in order, in every layout (hil sim's two loops, the controller service, replay), and the
    controller's lead of its output over the output's age (target.lead)."""

    def __init__(self, params: RelativeSensorParams, seed: int, noise: bool, lead: str, control_dt_s: float):
        self.model = RelativeSensorModel(params, NoiseStream(seed, TARGET_SENSOR_STREAM) if noise else None)
        self.lead = lead
        self.control_dt_s = control_dt_s  # the age's unit: the model counts control periods

    def measure(self, sample: TargetSample | None) -> TargetSample | None:
        """The measured sample of this period (None: nothing received, or no output yet), led over its age, stamped
        with the newest received sample's t: staleness is the stream's (target.stale_after_s), the latency is the
        sensor's."""
        truth = None if sample is None else (*sample.position_m, *sample.velocity_mps, *sample.accel_mps2)
        out = self.model.sample(truth)
        if out is None or sample is None:
            return None
        measured = TargetSample(sample.t_s, (out[0], out[1]), (out[2], out[3]), (out[4], out[5]))
        return lead_sample(measured, self.model.age_periods * self.control_dt_s, self.lead)


def target_sensing(setup) -> TargetSensing | None:
    """The session's sensor of the followed point (None: no ship to ship, or target.sensor = "truth")."""
    target = setup.target
    if target is None or target.sensor is None:
        return None
    sc = setup.scenario
    return TargetSensing(target.sensor, sc.seed, sc.plant.sensor_noise, sc.target.lead,
                         1.0 / setup.rig.timing.control_rate_hz)
