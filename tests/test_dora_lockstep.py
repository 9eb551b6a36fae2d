"""The dora comparison's own logic, without dora (its venv needs the package index): the dataflow
descriptor has lockstep's shape, and the shape read from a recording is what was written."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from mcap.writer import Writer

from benchmarks import dora_lockstep as dl


def _flow() -> dict[str, dict]:
    nodes = yaml.safe_load((dl.DATAFLOW_DIR / "dataflow.yml").read_text())["nodes"]
    return {node["id"]: node for node in nodes}


def _source(spec) -> str:
    return spec if isinstance(spec, str) else spec["source"]


def test_every_stream_goes_from_its_node_to_the_receivers_ours_has():
    flow = _flow()
    assert set(flow) == {"plant", "controller", "platform", "recorder"}
    for stream, _type in dl.STREAMS.values():
        producer, output = stream.split("/")
        assert output in flow[producer]["outputs"], stream
        takers = {node for node, spec in flow.items()
                  if any(_source(s) == stream for s in spec.get("inputs", {}).values())}
        assert takers == {name.strip() for name in dl.RECEIVERS[stream].split(",")}, stream
    for spec in flow["recorder"]["inputs"].values():  # loses nothing, like the recorder's BLOCK
        assert spec["queue_policy"] == "backpressure"
    for node, spec in flow.items():  # no timer: the exchange is the clock
        assert not any(_source(s).startswith("dora/") for s in spec.get("inputs", {}).values()), node


def _write_recording(path: Path, ticks: int, sizes: dict[str, int], skip: str | None = None) -> dict[str, int]:
    written = {}
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        schema = w.register_schema(name="bytes", encoding="", data=b"")
        for topic in sizes:
            if topic == skip:
                continue
            channel = w.register_channel(topic=f"hil/local/{topic}", message_encoding="protobuf", schema_id=schema)
            last = ticks + 1 if topic.endswith("platform") or topic == "platform/state" else ticks
            every = 10 if topic.startswith("viz/") else 1
            ks = [k for k in range(last) if k % every == 0]
            for k in ks:  # sizes alternate around the mean: n - 1, n + 1
                w.add_message(channel_id=channel, log_time=k, publish_time=k, data=b"x" * (sizes[topic] + (-1) ** k))
            written[topic] = len(ks)
        w.register_channel(topic="hil/local/plant/health", message_encoding="protobuf", schema_id=schema)
        w.finish()
    return written


SIZES = {"platform/state": 296, "viz/platform": 53, "plant/measurement": 200, "plant/state": 313,
         "viz/crane": 262, "controller/command": 87, "controller/status": 197}


def test_the_shape_read_back_is_what_the_recording_holds(tmp_path):
    ticks = 40
    written = _write_recording(tmp_path / "r.mcap", ticks, SIZES)
    shape = dl.measure_shape(tmp_path / "r.mcap", ticks)
    assert set(shape) == {stream for stream, _t in dl.STREAMS.values()}
    for topic, (stream, _type) in dl.STREAMS.items():
        s = shape[stream]
        assert s["per_tick"] == written[topic] / ticks
        assert s["every"] == (10 if topic.startswith("viz/") else 1)
        assert abs(s["mean_bytes"] - SIZES[topic]) <= 1
        assert abs(len(bytes.fromhex(s["payload_hex"])) - SIZES[topic]) == 1  # a real message, nearest the mean
    # the dora recorder must get exactly what ours recorded for the same ticks
    assert dl.expected_counts(shape, ticks) == {dl.STREAMS[topic][0]: n for topic, n in written.items()}


def test_a_recording_without_a_stream_is_named(tmp_path):
    _write_recording(tmp_path / "r.mcap", 20, SIZES, skip="controller/status")
    with pytest.raises(dl.BenchError, match="controller/status"):
        dl.measure_shape(tmp_path / "r.mcap", 20)
