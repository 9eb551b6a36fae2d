"""Ship to ship in a session: the target point's sample from the second platform's state (in `hil sim` and in
the controller service alike, so both follow the same numbers), and the reference it makes."""
from __future__ import annotations

import platform_motion as pm
from crane_controller.target_follow import TargetSample, point_motion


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
