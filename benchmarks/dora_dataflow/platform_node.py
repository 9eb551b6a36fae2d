"""The platform of the dora lockstep dataflow: states 0 .. LEAD-1 at start, state k+LEAD on measurement k
(services/platform_generator.py: two ticks ahead, never on the critical path), its viz every n-th state."""
from __future__ import annotations

from dora import Node

from lockstep_node import PLATFORM_LEAD, Codec, cpu_s, events, load_config, write_result


def main() -> None:
    config = load_config()
    n = int(config["ticks"])
    codec = Codec(config, ["platform/state", "platform/viz", "plant/measurement"])
    node = Node()

    def send_state(j: int) -> None:
        node.send_output("state", codec.payload("platform/state", j))
        if codec.sends("platform/viz", j):
            node.send_output("viz", codec.payload("platform/viz", j))

    cpu_start = cpu_s()
    for j in range(PLATFORM_LEAD):
        send_state(j)
    sent, measurements = PLATFORM_LEAD, 0  # states 0 .. n go out (the plant's last tick needs state n)
    for input_id, value in events(node, float(config["timeout_s"])):
        if input_id != "measurement":
            continue
        codec.read("plant/measurement", value)
        measurements += 1
        if sent <= n:
            send_state(sent)
            sent += 1
        if measurements == n:
            break
    write_result(config, "platform", {"states_sent": sent, "measurements": measurements, "cpu_s": cpu_s() - cpu_start})


if __name__ == "__main__":
    main()
