"""What the four dora nodes of the lockstep dataflow share: the run's config, payloads, results.

Runs inside the benchmark's own venv (dora-rs 1.1), never the project's: it imports nothing of `hil`.
The config (JSON, path in HEAVE_DORA_CONFIG, written by benchmarks/dora_lockstep.py) holds the tick
count, the work mode and, per stream, one real payload from a recording of ours and how often it goes
out (every tick, or every n-th). Work "bare": every send is the same UInt8Array of the real size and a
receive touches nothing (dora's own floor). Work "protobuf": every send encodes the stream's real
message type (heave_hil_pb2) with this tick's header, every receive decodes it; the recorder parses
the header and writes an MCAP file, as ours does.
"""
from __future__ import annotations

import importlib.util
import json
import os
import time

import numpy as np
import pyarrow as pa

CONFIG_ENV = "HEAVE_DORA_CONFIG"
PLATFORM_LEAD = 2  # platform state k+2 goes out on measurement k (hil.session.lockstep.PLATFORM_LEAD)
DT_S = 0.005  # header.t of tick k (paper-c's control period; only a field value here)


def load_config() -> dict:
    path = os.environ.get(CONFIG_ENV)
    if not path:
        raise SystemExit(f"{CONFIG_ENV} is not set: run this dataflow through python -m benchmarks.dora_lockstep")
    with open(path) as f:
        return json.load(f)


def cpu_s() -> float:
    """This process's user + system CPU seconds (all threads: dora's own included)."""
    t = os.times()
    return t.user + t.system


def proc_cpu_s(pid: int) -> float | None:
    """Another process's user + system CPU seconds, from /proc (None where unreadable)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            stat = f.read()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def uint8_array(data: bytes) -> pa.Array:
    """`data` as a pyarrow UInt8Array without a copy."""
    return pa.Array.from_buffers(pa.uint8(), len(data), [None, pa.py_buffer(data)])


class Codec:
    """Builds the payload a stream sends at tick k, and reads what arrives (per the config's work mode)."""

    def __init__(self, config: dict, streams: list[str]):
        self.work = config["work"]
        self.every = {s: int(config["streams"][s]["every"]) for s in streams}
        payloads = {s: bytes.fromhex(config["streams"][s]["payload_hex"]) for s in streams}
        self._fixed = {s: uint8_array(p) for s, p in payloads.items()}  # bare work, and streams of no heave_hil type
        if self.work == "bare":
            return
        if self.work != "protobuf":
            raise SystemExit(f"unknown work mode {self.work!r} (bare or protobuf)")
        spec = importlib.util.spec_from_file_location("heave_hil_pb2", config["pb2_path"])
        pb2 = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(pb2)
        self.pb2 = pb2
        self._type = {s: getattr(pb2, config["streams"][s]["type"]) for s in streams if config["streams"][s]["type"]}
        self._msg = {s: self._type[s].FromString(payloads[s]) for s in self._type}  # re-stamped per send

    def payload(self, stream: str, k: int) -> pa.Array:
        if self.work == "bare" or stream not in self._msg:
            return self._fixed[stream]
        msg = self._msg[stream]
        if msg.HasField("header"):
            msg.header.seq = k
            msg.header.t = k * DT_S
            msg.header.publish_time_ns = time.time_ns()
        return uint8_array(msg.SerializeToString())

    def read(self, stream: str, value: pa.Array):
        """The received message (protobuf work), or None (bare: the payload is not touched)."""
        if self.work == "bare" or stream not in self._type:
            return None
        return self._type[stream].FromString(value.to_numpy(zero_copy_only=True).tobytes())

    def sends(self, stream: str, k: int) -> bool:
        """Whether `stream` goes out at tick k (the viz streams: every n-th tick, as in ours)."""
        return k % self.every[stream] == 0


def write_result(config: dict, node: str, result: dict) -> None:
    result = {"node": node, "pid": os.getpid(), **result}
    path = os.path.join(config["out_dir"], f"{node}.json")
    with open(path + ".tmp", "w") as f:
        json.dump(result, f)
    os.replace(path + ".tmp", path)


def events(node, timeout_s: float):
    """The node's INPUT events as (input id, value); ends on STOP, when every sender is gone, or when
    nothing came for `timeout_s` (a lost message would hang a lockstep loop: the caller checks its count)."""
    while True:
        event = node.next(timeout=timeout_s)
        if event is None:
            return
        kind = event["type"]
        if kind == "INPUT":
            yield event["id"], event["value"]
        elif kind == "STOP":
            return
        elif kind == "ERROR":
            raise RuntimeError(f"dora error event: {event.get('error', event)}")
