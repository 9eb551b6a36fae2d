"""The recorder of the dora lockstep dataflow: a copy of every message, counted (services/recorder.py only
listens). With protobuf work it parses each header and writes an MCAP file (zstd chunks), as ours does."""
from __future__ import annotations

import os
import time

from dora import Node

from lockstep_node import cpu_s, events, load_config, write_result

STREAM_OF_INPUT = {
    "platform_state": "platform/state", "platform_viz": "platform/viz", "plant_measurement": "plant/measurement",
    "plant_state": "plant/state", "plant_viz": "plant/viz", "controller_command": "controller/command",
    "controller_status": "controller/status",
}


def main() -> None:
    config = load_config()
    node = Node()
    counts = dict.fromkeys(STREAM_OF_INPUT.values(), 0)
    payload_bytes = 0
    writer = header_only = None
    if config["work"] == "protobuf":
        import importlib.util

        from mcap.writer import Writer

        spec = importlib.util.spec_from_file_location("heave_hil_pb2", config["pb2_path"])
        pb2 = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(pb2)
        header_only = pb2.HeaderOnly
        typed = {s for s, spec in config["streams"].items() if spec["type"]}  # the viz streams have no Header
        out = open(os.path.join(config["out_dir"], "recording.mcap"), "wb")
        writer = Writer(out)
        writer.start(profile="", library="heave-hil dora benchmark")
        schema = writer.register_schema(name="bytes", encoding="", data=b"")
        channels = {s: writer.register_channel(topic=s, message_encoding="protobuf", schema_id=schema)
                    for s in STREAM_OF_INPUT.values()}
    cpu_start = cpu_end = None
    for input_id, value in events(node, float(config["timeout_s"])):
        if cpu_start is None:
            cpu_start = cpu_s()
        stream = STREAM_OF_INPUT[input_id]
        counts[stream] += 1
        payload_bytes += len(value)
        if writer is not None:
            data = value.to_numpy(zero_copy_only=True).tobytes()
            now_ns = time.time_ns()
            header = header_only.FromString(data).header if stream in typed else None
            writer.add_message(channel_id=channels[stream], log_time=now_ns, data=data,
                               publish_time=header.publish_time_ns if header else now_ns,
                               sequence=header.seq if header else counts[stream])
        cpu_end = cpu_s()
    if writer is not None:
        writer.finish()
        out.close()
    write_result(config, "recorder", {"counts": counts, "payload_bytes": payload_bytes,
                                      "cpu_s": cpu_end - cpu_start if cpu_start is not None else None})


if __name__ == "__main__":
    main()
