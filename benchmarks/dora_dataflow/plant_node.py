"""The plant of the dora lockstep dataflow: steps the clock, as services/plant_adapter/simulated.py does.

Measurement 0 goes out once platform state 0 is in; tick k runs once command k and platform state k+1
are in: measurement k+1 out first (the critical path), then plant/state k and, every n-th tick, the
crane's viz. No plant model runs (the transport's cost only). Times ticks 0 .. n-1 and writes them out.
"""
from __future__ import annotations

import os
import time

from dora import Node

from lockstep_node import Codec, cpu_s, events, load_config, proc_cpu_s, write_result


def main() -> None:
    config = load_config()
    n = int(config["ticks"])
    codec = Codec(config, ["plant/measurement", "plant/state", "plant/viz", "platform/state", "controller/command"])
    node = Node()
    daemon_pid = os.getppid()  # `dora run`: the daemon (and its coordinator) is the nodes' parent
    platforms = commands = 0  # received so far, in order (one sender per input: dora keeps the order)
    k = 0  # the next tick to run
    start = None  # (wall s, own CPU s, daemon CPU s) when measurement 0 went out
    for input_id, value in events(node, float(config["timeout_s"])):
        if input_id == "platform_state":
            codec.read("platform/state", value)
            platforms += 1
        elif input_id == "command":
            codec.read("controller/command", value)
            commands += 1
        if start is None and platforms >= 1:
            start = (time.perf_counter(), cpu_s(), proc_cpu_s(daemon_pid))
            node.send_output("measurement", codec.payload("plant/measurement", 0))
        while k < n and commands > k and platforms > k + 1:
            if k + 1 < n:
                node.send_output("measurement", codec.payload("plant/measurement", k + 1))
            node.send_output("state", codec.payload("plant/state", k))
            if codec.sends("plant/viz", k):
                node.send_output("viz", codec.payload("plant/viz", k))
            k += 1
        if k == n:
            break
    end = (time.perf_counter(), cpu_s(), proc_cpu_s(daemon_pid))
    result = {"ticks_done": k, "ticks_total": n, "platforms": platforms, "commands": commands}
    if start is not None:
        wall_s = end[0] - start[0]
        result.update(wall_s=wall_s, ticks_per_s=k / wall_s if wall_s > 0 else 0.0, cpu_s=end[1] - start[1],
                      daemon_pid=daemon_pid,
                      daemon_cpu_s=None if start[2] is None or end[2] is None else end[2] - start[2])
    if k < n:
        result["error"] = f"plant stopped at tick {k} of {n} (platform states in: {platforms}, commands in: {commands})"
    write_result(config, "plant", result)


if __name__ == "__main__":
    main()
