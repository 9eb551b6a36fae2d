"""The shipped Foxglove layout: generated from hil.review.foxglove_layout, and every topic and
field it plots exists in a real recording."""
from __future__ import annotations

import json
import re

import pytest

from hil.review import open_session
from hil.review.foxglove_layout import SHIPPED, build_layout, layout_json
from hil.scenario.schema import load_scenario
from hil.sim.session import simulate


def _leaves(node):
    if isinstance(node, str):
        yield node
    else:
        yield from _leaves(node["first"])
        yield from _leaves(node["second"])


def test_shipped_layout_is_the_generated_one():
    assert SHIPPED.read_text() == layout_json(), "regenerate: python -m hil.review.foxglove_layout --out " + str(SHIPPED)
    layout = json.loads(SHIPPED.read_text())
    assert set(_leaves(layout["layout"])) == set(layout["configById"])
    kinds = {panel.split("!")[0] for panel in layout["configById"]}
    assert {"3D", "Plot", "Table", "RosOut"} <= kinds


def test_every_plotted_path_and_3d_topic_is_in_a_recording(tmp_path):
    path = tmp_path / "c.mcap"
    simulate(load_scenario("paper-c", ["duration_s=0.2"]), path)
    session = open_session(path)
    layout = build_layout(session.session_name)
    config = layout["configById"]
    for topic in config["3D!rig"]["topics"]:
        assert topic in session.recording.topics
    schemas = {info.topic: info.schema_name for info in session.recording.channels.values()}
    assert schemas[f"hil/{session.session_name}/viz/crane"] == "foxglove.SceneUpdate"
    assert schemas[f"hil/{session.session_name}/viz/platform"] == "foxglove.FrameTransform"
    assert config["Table!events"]["topicPath"] in session.recording.topics
    paths = [p["value"] for key, panel in config.items() if key.startswith("Plot!") for p in panel["paths"]]
    assert paths
    for value in paths:
        match = re.fullmatch(r"([a-z0-9_/]+)\.([a-z0-9_]+)(?:\[(\d+)\])?", value)
        assert match, value
        topic, field, index = match.groups()
        column = session.streams[topic][field]
        if index is None:
            assert column.ndim == 1, value
        else:
            assert column.ndim == 2 and int(index) < column.shape[1], value


@pytest.mark.parametrize("session", ["local", "lab1"])
def test_layout_follows_the_session_name(session):
    text = json.dumps(build_layout(session))
    assert f"hil/{session}/plant/state" in text and ("hil/local/" in text) == (session == "local")


def test_the_live_layout_is_shipped_and_reads_only_channels_the_bridge_serves():
    import re

    from hil.playback.foxglove_bridge import bridged_channels
    from hil.review.foxglove_layout import SHIPPED_LIVE

    assert SHIPPED_LIVE.read_text() == layout_json(live=True), \
        "regenerate: python -m hil.review.foxglove_layout --live --out " + str(SHIPPED_LIVE)
    config = json.loads(SHIPPED_LIVE.read_text())["configById"]
    served = {c.topic for c in bridged_channels("local")}
    used = set(config["3D!rig"]["topics"]) | {config["Table!events"]["topicPath"], config["RosOut!log"]["topicToRender"]}
    used |= {re.match(r"(hil/[^.]+)\.", p["value"]).group(1) for panel in config.values() for p in panel.get("paths", [])}
    assert used <= served, sorted(used - served)
    assert all(panel["followingViewWidth"] > 0 for panel in config.values() if "paths" in panel)


def test_the_bridge_offers_no_control_stream_but_through_its_tap():
    from hil.playback.foxglove_bridge import bridged_channels
    from hil.transport import keys

    channels = {c.topic: c for c in bridged_channels("local")}
    assert "hil/local/lockstep/tick" not in channels  # a subscriber of the ticks would be one more receiver of each
    for name in ("controller/command", "plant/measurement", "platform/state"):
        assert channels[f"hil/local/{name}"].zenoh_keys == (keys.viz_tap_key(f"hil/local/{name}"),)
