"""Kinematics of a 6-6 Stewart platform: inverse (pose -> leg lengths) and forward.

Geometry (frames as in ``platform_motion.pose``): six base anchors on a circle of radius
``base_radius_m`` in the plane z = 0 of B, in three pairs centred at 0, 120 and 240 deg,
each anchor ``base_half_angle_rad`` either side of its pair's centre; six platform anchors
on a circle of radius ``platform_radius_m`` in the plane z = 0 of P, in pairs centred at
60, 180 and 300 deg, ``platform_half_angle_rad`` either side. Leg i (0-based) joins base
anchor i to platform anchor i; the anchor angles are, in degrees (a = base half-angle,
c = platform half-angle)::

    base      [-a,     +a,     120-a, 120+a, 240-a, 240+a]
    platform  [-60+c,  60-c,   60+c,  180-c, 180+c, 300-c]

so each base pair feeds two neighbouring platform pairs (the usual triangulated layout).
A leg's length is the distance between its two joint centres; a cylinder is usable
between ``leg_min_m`` (fully retracted) and ``leg_max_m`` (fully extended).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Literal, Sequence

import numpy as np

from platform_motion.pose import Pose, rotation_matrix

LEG_COUNT = 6

LegLengths = tuple[float, float, float, float, float, float]
Point3 = tuple[float, float, float]


class GeometryError(ValueError):
    """A Stewart geometry that cannot be built or is asked something it cannot answer."""


class ForwardKinematicsError(ValueError):
    """Forward kinematics found no pose for the given leg lengths."""


_BASE_PAIR_CENTRES_RAD = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)
_PLATFORM_PAIR_CENTRES_RAD = (math.pi / 3.0, math.pi, 5.0 * math.pi / 3.0)


@dataclass(frozen=True)
class StewartGeometry:
    """A symmetric 6-6 Stewart platform (layout in the module docstring)."""

    name: str
    base_radius_m: float  # base anchor circle
    platform_radius_m: float  # platform anchor circle
    base_half_angle_rad: float  # half the angle between the two anchors of a base pair
    platform_half_angle_rad: float  # same, platform pairs
    neutral_height_m: float  # vertical distance from base to platform anchor plane at neutral
    leg_min_m: float  # joint-to-joint length, cylinder fully retracted
    leg_max_m: float  # joint-to-joint length, cylinder fully extended

    def __post_init__(self) -> None:
        for field_name in (
            "base_radius_m",
            "platform_radius_m",
            "neutral_height_m",
            "leg_min_m",
            "leg_max_m",
        ):
            value = getattr(self, field_name)
            if not (math.isfinite(value) and value > 0.0):
                raise GeometryError(f"{self.name}: {field_name} must be finite and > 0, got {value!r}")
        for field_name in ("base_half_angle_rad", "platform_half_angle_rad"):
            value = getattr(self, field_name)
            # Beyond 30 deg a pair's anchors would pass those of the neighbouring pair.
            if not (0.0 < value < math.pi / 6.0):
                raise GeometryError(f"{self.name}: {field_name} must be in (0, pi/6) rad, got {value!r}")
        if not self.leg_min_m < self.leg_max_m:
            raise GeometryError(
                f"{self.name}: leg_min_m ({self.leg_min_m}) must be below leg_max_m ({self.leg_max_m})"
            )
        if not self.leg_min_m <= self.neutral_leg_length_m <= self.leg_max_m:
            raise GeometryError(
                f"{self.name}: the neutral leg length {self.neutral_leg_length_m:.4f} m lies outside the "
                f"stroke [{self.leg_min_m}, {self.leg_max_m}] m"
            )

    @property
    def stroke_m(self) -> float:
        """Usable cylinder stroke."""
        return self.leg_max_m - self.leg_min_m

    @cached_property
    def base_anchors_m(self) -> tuple[Point3, ...]:
        """Base joint centres in B, legs 0..5."""
        angles = [c + s * self.base_half_angle_rad for c in _BASE_PAIR_CENTRES_RAD for s in (-1.0, 1.0)]
        return tuple((self.base_radius_m * math.cos(a), self.base_radius_m * math.sin(a), 0.0) for a in angles)

    @cached_property
    def platform_anchors_m(self) -> tuple[Point3, ...]:
        """Platform joint centres in P, legs 0..5."""
        c = self.platform_half_angle_rad
        # Leg 0 closes the ring: its platform anchor belongs to the pair centred at 300 deg.
        angles = [
            _PLATFORM_PAIR_CENTRES_RAD[2] + c,
            _PLATFORM_PAIR_CENTRES_RAD[0] - c,
            _PLATFORM_PAIR_CENTRES_RAD[0] + c,
            _PLATFORM_PAIR_CENTRES_RAD[1] - c,
            _PLATFORM_PAIR_CENTRES_RAD[1] + c,
            _PLATFORM_PAIR_CENTRES_RAD[2] - c,
        ]
        return tuple(
            (self.platform_radius_m * math.cos(a), self.platform_radius_m * math.sin(a), 0.0) for a in angles
        )

    @cached_property
    def leg_horizontal_span_m(self) -> float:
        """Horizontal projection of every leg at any pure-heave pose (equal by symmetry)."""
        (bx, by, _), (px, py, _) = self.base_anchors_m[0], self.platform_anchors_m[0]
        return math.hypot(px - bx, py - by)

    @cached_property
    def neutral_leg_length_m(self) -> float:
        """Length of all six legs at the neutral pose."""
        return math.hypot(self.leg_horizontal_span_m, self.neutral_height_m)


# Anchor layouts are ours (the lab's are not published), chosen to fit its PLC limits in the
# stroke: each DOF alone at its limit, every corner of heave x roll x pitch at their limits,
# and every corner of heave x yaw, all keep >= 4 % of the stroke spare at both ends
# (EM1500: 20 mm, EM8000: 47 mm). Heave plus full surge or sway fits in no layout of this
# family we searched (the PLC limits are per DOF). Legs rise ~30 deg from horizontal
# at neutral and never flatter than 14 deg (EM1500) / 16 deg (EM8000) in that envelope: the
# stroke is only 2/3 of the heave range, so legs must lean. The leg range the envelope
# needs is centred in the stroke, so neutral sits below mid-stroke (raising the deck
# lengthens the legs more than lowering it shortens them).
EM1500_GEOMETRY = StewartGeometry(
    name="EM1500",
    base_radius_m=1.3,
    platform_radius_m=0.4,
    base_half_angle_rad=math.radians(10.0),
    platform_half_angle_rad=math.radians(5.0),
    neutral_height_m=0.62,
    leg_min_m=1.055,
    leg_max_m=1.455,  # stroke 0.4 m; neutral legs 1.224 m
)

# EM8000: wider pairs than the EM1500 because its yaw limit is twice as large.
EM8000_GEOMETRY = StewartGeometry(
    name="EM8000",
    base_radius_m=2.8,
    platform_radius_m=0.6,
    base_half_angle_rad=math.radians(10.0),
    platform_half_angle_rad=math.radians(20.0),
    neutral_height_m=1.36,
    leg_min_m=2.324,
    leg_max_m=3.124,  # stroke 0.8 m; neutral legs 2.672 m
)


def leg_lengths(geometry: StewartGeometry, pose: Pose) -> LegLengths:
    """Inverse kinematics: the six joint-to-joint leg lengths (m) at ``pose``."""
    rotation = rotation_matrix(pose.roll_rad, pose.pitch_rad, pose.yaw_rad)
    return tuple(leg_lengths_of(geometry, pose.x_m, pose.y_m, pose.z_m, rotation, math.sqrt))  # type: ignore[return-value]


def leg_lengths_of(geometry: StewartGeometry, x_m, y_m, z_m, rotation, sqrt=math.sqrt) -> list:
    """The six leg lengths of a position and a rotation (rows), as floats or as numpy arrays over instants
    (with sqrt=np.sqrt): the same operations in the same order either way, so the same numbers."""
    (r00, r01, _), (r10, r11, _), (r20, r21, _) = rotation
    px, py, pz = x_m, y_m, geometry.neutral_height_m + z_m
    lengths = []
    # Both anchor sets lie in z = 0 of their frames, so only R's first two columns matter.
    for (bx, by, _), (ax, ay, _) in zip(geometry.base_anchors_m, geometry.platform_anchors_m):
        dx = px + r00 * ax + r01 * ay - bx
        dy = py + r10 * ax + r11 * ay - by
        dz = pz + r20 * ax + r21 * ay
        lengths.append(sqrt(dx * dx + dy * dy + dz * dz))
    return lengths


def heave_from_leg_lengths(geometry: StewartGeometry, leg_lengths_m: Sequence[float]) -> float:
    """Heave (m from neutral) of the pure-heave pose whose legs have the mean of these lengths.

    Exact when the platform is in pure heave (all legs equal); a fast path that avoids the
    Newton iterations of ``forward_kinematics``.
    """
    if len(leg_lengths_m) != LEG_COUNT:
        raise GeometryError(f"expected {LEG_COUNT} leg lengths, got {len(leg_lengths_m)}")
    mean_length_m = math.fsum(leg_lengths_m) / LEG_COUNT
    span_m = geometry.leg_horizontal_span_m
    if not mean_length_m >= span_m:
        raise GeometryError(
            f"{geometry.name}: mean leg length {mean_length_m!r} m is shorter than the legs' horizontal "
            f"span {span_m:.4f} m, so no pure-heave pose has it"
        )
    return math.sqrt(mean_length_m * mean_length_m - span_m * span_m) - geometry.neutral_height_m


def _lengths_and_jacobian(geometry: StewartGeometry, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Leg lengths at pose vector q and d(lengths)/dq (6x6), q in DOF_NAMES order."""
    x, y, z, roll, pitch, yaw = q
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    drx = np.array([[0.0, 0.0, 0.0], [0.0, -sr, -cr], [0.0, cr, -sr]])
    dry = np.array([[-sp, 0.0, cp], [0.0, 0.0, 0.0], [-cp, 0.0, -sp]])
    drz = np.array([[-sy, -cy, 0.0], [cy, -sy, 0.0], [0.0, 0.0, 0.0]])
    rotation = rz @ ry @ rx
    anchors_p = np.asarray(geometry.platform_anchors_m).T  # 3x6
    legs = rotation @ anchors_p + np.array([[x], [y], [geometry.neutral_height_m + z]]) - np.asarray(
        geometry.base_anchors_m
    ).T
    lengths = np.linalg.norm(legs, axis=0)
    units = legs / lengths  # 3x6 unit leg vectors
    jacobian = np.empty((LEG_COUNT, 6))
    jacobian[:, 0:3] = units.T
    for column, d_rotation in ((3, rz @ ry @ drx), (4, rz @ dry @ rx), (5, drz @ ry @ rx)):
        jacobian[:, column] = np.einsum("ij,ij->j", units, d_rotation @ anchors_p)
    return lengths, jacobian


def forward_kinematics(
    geometry: StewartGeometry,
    leg_lengths_m: Sequence[float],
    guess: Pose = Pose(),
    *,
    tolerance_m: float = 1e-9,
    max_iterations: int = 50,
) -> Pose:
    """The pose whose legs have ``leg_lengths_m`` (Newton's method from ``guess``).

    Converges when every leg's length at the returned pose is within ``tolerance_m`` of its
    target; raises ``ForwardKinematicsError`` otherwise. Several poses can share six leg
    lengths: the one found is the one Newton reaches from ``guess`` (pass the previous pose).
    """
    if len(leg_lengths_m) != LEG_COUNT:
        raise ForwardKinematicsError(f"expected {LEG_COUNT} leg lengths, got {len(leg_lengths_m)}")
    target = np.asarray(leg_lengths_m, dtype=float)
    if not np.all(np.isfinite(target) & (target > 0.0)):
        raise ForwardKinematicsError(f"leg lengths must be finite and > 0, got {tuple(target.tolist())}")
    q = np.asarray(guess.as_tuple(), dtype=float)
    worst_m = math.inf
    for _ in range(max_iterations):
        lengths, jacobian = _lengths_and_jacobian(geometry, q)
        residual = lengths - target
        previous_worst_m, worst_m = worst_m, float(np.max(np.abs(residual)))
        # Stop once converged and one more step no longer helps (Newton is quadratic here).
        if worst_m <= tolerance_m and worst_m >= 0.5 * previous_worst_m:
            break
        try:
            q = q - np.linalg.solve(jacobian, residual)
        except np.linalg.LinAlgError as exc:
            raise ForwardKinematicsError(
                f"{geometry.name}: singular Jacobian at pose {Pose.from_tuple(q.tolist())}"
            ) from exc
    lengths, _ = _lengths_and_jacobian(geometry, q)
    worst_m = float(np.max(np.abs(lengths - target)))
    if not worst_m <= tolerance_m:
        raise ForwardKinematicsError(
            f"{geometry.name}: forward kinematics did not converge to {tolerance_m} m in {max_iterations} "
            f"iterations (worst leg off by {worst_m:.3e} m) for leg lengths {tuple(target.tolist())}"
        )
    return Pose.from_tuple(q.tolist())


@dataclass(frozen=True)
class StrokeViolation:
    """One leg outside its usable stroke."""

    leg_index: int  # 0-based, the order of ``leg_lengths``
    length_m: float
    bound: Literal["min", "max"]  # which end of the stroke it passed
    limit_m: float  # leg_min_m or leg_max_m
    excess_m: float  # how far beyond the limit, > 0 (inf when the length is not finite)


def stroke_violations(geometry: StewartGeometry, lengths_m: Sequence[float]) -> tuple[StrokeViolation, ...]:
    """Every leg outside [leg_min_m, leg_max_m], in leg order; empty when all are inside."""
    if len(lengths_m) != LEG_COUNT:
        raise GeometryError(f"expected {LEG_COUNT} leg lengths, got {len(lengths_m)}")
    violations = []
    for index, length_m in enumerate(lengths_m):
        if not math.isfinite(length_m):
            # A NaN compares false with everything: name it, never let it pass as inside.
            violations.append(StrokeViolation(index, length_m, "max", geometry.leg_max_m, math.inf))
        elif length_m > geometry.leg_max_m:
            violations.append(StrokeViolation(index, length_m, "max", geometry.leg_max_m, length_m - geometry.leg_max_m))
        elif length_m < geometry.leg_min_m:
            violations.append(StrokeViolation(index, length_m, "min", geometry.leg_min_m, geometry.leg_min_m - length_m))
    return tuple(violations)
