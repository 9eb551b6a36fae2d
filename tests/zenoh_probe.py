"""A bare Zenoh client for the secure-profile tests, run as a process on a namespaced host.

    python tests/zenoh_probe.py connect ENDPOINT [CONFIG]        prints "connected" or "refused: ..."
    python tests/zenoh_probe.py nan-commands ENDPOINT CONFIG SESSION COUNT
        publishes COUNT ValveCommands with u = NaN on hil/SESSION/controller/command (1 ms apart),
        then prints "sent <count> <unix ns of the last>"
    python tests/zenoh_probe.py nan-commands-on-go ENDPOINT CONFIG SESSION COUNT
        the same, but connects first, prints "connected" and floods when a line arrives on stdin
        (so a test starts the process early and times the flood by a line, not by a start-up)

    python tests/zenoh_probe.py keyed-subscriber ENDPOINT CONFIG SESSION
        (role plant) holds the token hil/SESSION/@live/plant and subscribes to the KEYED streams; each
        payload names its key, so a sample that arrives under another key is counted as misrouted;
        prints "subscribed", "receiving" at the first sample, and on a stdin line
        "received <n> misrouted <m> [first misrouted: ...]"
    python tests/zenoh_probe.py keyed-publisher ENDPOINT CONFIG SESSION
        (role controller) puts 300 B on each KEYED stream every 2 ms (~450 kB/s: more than a socket's
        default send buffer holds within a lease) and prints "joined <t>"/"left <t>" (monotonic s) as
        the plant's token comes and goes

HIL_PROBE_CONNECT_TIMEOUT_MS: how long to keep trying the router (default: the project's client timeout).
"""
from __future__ import annotations

import os
import sys
import threading
import time

from hil.messages.heave_hil_pb2 import ValveCommand
from hil.transport.config import ZenohEndpoints, make_zenoh_config


KEYED = ("controller/command", "controller/status", "controller/health")


def keyed_subscriber(session, name: str) -> None:
    counts = {"received": 0, "misrouted": 0}
    first: list[str] = []
    receiving = threading.Event()
    lock = threading.Lock()

    def on_sample(stream: str):
        def callback(sample) -> None:
            got = bytes(sample.payload)[:len(stream)].decode(errors="replace")
            with lock:
                counts["received"] += 1
                if got != stream:
                    counts["misrouted"] += 1
                    first.append(f"{got!r} on the subscriber of {stream} (key {sample.key_expr})")
            if not receiving.is_set():
                receiving.set()
                print("receiving", flush=True)
        return callback

    token = session.liveliness().declare_token(f"hil/{name}/@live/plant")
    subscribers = [session.declare_subscriber(f"hil/{name}/{stream}", on_sample(stream)) for stream in KEYED]
    print("subscribed", flush=True)
    sys.stdin.readline()
    with lock:
        print(f"received {counts['received']} misrouted {counts['misrouted']}"
              + (f" first misrouted: {first[0]}" if first else ""), flush=True)
    del token, subscribers


def keyed_publisher(session, name: str) -> None:
    import zenoh

    t0 = time.monotonic()
    watch = session.liveliness().declare_subscriber(  # kept: the lines below are this probe's output
        f"hil/{name}/@live/plant", history=True,
        handler=lambda s: print(f"{'joined' if s.kind == zenoh.SampleKind.PUT else 'left'} {time.monotonic() - t0:.3f}",
                                flush=True))
    publishers = [(session.declare_publisher(f"hil/{name}/{stream}"), stream.encode().ljust(300, b".")) for stream in KEYED]
    end = t0 + 120  # bounded: the test stops it long before
    while time.monotonic() < end:
        for publisher, payload in publishers:
            publisher.put(payload)
        threading.Event().wait(0.002)  # the publication rate, not synchronisation
    del watch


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
    elif what == "keyed-subscriber":
        keyed_subscriber(session, argv[3])
    elif what == "keyed-publisher":
        keyed_publisher(session, argv[3])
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
