"""A sensor preset's timing on the control grid (the MRU's, the relative-position sensor's).

A simulated sensor is read once per control period, so its output period and its latency must be whole
periods; the rig file names a preset's table with underscores where the scenario's name has hyphens.
"""
from __future__ import annotations


class SensorTimingError(ValueError):
    """A preset's timing the control grid cannot play; args = (rig file key, detail)."""


def preset_key(preset: str) -> str:
    """The rig file's table of a preset ("mid-grade" -> "mid_grade")."""
    return preset.replace("-", "_")


def whole_periods(value_s: float, control_dt_s: float, key: str, sensor: str) -> int:
    """`value_s` in control periods; SensorTimingError naming `key` when it is not a whole number of them."""
    n = round(value_s / control_dt_s)
    if abs(n * control_dt_s - value_s) > 1e-9:
        raise SensorTimingError(key, f"{value_s} s is not a whole number of control periods ({control_dt_s} s): "
                                     f"the {sensor} is read once per control period")
    return int(n)


def output_every(value_s: float, control_dt_s: float, key: str, sensor: str) -> int:
    """The output period in control periods, at least one."""
    every = whole_periods(value_s, control_dt_s, key, sensor)
    if every < 1:
        raise SensorTimingError(key, "must be at least one control period")
    return every
