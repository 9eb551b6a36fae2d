"""The controller's cylinder-friction feed-forward (crane_controller.actuator, controller.step_on)."""
from __future__ import annotations

import dataclasses

import pytest

import crane_controller as cc
from crane_controller.actuator import (
    friction_compression_velocity,
    friction_force,
    valve_feedforward,
)
from crane_controller.cylinders import cylinder_extensions
from hil.scenario.build import build
from hil.scenario.schema import load_scenario


def _run(friction_compensation: bool, periods: int = 80):
    """The shipped paper-b controller stepped from its start pose through the first 0.4 s of the move."""
    setup = build(load_scenario("paper-b", ["plant.sensor_noise=false"]))
    params = dataclasses.replace(setup.controller, friction_compensation=friction_compensation)
    des = cc.design(params)
    state = cc.set_move(cc.initial_state(setup.move.start_m), setup.move)
    q = setup.initial_q[:3]
    out = []
    for k in range(periods):
        t = setup.scenario.task.move_start_s - 0.05 + k * des.dt_s
        inp = cc.ControllerInputs(t, k, (q[0], q[1]), q[2], 0.0, (0.0, 9.81), (80e5, 70e5, 60e5), 0.0, 0.0, 0.0)
        previous = state
        state, o = cc.step(des, state, inp)
        out.append((previous, state, o, q))
    return des, out


def test_the_command_is_the_valve_law_at_the_commanded_velocity_plus_the_compression_oil():
    """With the plant's inputs held, both runs command the same cylinder velocities v (the feed-forward
    feeds nothing back): the bare command is (19) at v, the compensated one (19) at v + the oil for the
    change of the nominal friction F(v), which the state carries from period to period."""
    # 70 periods: with the plant held, the PID's integral saturates a spool after ~0.39 s, and the
    # scaling that follows is no longer the same in both runs.
    des, steps = _run(True, periods=70)
    hyd, geom, dt = des.params.model.hydraulics, des.params.model.geometry, des.dt_s
    _, bare = _run(False, periods=70)
    changed = 0
    for (previous, state, o, q), (_, _, o_bare, _) in zip(steps, bare):
        assert o.valve_scale == o_bare.valve_scale == 1.0
        ext = cylinder_extensions(geom, q)
        for i in range(3):
            pressure = 80e5 - 10e5 * i
            v = _velocity_of(hyd, i, o_bare.u[i], pressure)
            assert state.friction_N[i] == pytest.approx(friction_force(hyd, i, v), rel=1e-9, abs=1e-9)
            extra = (friction_compression_velocity(hyd, i, ext[i], state.friction_N[i] - previous.friction_N[i], dt)
                     if previous.started else 0.0)
            assert o.u[i] == pytest.approx(valve_feedforward(hyd, i, v + extra, pressure), rel=1e-9, abs=1e-12)
            changed += abs(o.u[i] - o_bare.u[i]) > 1e-6
    assert changed > 0  # the start ramp moves the commanded velocities through the friction band


def _velocity_of(hyd, i, spool, pressure):
    """The cylinder velocity whose feed-forward (19) is `spool` at `pressure` (it is linear in v)."""
    unit = valve_feedforward(hyd, i, 1.0 if spool >= 0.0 else -1.0, pressure)
    return abs(spool / unit) * (1.0 if spool >= 0.0 else -1.0)


def test_off_the_controller_keeps_no_friction_state():
    _, steps = _run(False, periods=5)
    assert all(state.friction_N == (0.0, 0.0, 0.0) for _, state, _, _ in steps)
