"""`hil run --foxglove-port`: a lockstep session served over the Foxglove WebSocket protocol, read by an
independent client (tests/foxglove_client: @foxglove/ws-protocol and protobufjs, pinned by its
package-lock.json, installed by `npm ci` from .ci/run and ./dev test), checked against the session's recording.

Lockstep and `--foxglove-wait-s`: the first tick waits for the client's subscriptions, so the client sees
the session from its start and every value it decodes is the recorded one of the same seq.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest
from google.protobuf.json_format import MessageToDict

from hil.messages import message_class_by_name
from hil.playback.foxglove_bridge import URDF_URI, bridged_channels, scenario_urdf
from hil.session.run import FoxgloveServe, run_session
from tests.conftest import _free_loopback_port  # module-scoped: the fixture is per test

CLIENT_DIR = Path(__file__).resolve().parent / "foxglove_client"
SESSION = "local"
# viz/log first: the run starts on the client's first subscription, and the armed event comes at once
TOPICS = [f"hil/{SESSION}/{name}" for name in ("viz/log", "controller/command", "controller/status", "plant/state",
                                               "plant/measurement", "viz/crane", "viz/crane_tf", "viz/platform")]
DURATION_S = 2.0
TAP_SAMPLES = int(DURATION_S * 200) // 10  # 200 Hz streams, every 10th sample on their tap

pytestmark = pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed (apt-get install nodejs npm)")


def _recorded(path: Path) -> tuple[dict[str, bytes], dict[str, list[bytes]]]:
    """Schema data and message payloads per topic, read with the independent mcap reader."""
    from mcap.reader import make_reader

    schemas: dict[str, bytes] = {}
    payloads: dict[str, list[bytes]] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            schemas[channel.topic] = schema.data
            payloads.setdefault(channel.topic, []).append(message.data)
    return schemas, payloads


def _as_dict(cls, payload: bytes) -> dict:
    # the shape protobufjs' toObject gives (longs and enums as strings, every field present), through the
    # client's JSON: a NaN (the MRU's reading of a session without one) arrives as null
    return _nan_as_null(MessageToDict(cls.FromString(payload), preserving_proto_field_name=True,
                                      always_print_fields_with_no_presence=True))


def _nan_as_null(value):
    if isinstance(value, dict):
        return {k: _nan_as_null(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_nan_as_null(v) for v in value]
    return None if value == "NaN" else value


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    if not (CLIENT_DIR / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        pytest.fail(f"{CLIENT_DIR}/node_modules is missing: run `npm ci` there (./dev test and .ci/run do)")
    port = _free_loopback_port()
    out = tmp_path_factory.mktemp("foxglove") / "live.mcap"
    client = subprocess.Popen(["node", str(CLIENT_DIR / "client.js"), f"ws://127.0.0.1:{port}", ",".join(TOPICS), "120",
                               URDF_URI, "churn"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    result: dict = {}
    runner = threading.Thread(target=lambda: result.update(outcome=run_session(
        "paper-c", [f"duration_s={DURATION_S}"], out=out, verbose=False,
        foxglove=FoxgloveServe(port=port, wait_s=60.0))))
    runner.start()
    try:
        stdout, stderr = client.communicate(timeout=150)  # it ends when the bridge closes at the session's end
    finally:
        if client.poll() is None:
            client.kill()
        runner.join(150)
    outcome = result["outcome"]
    assert outcome.ticks_done == outcome.ticks_total == int(DURATION_S * 200), outcome.failures
    assert client.returncode == 0, stderr
    got = json.loads(stdout)
    assert got["churnCycles"] >= 1, stderr  # a second client came and went (every channel subscribed) all along
    return got, out


def _assert_tapped(topic: str, seqs: list[int], to_the_end: bool = True) -> None:
    """A tap's samples: every 10th from the first put after the publisher saw the bridge's subscriber (Zenoh's
    matching notice; the first tick waited for the client, the notice may still come a tick or so later),
    then every 10th to the session's end (to_the_end), nothing lost on loopback."""
    assert len(seqs) >= 5 and (not to_the_end or seqs[-1] >= 10 * TAP_SAMPLES - 10), (topic, seqs)
    assert seqs == list(range(seqs[0], seqs[-1] + 1, 10)), (topic, seqs)


def test_the_client_decodes_what_was_recorded_at_the_same_seq(served):
    got, mcap_path = served
    received = got["topics"]
    schemas, payloads = _recorded(mcap_path)
    for name in ("controller/command", "controller/status", "plant/state", "plant/measurement"):
        topic = f"hil/{SESSION}/{name}"
        got = received[topic]
        cls = message_class_by_name(got["schemaName"])
        recorded = {d["header"]["seq"]: d for d in (_as_dict(cls, p) for p in payloads[topic])}
        _assert_tapped(topic, [int(m["message"]["header"]["seq"]) for m in got["messages"]])
        for m in got["messages"]:
            assert m["message"] == recorded[m["message"]["header"]["seq"]], topic


def test_the_advertised_schemas_are_the_recordings(served):
    import base64

    received, mcap_path = served[0]["topics"], served[1]
    schemas, _ = _recorded(mcap_path)
    table = {c.topic: c for c in bridged_channels(SESSION)}
    for topic, got in received.items():
        assert got["encoding"] == "protobuf" and got["schemaEncoding"] == "protobuf"
        data = base64.b64decode(got["schema"])
        assert data == table[topic].schema_data
        if topic in schemas:  # viz/log is the bridge's own (events as foxglove.Log)
            assert data == schemas[topic], topic


def test_the_scene_and_the_events_arrive(served):
    received, mcap_path = served[0]["topics"], served[1]
    _, payloads = _recorded(mcap_path)
    crane = received[f"hil/{SESSION}/viz/crane"]["messages"]
    cls = message_class_by_name("foxglove.SceneUpdate")
    # the crane's polyline (base, elbow, tool, payload) of every scene the client got is one the recorder got
    # (timestamps compared apart: protobufjs gives {seconds, nanos} where the JSON mapping gives a string)
    def polyline(entity: dict) -> tuple:
        return tuple((p["x"], p["y"], p["z"]) for p in entity["lines"][0]["points"])

    recorded = {polyline(_as_dict(cls, p)["entities"][0]) for p in payloads[f"hil/{SESSION}/viz/crane"]}
    assert len(crane) >= TAP_SAMPLES // 2
    assert all(polyline(m["message"]["entities"][0]) in recorded for m in crane)
    logs = [m["message"] for m in received[f"hil/{SESSION}/viz/log"]["messages"]]
    event_cls = message_class_by_name("heave_hil.Event")
    events = [event_cls.FromString(p) for p in payloads[f"hil/{SESSION}/events"]]
    armed = [e for e in events if e.kind == "armed"]
    assert armed, [e.kind for e in events]
    assert any(log["name"] == armed[0].source and log["message"].startswith("armed") for log in logs), logs


def test_the_live_scene_is_stamped_with_the_log_time_it_is_sent_with(served):
    """viz/platform and viz/crane reach the client stamped with the log time the bridge sends them with, the time
    the client plays them at, as the recorder stamps them in the file (a lockstep session's clock is not the wall's)."""
    received = served[0]["topics"]

    def ns(ts: dict) -> int:
        return int(ts.get("seconds", 0)) * 1_000_000_000 + int(ts.get("nanos", 0))

    platform = received[f"hil/{SESSION}/viz/platform"]["messages"]
    crane = received[f"hil/{SESSION}/viz/crane"]["messages"]
    assert len(platform) >= TAP_SAMPLES // 2 and len(crane) >= TAP_SAMPLES // 2
    assert all(ns(m["message"]["timestamp"]) == int(m["log_time_ns"]) for m in platform)
    assert all(ns(m["message"]["entities"][0]["timestamp"]) == int(m["log_time_ns"]) for m in crane)


def test_the_recording_carries_the_crane_urdf(served):
    from mcap.reader import make_reader

    from hil.plant.params import REFERENCE_RIG_FILE, load_rig
    from hil.review.urdf import URDF_ATTACHMENT, crane_urdf

    _, mcap_path = served
    with open(mcap_path, "rb") as f:
        attachments = {a.name: a for a in make_reader(f).iter_attachments()}
    urdf = attachments[URDF_ATTACHMENT]
    assert urdf.media_type == "application/xml"
    # paper-c's plant rig differs from the reference only in valve flow and payload mass: the same geometry
    assert urdf.data.decode() == crane_urdf(load_rig(REFERENCE_RIG_FILE))


def _matrix(tf: dict) -> np.ndarray:
    x, y, z, w = (tf["rotation"][k] for k in "xyzw")
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = [tf["translation"][k] for k in "xyz"]
    return m


def test_the_crane_urdf_and_its_link_frames_put_the_payload_where_the_plant_had_it(served):
    import base64

    from hil.plant.params import REFERENCE_RIG_FILE, load_rig

    got, mcap_path = served
    assert base64.b64decode(got["asset"]["data"]).decode() == scenario_urdf("paper-c", [])
    _, payloads = _recorded(mcap_path)
    cls = message_class_by_name("heave_hil.PlantState")
    states = {m.header.publish_time_ns: m for m in map(cls.FromString, payloads[f"hil/{SESSION}/plant/state"])}
    r0 = np.array(load_rig(REFERENCE_RIG_FILE).geometry.base_offset_m)
    frames = got["topics"][f"hil/{SESSION}/viz/crane_tf"]["messages"]
    assert len(frames) >= 5  # one per plant/state tap sample once subscribed
    for m in frames:
        transforms = m["message"]["transforms"]
        stamp = int(transforms[0]["timestamp"]["seconds"]) * 10**9 + transforms[0]["timestamp"]["nanos"]
        state = states[stamp]  # the plant/state these frames were made of
        poses = {"platform": np.eye(4)}
        for tf in transforms:
            poses[tf["child_frame_id"]] = poses[tf["parent_frame_id"]] @ _matrix(tf)
        tool, payload = poses["pendulum"][[0, 2], 3], poses["payload"][[0, 2], 3]
        assert np.allclose(tool - r0, state.tool_local, atol=1e-9)
        # paper-c's deck does not turn: W is the platform frame shifted by the heave
        assert np.allclose(payload - r0 + [0.0, state.heave], state.payload_global, atol=1e-9)


def test_a_replay_is_served_too(served, tmp_path):
    """`hil view --foxglove` beside `hil replay`: the replay's taps reach the client with the recorded values."""
    from hil.playback import replay
    from hil.playback.foxglove_bridge import bridge_process
    from hil.transport.config import ZenohEndpoints
    from hil.transport.router import RouterProcess

    _, mcap_path = served
    topic = f"hil/{SESSION}/plant/state"
    port = _free_loopback_port()
    with RouterProcess(["tcp/127.0.0.1:0"]) as router:
        endpoint = router.endpoints[0]
        bridge = bridge_process(SESSION, endpoint, "paper-c", [], port=port).start()
        client = subprocess.Popen(["node", str(CLIENT_DIR / "client.js"), f"ws://127.0.0.1:{port}", topic, "60"],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert bridge.subscribed.wait(30), "the client did not subscribe"
            replay.republish(mcap_path, ZenohEndpoints(mode="client", connect=(endpoint,)), speed=2.0)
        finally:
            bridge.stop()  # the bridge's close ends the client
            stdout, stderr = client.communicate(timeout=30)
    assert client.returncode == 0, stderr
    got = json.loads(stdout)["topics"][topic]["messages"]
    cls = message_class_by_name("heave_hil.PlantState")
    recorded = {d["header"]["seq"]: d for d in (_as_dict(cls, p) for p in _recorded(mcap_path)[1][topic])}
    # The replay's publishers tap as the services' do. Not to its end: the bridge stops when the replay has put
    # its last sample, which may then still be on its way (seen once beside a busy process: up to seq 384 of 394).
    _assert_tapped(topic, [int(m["message"]["header"]["seq"]) for m in got], to_the_end=False)
    for m in got:
        assert m["message"] == recorded[m["message"]["header"]["seq"]]
