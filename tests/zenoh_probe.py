"""A bare Zenoh client for the secure-profile tests, run as a process on a namespaced host.

    python tests/zenoh_probe.py connect ENDPOINT [CONFIG]        prints "connected" or "refused: ..."
    python tests/zenoh_probe.py nan-commands ENDPOINT CONFIG SESSION COUNT
        publishes COUNT ValveCommands with u = NaN on hil/SESSION/controller/command (1 ms apart),
        then prints "sent <count> <unix ns of the last>"
    python tests/zenoh_probe.py nan-commands-on-go ENDPOINT CONFIG SESSION COUNT
        the same, but connects first, prints "connected" and floods when a line arrives on stdin
        (so a test starts the process early and times the flood by a line, not by a start-up)

HIL_PROBE_CONNECT_TIMEOUT_MS: how long to keep trying the router (default: the project's client timeout).
"""
from __future__ import annotations

import os
import sys
import threading
import time

from hil.messages.heave_hil_pb2 import ValveCommand
from hil.transport.config import ZenohEndpoints, make_zenoh_config


def main(argv: list[str]) -> int:
    import zenoh

    what, endpoint = argv[0], argv[1]
    config = argv[2] if len(argv) > 2 and argv[2] else None
    try:
        zconfig = make_zenoh_config(ZenohEndpoints(mode="client", connect=(endpoint,), config_file=config))
        if os.environ.get("HIL_PROBE_CONNECT_TIMEOUT_MS"):
            zconfig.insert_json5("connect/timeout_ms", os.environ["HIL_PROBE_CONNECT_TIMEOUT_MS"])
        session = zenoh.open(zconfig)
    except Exception as exc:
        print(f"refused: {exc}", flush=True)
        return 1
    if what == "connect":
        print("connected", flush=True)
    elif what in ("nan-commands", "nan-commands-on-go"):
        if what == "nan-commands-on-go":
            print("connected", flush=True)
            sys.stdin.readline()
        key, count = f"hil/{argv[3]}/controller/command", int(argv[4])
        pub = session.declare_publisher(key)
        last = 0
        for seq in range(count):
            msg = ValveCommand(u=[float("nan")] * 3, measurement_seq=seq)
            msg.header.t, msg.header.seq, msg.header.boot = 1e9, seq, "intruder"
            msg.header.stream = "controller/command"  # well formed: only its values are hostile
            last = msg.header.publish_time_ns = time.time_ns()
            pub.put(msg.SerializeToString())
            threading.Event().wait(0.001)  # pacing of the flood, not synchronisation
        print(f"sent {count} {last}", flush=True)
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
