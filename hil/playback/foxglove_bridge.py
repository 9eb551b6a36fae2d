"""Live Foxglove view of a session: `hil view --foxglove [--port 8765] [--host 127.0.0.1] --session S --connect E`.

Its own process (as `hil run --foxglove-port P` starts it, or beside `hil run` / `hil replay`): a
Zenoh subscriber of the session that serves what it receives over the Foxglove WebSocket protocol
(the `foxglove-sdk` server), so Foxglove connects to a running session as to foxglove_bridge.

Channels (topics are the Zenoh key expressions, as in the recording; payloads are the bytes sent on
Zenoh, schemas the FileDescriptorSets the recorder writes into the MCAP):

* the tapped streams (`keys.VIZ_TAPPED`: platform/state, plant/measurement, plant/state,
  controller/command, controller/status) under their own keys, fed by their viz taps
  ``hil/<session>/@viz/...``: every ``keys.VIZ_DECIMATION``-th sample, as for the rerun viewer;
* the 3-D scene ``viz/platform`` (foxglove.FrameTransform) and ``viz/crane`` (foxglove.SceneUpdate) as the
  services publish them, stamped with the log time they are sent with (as the recorder stamps them: a lockstep
  session's clock is not the wall's), and the crane's URDF (hil.review.urdf, of the scenario's true rig) served
  as the asset ``package://heave_hil/crane.urdf`` with its link frames on ``viz/crane_tf`` (foxglove.FrameTransforms,
  one per plant/state tap sample: what robot_state_publisher would send; hil.review.urdf.CraneTransforms, as the
  recorder writes them into recordings; a replayed recording's own viz/crane_tf is not served twice);
* the events verbatim, and as foxglove.Log on ``viz/log`` (Foxglove's Log panel);
* every other recorded stream (health, plant/timing, recorder/status, ...) at full rate, subscribed
  on Zenoh only while a Foxglove client subscribes to its channel; never a control stream without a
  tap (lockstep/tick: a subscriber of it would be one more receiver of every tick).

Off the control path by construction: the tapped streams arrive through the taps (no copy of a full
control stream), samples land in bounded Zenoh ring channels filled without Python (the oldest go
when this process falls behind), a slow client loses its oldest messages in the SDK's per-client
backlog, and the process runs at nice + SCHED_IDLE. Clients connect and leave at any time; nothing
of the session waits on them. The server binds loopback unless ``--host`` says otherwise: the
protocol has no login (README: reach it from another machine through ``ssh -L``).

Lines on stdout: ``ready ws://HOST:PORT`` once serving, ``subscribed TOPIC`` when a client first
subscribes to a channel, ``done ...`` (counts) after SIGTERM.
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from dataclasses import dataclass, field

# CRANE_TF_TOPIC: foxglove.FrameTransforms, the URDF's link frames from the plant/state tap; the URDF itself is
# served as an asset (the protocol's fetchAsset) under URDF_URI, which the live layout's URDF layer names
from hil.review.foxglove_layout import CRANE_TF_TOPIC, URDF_URI
from hil.transport import keys

READY_PREFIX = "ready "
SUBSCRIBED_PREFIX = "subscribed "
DEFAULT_HOST = "127.0.0.1"  # the protocol has no login: loopback unless asked
DEFAULT_PORT = 8765  # Foxglove's default for a WebSocket connection
DEFAULT_QUEUE = 8192  # samples per ring channel (as the rerun viewer)
IDLE_POLL_S = 0.02
BACKLOG = 1024  # messages per client before the SDK drops that client's oldest
LOG_TOPIC = "viz/log"
VIZ_SCENE = ("viz/platform", "viz/crane")  # the services' scene, restamped with the log time it is sent with



@dataclass(frozen=True)
class BridgedChannel:
    """One Foxglove channel: its topic, its protobuf schema and the Zenoh keys that feed it."""

    topic: str  # the Zenoh key expression of the stream (hil/<session>/...), as in the recording
    schema_name: str
    schema_data: bytes  # FileDescriptorSet, the bytes of the MCAP's schema record
    zenoh_keys: tuple[str, ...]  # subscribed while a client subscribes to this channel
    derive: str = ""  # "": the payload verbatim; "log": an Event as foxglove.Log; "crane_tf": the URDF's link frames;
    # "stamp": the scene's Foxglove timestamps set to the log time


def bridged_channels(session: str) -> list[BridgedChannel]:
    """Every channel the bridge advertises for ``session`` (pure: from the stream table)."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    from hil.messages import Log, file_descriptor_set, schema_name

    out: list[BridgedChannel] = []
    tapped = set(keys.VIZ_TAPPED)
    for spec in keys.STREAMS:
        if spec.kind != "publish" or not spec.recorded or spec.service.startswith("@"):
            continue
        if spec.name == CRANE_TF_TOPIC:  # derived here from the taps (below), as the recorder derives it
            continue
        if spec.control and spec.name not in tapped:  # a control stream reaches a viewer only through its tap
            continue
        cls = keys.message_class(spec)
        for owner in keys.SERVICES if spec.service == keys.EACH_SERVICE else (None,):
            topic = spec.key(session, owner)
            zenoh_key = keys.viz_tap_key(topic) if spec.name in tapped else topic  # taps: decimated at the source
            out.append(BridgedChannel(topic, schema_name(cls), file_descriptor_set(cls), (zenoh_key,),
                                      derive="stamp" if spec.name in VIZ_SCENE else ""))
    prefix = keys.session_prefix(session)
    out.append(BridgedChannel(f"{prefix}/{LOG_TOPIC}", schema_name(Log), file_descriptor_set(Log),
                              (keys.events_key(session),), derive="log"))
    out.append(BridgedChannel(f"{prefix}/{CRANE_TF_TOPIC}", schema_name(FrameTransforms), file_descriptor_set(FrameTransforms),
                              (keys.viz_tap_key(keys.topic(session, "plant/state")),
                               keys.viz_tap_key(keys.topic(session, "platform/state"))), derive="crane_tf"))
    return out


class Derivations:
    """What the derived channels send for a Zenoh sample (None: nothing for this one). Holds the deck's
    last pitch, which the crane's frames need (q4 is absolute, the URDF's swing joint is not)."""

    def __init__(self, urdf: str) -> None:
        from hil.review.urdf import CraneTransforms

        self.crane = CraneTransforms(urdf)
        self.deck_angle_rad = 0.0  # phi = -pitch (docs/conventions.md), from the last platform/state
        self._platform_suffix = "/platform/state"

    def payload(self, derive: str, zenoh_key: str, payload: bytes, log_time_ns: int = 0) -> bytes | None:
        if not derive:
            return payload
        from hil.messages import Event, event_to_log, viz_restamped

        if derive == "stamp":
            from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
            from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

            cls = FrameTransform if zenoh_key.endswith("/viz/platform") else SceneUpdate
            return viz_restamped(cls.FromString(payload), log_time_ns)
        if derive == "log":
            return event_to_log(Event.FromString(payload)).SerializeToString()
        if derive == "crane_tf":
            return self._crane_frames(zenoh_key, payload)
        raise ValueError(f"unknown derived channel kind {derive!r}")

    def _crane_frames(self, zenoh_key: str, payload: bytes) -> bytes | None:
        from hil.messages import PlantState, PlatformState

        if zenoh_key.endswith(self._platform_suffix):
            rpy = PlatformState.FromString(payload).orientation_rpy
            self.deck_angle_rad = -rpy[1] if len(rpy) == 3 else 0.0
            return None
        state = PlantState.FromString(payload)
        return self.crane.payload(state.header.publish_time_ns, tuple(state.q), self.deck_angle_rad)


@dataclass
class BridgeStats:
    received: int = 0
    forwarded: int = 0
    undecodable: int = 0
    subscriptions: int = 0  # client subscriptions seen (one channel subscribed by two clients counts twice)
    clients: set = field(default_factory=set)


class _Listener:
    """foxglove-sdk's ServerListener. Runs on the SDK's threads, so it only records who wants which
    topic; the bridge's loop declares and undeclares the Zenoh subscribers."""

    def __init__(self, stats: BridgeStats) -> None:
        self.lock = threading.Lock()
        self.wanted: dict[str, int] = {}  # topic -> clients subscribed
        self.stats = stats
        self.changed = threading.Event()

    def on_subscribe(self, client, channel) -> None:
        with self.lock:
            self.wanted[channel.topic] = self.wanted.get(channel.topic, 0) + 1
            self.stats.subscriptions += 1
            self.stats.clients.add(client.id)
        self.changed.set()

    def on_unsubscribe(self, client, channel) -> None:
        with self.lock:
            self.wanted[channel.topic] = max(0, self.wanted.get(channel.topic, 0) - 1)
        self.changed.set()

    def subscribed(self) -> set[str]:
        with self.lock:
            return {topic for topic, n in self.wanted.items() if n > 0}


def run_bridge(session: str, endpoints, urdf: str, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
               queue: int = DEFAULT_QUEUE, stop: threading.Event, on_ready=None, announce=None) -> BridgeStats:
    """Serve ``session`` (and ``urdf``, the crane's, at URDF_URI) until ``stop`` is set; ``on_ready(url)``
    once the server listens, ``announce(topic)`` when a client first subscribes to a channel."""
    import foxglove
    import zenoh

    from hil.transport.node import Node

    stats = BridgeStats()
    context = foxglove.Context()  # our channels only, on our server only
    table = bridged_channels(session)
    channels = {c.topic: foxglove.Channel(c.topic, message_encoding="protobuf", context=context,
                                          schema=foxglove.Schema(name=c.schema_name, encoding="protobuf",
                                                                 data=c.schema_data))
                for c in table}
    feeds: dict[str, list[BridgedChannel]] = {}  # Zenoh key -> the channels it feeds
    for c in table:
        for zkey in c.zenoh_keys:
            feeds.setdefault(zkey, []).append(c)
    derived = Derivations(urdf)
    assets = {URDF_URI: urdf.encode()}
    listener = _Listener(stats)
    announce = announce or (lambda _topic: None)
    announced: set[str] = set()  # topics said subscribed (once their Zenoh subscriber is declared)
    server = foxglove.start_server(name=f"heave-hil {session}", host=host, port=port, server_listener=listener,
                                   context=context, message_backlog_size=BACKLOG, asset_handler=assets.get)
    subs: dict[str, zenoh.Subscriber] = {}
    try:
        with Node(session, "foxglove", endpoints, time_mode="real-time") as node:
            if on_ready is not None:
                on_ready(f"ws://{host}:{server.port}")
            idle = threading.Event()

            def reconcile() -> None:
                wanted = listener.subscribed()
                want_keys = {zkey for c in table if c.topic in wanted for zkey in c.zenoh_keys}
                for zkey in set(subs) - want_keys:
                    subs.pop(zkey).undeclare()
                for zkey in want_keys - set(subs):
                    subs[zkey] = node.session.declare_subscriber(zkey, zenoh.handlers.RingChannel(queue))
                for topic in sorted(wanted - announced):
                    announce(topic)
                announced.clear()
                announced.update(wanted)

            def drain() -> int:
                n = 0
                for zkey, sub in list(subs.items()):
                    while (sample := sub.try_recv()) is not None:
                        n += 1
                        stats.received += 1
                        payload, now_ns = sample.payload.to_bytes(), time.time_ns()
                        for c in feeds[zkey]:
                            try:
                                data = derived.payload(c.derive, zkey, payload, now_ns)
                            except Exception:  # a torn or foreign sample: counted, never fatal
                                stats.undecodable += 1
                                continue
                            if data is not None:
                                channels[c.topic].log(data, log_time=now_ns)
                                stats.forwarded += 1
                        if n >= 512:  # look at the subscriptions again under a flood
                            return n
                return n

            while not stop.is_set():
                if listener.changed.is_set():
                    listener.changed.clear()
                    reconcile()
                if drain() == 0:
                    idle.wait(IDLE_POLL_S)
            for sub in subs.values():
                sub.undeclare()
            subs.clear()
    finally:
        server.stop()
    return stats


def scenario_urdf(scenario: str, overrides: list[str]) -> str:
    """The URDF of a scenario's true rig (as `hil run`'s recorder attaches it)."""
    from hil.review.urdf import crane_urdf
    from hil.scenario.build import rigs
    from hil.scenario.schema import load_scenario

    return crane_urdf(rigs(load_scenario(scenario, overrides))[1])


def bridge_process(session: str, connect: str, scenario: str, overrides: list[str], *, host: str = DEFAULT_HOST,
                   port: int = DEFAULT_PORT):
    """The bridge as a child process (what `hil run --foxglove-port` starts): `.start()` waits until it
    serves, `.ready_detail` is its URL, `.subscribed` is set once a client subscribed to a channel."""
    from hil.playback.live_viewer import ViewerChild

    argv = [sys.executable, "-m", "hil.playback.foxglove_bridge", "--session", session, "--connect", connect,
            "--host", host, "--port", str(port), "--scenario", scenario]
    for item in overrides:
        argv += ["--set", item]
    return ViewerChild(argv, "Foxglove bridge")


def parser() -> argparse.ArgumentParser:
    from hil.transport.config import add_common_flags

    p = argparse.ArgumentParser(prog="hil view --foxglove",
                                description="Serve a heave-hil session on Zenoh to Foxglove (WebSocket protocol).")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port (default {DEFAULT_PORT}; 0: any free one)")
    p.add_argument("--host", default=DEFAULT_HOST,
                   help=f"address to bind (default {DEFAULT_HOST}; the protocol has no login: reach it through ssh -L)")
    p.add_argument("--scenario", default="paper-c", help="scenario whose (plant's) rig the crane's URDF is made of")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    p.add_argument("--queue", type=int, default=DEFAULT_QUEUE, help="ring channel capacity per stream (samples)")
    p.add_argument("--nice", type=int, default=10, help="CPU niceness added to this process (0: none)")
    add_common_flags(p)
    return p


def main(argv: list[str] | None = None) -> int:
    import zenoh

    from hil.playback.live_viewer import lower_own_priority
    from hil.transport.config import endpoints_from_args

    args = parser().parse_args(argv)
    if not 0 <= args.port <= 65535:
        print(f"hil view --foxglove: --port {args.port}: expected 0-65535", file=sys.stderr)
        return 2
    from hil.config.typed import ConfigError

    try:
        urdf = scenario_urdf(args.scenario, args.set)
    except (ConfigError, FileNotFoundError) as exc:
        print(f"hil view --foxglove: {exc}", file=sys.stderr)
        return 2
    lower_own_priority(args.nice)
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    try:
        stats = run_bridge(args.session, endpoints_from_args(args), urdf, host=args.host, port=args.port, queue=args.queue,
                           stop=stop, on_ready=lambda url: print(f"{READY_PREFIX}{url}", flush=True),
                           announce=lambda topic: print(f"{SUBSCRIBED_PREFIX}{topic}", flush=True))
    except RuntimeError as exc:  # the SDK's bind error: the port is taken, the address is not this host's
        print(f"hil view --foxglove: cannot serve on {args.host}:{args.port}: {exc}", file=sys.stderr)
        return 1
    except zenoh.ZError as exc:  # no router where --connect says
        print(f"hil view --foxglove: cannot join the session's Zenoh network: {exc}", file=sys.stderr)
        return 1
    print(f"done received={stats.received} forwarded={stats.forwarded} undecodable={stats.undecodable} "
          f"subscriptions={stats.subscriptions} clients={len(stats.clients)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
