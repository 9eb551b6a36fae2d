"""`hil replay`: republish a recording on Zenoh verbatim, and the controller regression re-run."""
from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

os.environ["RERUN_ANALYTICS"] = "0"

from hil.cli import main as cli  # noqa: E402
from hil.playback.replay import ReplayError, remap_topic, replay_controller, republish  # noqa: E402
from hil.recording.reader import open_recording  # noqa: E402
from hil.scenario.schema import load_scenario  # noqa: E402
from hil.sim.session import simulate  # noqa: E402
from hil.transport.config import ZenohEndpoints  # noqa: E402
from hil.transport.node import Node  # noqa: E402
from hil.transport.router import RouterProcess  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sim_recording(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("replay") / "paper-c.mcap"
    simulate(load_scenario("paper-c", ["duration_s=1.5", "platform.ramp_s=0.5"]), path)
    return path


@pytest.fixture(scope="module")
def router():
    with RouterProcess(["tcp/127.0.0.1:0"]) as r:
        yield r.endpoints[0]


class Collector:
    """A subscriber on hil/<session>/** that keeps (key, payload) and signals at `expected`."""

    def __init__(self, endpoint: str, session: str, expected: int):
        self.items: list[tuple[str, bytes]] = []
        self.expected = expected
        self.done = threading.Event()
        self.node = Node(session, "probe", ZenohEndpoints(mode="client", connect=(endpoint,))).open()
        self.node.subscribe(f"hil/{session}/**", self._on)

    def _on(self, r) -> None:
        if r.key.endswith("/@live") or "/@" in r.key:
            return
        self.items.append((r.key, r.payload))
        if len(self.items) >= self.expected:
            self.done.set()

    def close(self) -> None:
        self.node.close()


def _recorded(path: Path, session_from: str, session_to: str) -> list[tuple[str, bytes]]:
    return [(remap_topic(m.topic, session_from, session_to), m.data) for m in open_recording(path).raw_messages()]


# -- controller regression ------------------------------------------------------------------------
def test_an_unchanged_controller_replays_a_sim_recording_exactly(sim_recording):
    result = replay_controller(sim_recording)
    assert result.compared == result.replayed == 300
    assert result.max_abs == 0.0
    assert result.integrator_resets == 1  # the first ARMED measurement, as the service does
    assert cli.main(["replay", str(sim_recording), "--controller", "--quiet"]) == 0


def test_measurements_recovered_late_are_replayed_in_the_order_they_were_published(sim_recording, tmp_path):
    from test_review import with_late_arrivals

    late = tmp_path / "late.mcap"
    assert with_late_arrivals(sim_recording, late, 37) > 10
    result = replay_controller(late)
    assert result.compared == result.replayed == 300 and result.max_abs == 0.0


def test_a_changed_gain_is_detected_with_exit_status_1(sim_recording, capsys):
    result = replay_controller(sim_recording, ["controller.kp_per_s=6"])
    assert result.max_abs > 1e-6
    worst = max(result.per_valve, key=lambda d: d.max_abs)
    assert 0.0 <= worst.t_s <= 1.5 and worst.measurement_seq >= 0
    capsys.readouterr()
    assert cli.main(["replay", str(sim_recording), "--controller", "--set", "controller.kp_per_s=6", "--quiet"]) == 1
    out = capsys.readouterr().out
    assert "EXCEEDS the tolerance 1e-09" in out and "u1: max |du|" in out
    # a tolerance above the difference passes
    assert cli.main(["replay", str(sim_recording), "--controller", "--set", "controller.kp_per_s=6", "--quiet",
                     "--tolerance", "1"]) == 0


def test_replay_errors_are_clear(tmp_path, sim_recording, capsys):
    not_mcap = tmp_path / "x.mcap"
    not_mcap.write_bytes(b"hello world, not an mcap")
    with pytest.raises(ReplayError, match="not an MCAP file"):
        replay_controller(not_mcap)
    assert cli.main(["replay", str(not_mcap), "--controller"]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    assert cli.main(["replay", str(sim_recording), "--set", "controller.kp_per_s=6"]) == 2
    assert "--controller only" in capsys.readouterr().err


def test_remap_topic():
    assert remap_topic("hil/local/plant/state", "local", "other") == "hil/other/plant/state"
    assert remap_topic("hil/local/plant/state", "local", None) == "hil/local/plant/state"
    assert remap_topic("elsewhere/x", "local", "other") == "elsewhere/x"


# -- republish over Zenoh ----------------------------------------------------------------------------
def test_hil_replay_republishes_every_message_in_order_with_identical_bytes(sim_recording, router):
    expected = _recorded(sim_recording, "local", "replayed")
    probe = Collector(router, "replayed", len(expected))
    try:
        proc = subprocess.run([sys.executable, "-m", "hil.cli.main", "replay", str(sim_recording), "--speed", "0",
                               "--session", "replayed", "--connect", router, "--quiet"],
                              cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        assert f"replayed {len(expected)} messages" in proc.stdout
        assert probe.done.wait(20.0), f"received {len(probe.items)} of {len(expected)}"
    finally:
        probe.close()
    assert len(probe.items) == len(expected)
    assert probe.items == expected  # same keys (remapped), same order, same bytes


def test_replay_is_paced_by_log_time_over_speed(sim_recording, router):
    expected = _recorded(sim_recording, "local", "local")
    probe = Collector(router, "local", len(expected))
    lines: list[str] = []
    try:
        result = republish(sim_recording, ZenohEndpoints(mode="client", connect=(router,)), speed=5.0,
                           progress=lines.append)
        assert probe.done.wait(20.0)
    finally:
        probe.close()
    assert result.messages == len(expected)
    assert result.recorded_s == pytest.approx(1.5 - 0.005, abs=1e-6)
    assert result.wall_s >= result.recorded_s / 5.0  # never ahead of the recorded pace
    assert probe.items == expected
    assert lines and f"{len(expected)}/{len(expected)} messages" in lines[-1]


def test_controller_replay_applies_a_scenarios_timed_setpoint_events(tmp_path, capsys):
    """paper-c-sea-change moves the tool-point target at 20 s by a scenario event: the replay applies it at its
    tick (hil.scenario.events), as services/controller.py and hil sim do, so the re-run controller matches exactly."""
    path = tmp_path / "sea-change.mcap"
    assert cli.main(["sim", "paper-c-sea-change", "--out", str(path)]) == 0
    result = replay_controller(path)
    assert result.compared == result.replayed == 8000
    assert result.setpoints == 1
    assert result.max_abs < 1e-12
    capsys.readouterr()
    assert cli.main(["replay", str(path), "--controller", "--quiet"]) == 0


def test_controller_replay_of_a_pitching_surging_deck_matches_the_recorded_commands(tmp_path):
    """On paper-c-pitch-surge the controller maps the held point through the deck's surge, pitch and their rates:
    the replay feeds it the recorded platform/state's pose, rates and accelerations as services/controller.py does
    (hil.sim.loop.deck_feed_of_message), so the re-run controller gives the recorded commands exactly."""
    path = tmp_path / "pitch-surge.mcap"
    simulate(load_scenario("paper-c-pitch-surge", ["duration_s=2.0", "platform.spec.ramp_s=1.0"]), path)
    result = replay_controller(path)
    assert result.compared == result.replayed == 400
    assert result.max_abs == 0.0
    pitch_rad = [m.orientation_rpy[1] for m in open_recording(path).stream("hil/local/platform/state").messages]
    surge_m = [m.position[0] for m in open_recording(path).stream("hil/local/platform/state").messages]
    assert max(map(abs, pitch_rad)) > 0.01 and max(map(abs, surge_m)) > 0.01  # the deck did pitch and surge


def test_controller_replay_of_a_deck_read_from_the_mru_matches_the_recorded_commands(tmp_path):
    """platform.motion_source = "mru": the controller took the deck from the recorded MRU readings (plant/measurement),
    not from the platform's legs; the replay gives it the same readings, so the re-run controller's commands equal
    the recorded ones exactly."""
    path = tmp_path / "mru.mcap"
    simulate(load_scenario("paper-c-pitch-mru-high-grade", ["duration_s=2.0", "platform.spec.ramp_s=1.0"]), path)
    readings = [tuple(m.mru) for m in open_recording(path).stream("hil/local/plant/measurement").messages]
    assert readings and all(len(r) == 6 for r in readings) and len(set(readings)) > 100  # the readings moved
    result = replay_controller(path)
    assert result.compared == result.replayed == 400
    assert result.max_abs == 0.0
    # and it does read them: taking the deck from the legs instead gives other commands
    assert replay_controller(path, ['platform.motion_source="legs"']).max_abs > 1e-9
