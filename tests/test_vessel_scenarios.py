"""The shipped vessel-motion scenarios (issue 15, item 9): a ship's surge, heave and pitch in head and bow seas,
compensated from the leg feedback with sensor noise on and the 10 % plant/model mismatch kept."""
from __future__ import annotations


import pytest

from hil.scenario.profile_files import load_profile_file
from hil.scenario.schema import load_scenario
from hil.sim.session import simulate


@pytest.mark.parametrize(("scenario", "profile"), [("vessel-head", "vessel-1to10-hs2.5-tp8-head"),
                                                   ("vessel-bow", "vessel-1to10-hs2.5-tp8-bow")])
def test_the_vessel_scenarios_play_the_shipped_vessel_profiles(scenario, profile):
    """Each scenario inlines its profile file's table (the schema takes a profile only inline): kept equal here."""
    sc = load_scenario(scenario).scenario
    spec, _ = load_profile_file(profile)
    assert sc.platform.spec == spec
    assert sc.plant.sensor_noise and sc.plant.valve_flow_scale == 1.1 and sc.plant.payload_mass_scale == 1.1


@pytest.mark.parametrize("scenario", ["vessel-head", "vessel-bow"])
def test_a_ship_in_head_and_bow_seas_is_compensated_to_98_percent_from_the_leg_feedback(scenario):
    """20 s of the scenario (10 s measured after the 10 s C leaves out; 60 s on seeds 1-4 give 99.1-99.3 %,
    docs/results.md): motion-compensation efficiency >= 98 % and the payload swing <= 0.5 deg RMS."""
    m = simulate(load_scenario(scenario, ["seed=1", "duration_s=20"]), None).metrics
    assert m["C_motion_deviation_horizontal_rms_m"] > 0.005 and m["C_motion_deviation_vertical_rms_m"] > 0.01
    assert m["C_motion_efficiency"] >= 0.98
    assert m["C_q4_rms_deg"] <= 0.5
    assert m["valve_saturated_fraction"] == 0.0
