"""The controller of the dora lockstep dataflow: command k and status k once measurement k and platform
state k are in (services/controller.py's lockstep path, without the control law)."""
from __future__ import annotations

from dora import Node

from lockstep_node import Codec, cpu_s, events, load_config, write_result


def main() -> None:
    config = load_config()
    n = int(config["ticks"])
    codec = Codec(config, ["controller/command", "controller/status", "plant/measurement", "platform/state"])
    node = Node()
    measurements = platforms = 0
    k = 0
    cpu_start = None
    for input_id, value in events(node, float(config["timeout_s"])):
        if input_id == "measurement":
            codec.read("plant/measurement", value)
            measurements += 1
            if cpu_start is None:
                cpu_start = cpu_s()
        elif input_id == "platform_state":
            codec.read("platform/state", value)
            platforms += 1
        while k < n and measurements > k and platforms > k:
            node.send_output("command", codec.payload("controller/command", k))
            node.send_output("status", codec.payload("controller/status", k))
            k += 1
        if k == n:
            break
    write_result(config, "controller", {"ticks_done": k, "cpu_s": cpu_s() - cpu_start if cpu_start is not None else None})


if __name__ == "__main__":
    main()
