"""The issue's targets on the shipped scenarios, sensor noise on, default swing damping.

These run whole scenarios (a few seconds in all): a regression guard for the control design.
B's swing reduction (>= 50 % below paper-b-off, which differs only in its swing damping) is asserted on
noise seeds 1-4 (50.2 / 50.2 / 50.6 / 50.2 %, docs/results.md).
"""
from __future__ import annotations

import pytest

from hil.scenario.schema import load_scenario
from hil.sim.session import simulate


@pytest.fixture(scope="module")
def m():
    names = ("paper-a", "paper-a-off", "paper-b", "paper-b-off", "paper-c", "paper-c-off")
    return {name: simulate(load_scenario(name), None).metrics for name in names}


def test_a_settles_within_three_periods_and_five_times_sooner_than_off(m):
    on, off = m["paper-a"], m["paper-a-off"]
    assert on["A_settle_periods"] <= 3.0
    assert off["A_settle_time_s"] is not None and off["A_settle_time_s"] >= 5.0 * on["A_settle_time_s"]


def test_b_stays_on_the_line_and_residual_swing_dies(m):
    on, off = m["paper-b"], m["paper-b-off"]
    assert on["B_line_deviation_max_m"] <= 0.010
    assert on["B_residual_swing_deg"] < 0.5
    assert on["B_swing_peak_during_move_deg"] <= 0.5 * off["B_swing_peak_during_move_deg"]  # the target


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_b_stays_on_the_line_and_halves_the_swing_on_every_noise_seed(seed):
    """Seed 1 left the line by 10.2 mm when the observer learnt the IMU's biases only slowly before the move."""
    on = simulate(load_scenario("paper-b", [f"seed={seed}"]), None).metrics
    off = simulate(load_scenario("paper-b-off", [f"seed={seed}"]), None).metrics
    assert on["B_line_deviation_max_m"] <= 0.010
    assert on["B_residual_swing_deg"] < 0.5
    # Seeds 1 and 3 fell short (49.4, 49.9 %) until the observer aligned before it drove the damping.
    assert on["B_swing_peak_during_move_deg"] <= 0.5 * off["B_swing_peak_during_move_deg"]


def test_b_friction_feed_forward_lowers_the_swing_on_every_noise_seed():
    for seed in (1, 2, 3, 4):
        on = simulate(load_scenario("paper-b", [f"seed={seed}"]), None).metrics
        bare_scenario = load_scenario("paper-b", [f"seed={seed}", "controller.friction_compensation=false"])
        bare = simulate(bare_scenario, None).metrics
        assert on["B_swing_peak_during_move_deg"] < bare["B_swing_peak_during_move_deg"]


def test_c_compensates_heave_and_keeps_the_payload_still(m):
    on = m["paper-c"]
    assert on["C_efficiency"] >= 0.98
    assert on["C_q4_peak_deg"] < 0.5


def test_paper_form_leaves_a_lasting_tool_offset_our_form_does_not():
    paper = simulate(load_scenario("paper-a", ["controller.swing_damping='paper'"]), None).metrics
    ours = simulate(load_scenario("paper-a"), None).metrics
    assert paper["lasting_tool_offset_m"] > 0.05  # about ten centimetres, as docs/architecture.md predicts
    assert ours["lasting_tool_offset_m"] < 0.01
