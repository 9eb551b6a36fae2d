"""A full paper-c session through the MAVLink path (`hil run --backend mavlink`) against the rig emulator.

Beside the same real-time session on the simulated backend: their heave-compensation efficiencies
(hil.review.metrics, from the recordings) agree within 1 percentage point. Real processes, real pymavlink
over UDP on 127.0.0.1, real Zenoh; waits on the runner's exit and on recorded data, never on sleeps.
"""
from __future__ import annotations

import re

import numpy as np
import pytest
from test_realtime_support import (
    commands_delayed,
    not_armed_is_still,
    segments,
    sessions,  # noqa: F401  (fixture)
    unexplained_safe,
)

from hil.recording.reader import open_recording
from hil.review import metrics
from hil.review.series import load_session
from hil.scenario.build import build
from hil.scenario.schema import load_scenario
from hil.sim.session import period_of

pytestmark = pytest.mark.slow
DT = 0.005
# C metrics start at 10 s (after the ramp-in); 15 s leaves one full 5 s heave period to judge.
DURATION_S = 15.0
EFFICIENCY_TOLERANCE = 0.01  # 1 percentage point


def efficiency(path) -> float:
    series, scenario, _, _ = load_session(path)
    setup = build(load_scenario("paper-c", [f"duration_s={DURATION_S}"]))
    return metrics.compute(series, scenario, period_of(setup))["C_efficiency"]


def safe_entries(rec) -> list[str]:
    return [e.detail for e in rec.stream("hil/local/events") if e.source == "plant" and e.kind == "safe_entered"]


def unexplained_mavlink_safe(rec) -> list[str]:
    """SAFE entries a stall of the host does not explain (test_realtime_support.unexplained_safe, with the
    rig's clock): a stale command or a sensor timeout is explained when, within 50 ms before it, the adapter
    handled a rig sample more than a period late (plant/timing wake_late_s), the emulator itself woke
    half a period late (a FIFO process pinned to its CPU: only a stalled host delays it; seen as a gap in
    plant/measurement times) or a command took more than a period to reach the recorder (a stalled
    transport); any other reason (deadman, link) never is."""
    timing = rec.stream("hil/local/plant/timing")
    t_timing, late = np.asarray(timing["header.t"]), np.asarray(timing["wake_late_s"])
    t_rig = np.asarray(rec.stream("hil/local/plant/measurement")["header.t"])
    skipped_at = t_rig[1:][np.diff(t_rig) > 1.5 * DT]
    out = []
    for e in rec.stream("hil/local/events"):
        if e.source != "plant" or e.kind != "safe_entered":
            continue
        t0, t1 = e.header.t - 0.05, e.header.t
        stalled = (np.any(late[(t_timing > t0) & (t_timing <= t1)] > DT)
                   or np.any((skipped_at > t0) & (skipped_at <= t1)) or commands_delayed(rec, t0, t1, DT))
        if not (stalled and e.detail.startswith(("stale_command", "rig link sensor_timeout"))):
            out.append(e.detail)
    return out


def rig_still_when_not_armed(states, lag_samples: int = 2) -> None:
    """not_armed_is_still for the rig: it acts on the adapter's disarm when that arrives, a sample or two
    after the adapter's state changed, so each sample is judged once the adapter has been idle that long."""
    idle = np.asarray(list(states["arm_state"])) != "ARMED"
    settled = idle.copy()
    for lag in range(1, lag_samples + 1):
        settled[lag:] &= idle[:-lag]
    assert np.all(np.asarray(states["u_applied"])[settled] == 0.0)
    assert not np.any(np.asarray(states["load_holding_open"])[settled])


def check_stayed_armed(rec, label: str, still, unexplained) -> None:
    """Armed 0.1 s after t0 and ARMED to the end; SAFE only if the host stalled the loop (then skip)."""
    states = rec.stream("hil/local/plant/state")
    assert len(states) == int(round(DURATION_S / DT)), label
    still(states)
    assert not unexplained(rec), (label, unexplained(rec))
    runs = segments(list(states["arm_state"]))
    assert runs[0][0] == "DISARMED" and runs[1][0] == "ARMED" and states["header.t"][runs[1][1]] < 0.2, (label, runs)
    if len(runs) > 2:
        pytest.skip(f"{label}: the host stalled the loop (SAFE: {safe_entries(rec)}); no efficiency to compare")


def test_paper_c_through_mavlink_matches_the_simulated_backend(tmp_path, free_port, sessions):
    sim_path, mav_path = tmp_path / "sim.mcap", tmp_path / "mavlink.mcap"
    sim = sessions(free_port(), sim_path, duration_s=DURATION_S)
    assert sim.finish(120) == 0, "".join(sim.stdout) + sim.stderr
    mav = sessions(free_port(), mav_path, "--backend", "mavlink", duration_s=DURATION_S)
    code = mav.finish(120)
    out = "".join(mav.stdout)
    assert code == 0, out + mav.stderr
    assert re.search(r"started rig-emulator pid=\d+ rig udp:127\.0\.0\.1:\d+ platform udp:127\.0\.0\.1:\d+", out), out

    rec = open_recording(mav_path)
    # The hardware path really carried the session: every rig sample a measurement, commands answered them.
    meas = rec.stream("hil/local/plant/measurement")
    assert list(meas["header.seq"]) == list(range(int(round(DURATION_S / DT))))
    # TIMESYNC offset and round trip of both links are in the recording.
    clock = [e.detail for e in rec.stream("hil/local/events") if e.kind == "clock_offset"]
    rig_rtts = [float(m.group(1)) for d in clock if (m := re.search(r"^at session end: rig TIMESYNC: .* round trip "
                                                                    r"([0-9.]+) ms", d))]
    assert len(rig_rtts) == 1 and 0 < rig_rtts[0] < 50, clock
    assert any("platform TIMESYNC" in d for d in clock), clock
    # The Stewart controller (the emulator) held the generator's setpoints: its reported heave follows the reference.
    ref, actual = rec.stream("hil/local/platform/state"), rec.stream("hil/local/platform/actual")
    assert len(actual) > 0.9 * DURATION_S / DT
    ref_heave = np.interp(actual["header.t"], ref["header.t"], ref["heave"])
    # At its reported time (TIMESYNC) the pose matches the reference to ~10 um on an idle host; a stalled
    # generator leaves the platform on its last setpoint for the stall, and a loaded host shifts the reported
    # times (with one busy process: median 4.4 mm, 95th percentile 12 mm, i.e. ~20 ms at 0.19 m/s). A frame
    # error (NED's sign, a wrong axis) is ~0.1 m on most samples and turns the correlation negative or to zero.
    heave = np.asarray(actual["heave"])
    assert np.median(np.abs(heave - ref_heave)) < 0.02
    assert np.corrcoef(heave, ref_heave)[0, 1] > 0.95
    assert np.max(np.abs(actual["heave"])) > 0.14  # the 0.15 m heave really moved the platform

    # What is left is the loop's timing, the host's as much as ours: benchmarks.armed_beside_load measures it.
    timing = rec.stream("hil/local/plant/timing")
    missed = float(np.mean(np.asarray(timing["deadline_missed"])))
    if missed >= 0.05:
        pytest.skip(f"mavlink backend: the path, the clocks and the platform checked; the host delayed the loop "
                    f"({100 * missed:.1f} % of deadlines missed), so no efficiency to compare")
    check_stayed_armed(open_recording(sim_path), "simulated backend", not_armed_is_still, unexplained_safe)
    check_stayed_armed(rec, "MAVLink backend", rig_still_when_not_armed, unexplained_mavlink_safe)
    eff_sim, eff_mav = efficiency(sim_path), efficiency(mav_path)
    print(f"paper-c {DURATION_S:g} s real time: C_efficiency MAVLink {eff_mav:.4%}, simulated {eff_sim:.4%}, "
          f"difference {(eff_mav - eff_sim) * 100:+.3f} percentage points")
    assert eff_sim > 0.95
    assert abs(eff_mav - eff_sim) < EFFICIENCY_TOLERANCE
