"""The crane controller compiled by numba from its own source (for the compiled `hil sim` loop).

crane_controller stays plain Python (no numba in the control library): here its pure functions are
registered as numba-jitable as they are, so `crane_controller.controller.step_on` compiles with
every function it calls, and its frozen dataclasses (design, parameters, nominal model) are mirrored
as NamedTuples with the same attribute names (properties evaluated once), which numba can read.
Same source, same IEEE operations in the same order: the compiled step gives the Python step's
numbers (tests/test_sim_compiled.py checks whole sessions bit for bit).
"""
from __future__ import annotations

import dataclasses
from collections import namedtuple

from numba.extending import register_jitable

import crane_controller as cc
from crane_controller import (
    actuator,
    controller,
    cylinders,
    estimator,
    kinematics,
    model,
    redundancy,
    swing,
)

# Every crane_controller function step_on reaches (numba resolves them through the callers' globals).
JITABLE = (
    controller.step_on, estimator.estimate_step, estimator._pivot_factor, swing.swing_step,
    kinematics.tool_point, kinematics.jacobian, kinematics.tool_velocity,
    redundancy.null_space_velocity, redundancy.joint_limit_gradient, redundancy._limit_gradient,
    redundancy.weighted_solve, actuator.pid_reset, actuator.pid_correction, actuator.valve_feedforward,
    actuator.friction_compression_velocity, actuator.friction_force, cylinders.cylinder_arms, cylinders.moment_arm,
    cylinders.cylinder_extensions, cylinders.cylinder_length,
)
for _fn in JITABLE:
    register_jitable(_fn)

# The dataclasses step_on reads, mirrored; module-level classes so numba's cache can pickle their types.
_MIRRORED = (cc.ControllerDesign, cc.ControllerParams, model.NominalModel, model.CraneGeometry,
             model.RevoluteCylinderMount, model.PayloadModel, model.HydraulicModel)


def _mirror_fields(cls) -> tuple[str, ...]:
    props = tuple(name for name, v in vars(cls).items() if isinstance(v, property))
    return tuple(f.name for f in dataclasses.fields(cls)) + props


MIRRORS = {}
for _cls in _MIRRORED:
    _nt = namedtuple(f"Compiled{_cls.__name__}", _mirror_fields(_cls))
    _nt.__module__ = __name__
    globals()[_nt.__name__] = _nt
    MIRRORS[_cls] = _nt


def mirror(obj):
    """obj with every mirrored dataclass inside it as its NamedTuple (other values as they are)."""
    cls = type(obj)
    if cls in MIRRORS:
        values = [mirror(getattr(obj, name)) for name in MIRRORS[cls]._fields]
        if cls is cc.ControllerDesign:
            # numba types both swing forms' branches: the paper's 2 gains padded to the 4 that lqr4 indexes.
            i = MIRRORS[cls]._fields.index("swing_gain")
            values[i] = tuple(float(g) for g in values[i]) + (0.0,) * (4 - len(values[i]))
        return MIRRORS[cls](*values)
    if isinstance(obj, tuple) and not hasattr(obj, "_fields"):
        return tuple(mirror(v) for v in obj)
    return obj


def compiled_state(state: cc.ControllerState) -> cc.ControllerState:
    """state with its move dropped: step_on carries it through untouched, so None types as a constant."""
    return state._replace(move=None)
