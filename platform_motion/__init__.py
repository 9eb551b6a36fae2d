"""platform_motion: pure library for the Stewart-platform motion generator.

Heave profiles, Stewart inverse/forward kinematics, and envelope checks. No I/O, no
transport, no global state: every function takes what it needs and returns frozen values.
Frames and the rotation convention are written once, in ``platform_motion.pose``.
"""

from platform_motion.envelope import (
    EM1500_ENVELOPE,
    EM8000_ENVELOPE,
    DofLimits,
    Envelope,
    EnvelopeError,
    EnvelopeViolation,
    check_profile,
    check_series,
    check_states,
    sample_times,
)
from platform_motion.pose import DOF_NAMES, Pose, PoseAcceleration, PoseVelocity, pose_rotation, rotation_matrix
from platform_motion.profiles import (HeaveProfile, HeaveSample, NeutralHeave, ProfileError, SineHeave, TiltedSine,
                                     smoothstep7)
from platform_motion.state import PlatformState, PlatformStates, platform_state_at, platform_states
from platform_motion.stewart import (
    EM1500_GEOMETRY,
    EM8000_GEOMETRY,
    LEG_COUNT,
    ForwardKinematicsError,
    GeometryError,
    StewartGeometry,
    StrokeViolation,
    forward_kinematics,
    heave_from_leg_lengths,
    leg_lengths,
    stroke_violations,
)

__all__ = [
    "DOF_NAMES",
    "EM1500_ENVELOPE",
    "EM1500_GEOMETRY",
    "EM8000_ENVELOPE",
    "EM8000_GEOMETRY",
    "LEG_COUNT",
    "DofLimits",
    "Envelope",
    "EnvelopeError",
    "EnvelopeViolation",
    "ForwardKinematicsError",
    "GeometryError",
    "HeaveProfile",
    "HeaveSample",
    "NeutralHeave",
    "PlatformState",
    "PlatformStates",
    "Pose",
    "PoseAcceleration",
    "PoseVelocity",
    "ProfileError",
    "SineHeave",
    "TiltedSine",
    "StewartGeometry",
    "StrokeViolation",
    "check_profile",
    "check_series",
    "check_states",
    "forward_kinematics",
    "heave_from_leg_lengths",
    "leg_lengths",
    "platform_state_at",
    "platform_states",
    "pose_rotation",
    "rotation_matrix",
    "sample_times",
    "smoothstep7",
]
