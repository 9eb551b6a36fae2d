"""Is a global tool-point target reachable? The check behind `hil setpoint` (pure, no Zenoh).

A global target X = (x1, x2) is reached in the local frame at X - [0, heave], for every heave
the session's profile produces; the crane reaches a local point if some telescope length q3 in
[q3_min, q3_max] gives joints (elbow down, q2 > 0, as the start pose) inside the joint limits.
The refusal names the point and the limit that stops it.
"""
from __future__ import annotations

import math
from typing import Sequence

Q3_SAMPLES = 26  # telescope lengths tried, q3_min..q3_max
HEAVE_SAMPLES = 5  # heaves tried, min..max of the profile


def joints_for(l1_m: float, l2_m: float, point_m: tuple[float, float], q3_m: float) -> tuple[float, float, float] | None:
    """q1, q2 (rad), q3 (m) putting the tool at a local point, or None if out of reach at this q3."""
    reach = l2_m + q3_m
    c2 = (point_m[0] ** 2 + point_m[1] ** 2 - l1_m * l1_m - reach * reach) / (2.0 * l1_m * reach)
    if not -1.0 <= c2 <= 1.0:
        return None
    q2 = math.acos(c2)
    q1 = math.atan2(point_m[1], point_m[0]) + math.atan2(reach * math.sin(q2), l1_m + reach * math.cos(q2))
    return (q1, q2, q3_m)


def why_unreachable_local(l1_m: float, l2_m: float, q_min: Sequence[float], q_max: Sequence[float],
                          point_m: tuple[float, float]) -> str:
    """"" if the local point is reachable, else why (reach or the joint limit that is violated)."""
    distance = math.hypot(*point_m)
    far = l1_m + l2_m + q_max[2]
    if distance > far:
        return f"{distance:.3f} m from joint 1, beyond the reach L1 + L2 + q3_max = {far:.3f} m"
    worst = ""
    for i in range(Q3_SAMPLES):
        q3 = q_min[2] + (q_max[2] - q_min[2]) * i / (Q3_SAMPLES - 1)
        q = joints_for(l1_m, l2_m, point_m, q3)
        if q is None:
            continue
        for j, (name, unit) in enumerate((("q1", "deg"), ("q2", "deg"))):
            if not q_min[j] <= q[j] <= q_max[j]:
                worst = worst or (f"needs {name} = {math.degrees(q[j]):.1f} {unit} (with q3 = {q3:.2f} m), outside the "
                                  f"joint limit [{math.degrees(q_min[j]):.1f}, {math.degrees(q_max[j]):.1f}] {unit}")
                break
        else:
            return ""
    return worst or f"{distance:.3f} m from joint 1: no telescope length in [{q_min[2]}, {q_max[2]}] m reaches it"


def why_unreachable(l1_m: float, l2_m: float, q_min: Sequence[float], q_max: Sequence[float],
                    target_global_m: tuple[float, float], heave_range_m: tuple[float, float]) -> str:
    """"" if the global target is reachable at every heave in `heave_range_m`, else why."""
    x1, x2 = target_global_m
    if not (math.isfinite(x1) and math.isfinite(x2)):
        return f"setpoint [{x1}, {x2}] m is not finite"
    lo, hi = heave_range_m
    for i in range(HEAVE_SAMPLES):
        heave = lo + (hi - lo) * i / (HEAVE_SAMPLES - 1)
        why = why_unreachable_local(l1_m, l2_m, q_min, q_max, (x1, x2 - heave))
        if why:
            at = f" at heave {heave:+.3f} m (local [{x1:.3f}, {x2 - heave:.3f}] m)" if hi > lo else ""
            return f"setpoint [{x1:.3f}, {x2:.3f}] m is unreachable{at}: {why}"
    return ""


def heave_range(profile, duration_s: float, rate_hz: float = 50.0) -> tuple[float, float]:
    """Smallest and largest heave of a profile over [0, duration_s] (sampled)."""
    n = max(2, int(duration_s * rate_hz) + 1)
    values = [profile.sample(duration_s * i / (n - 1)).heave_m for i in range(n)]
    return (min(values), max(values))
