"""hil.transport: config policy, keys, QoS, and real Zenoh on loopback (peers, a router
process, liveliness across a kill -9, the clock queryable). Waits are on events with
timeouts; processes are real processes."""
from __future__ import annotations

import argparse
import json
import os
import queue
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
import zenoh

from hil.transport import keys
from hil.transport.config import (
    DEFAULT_ROUTER_ENDPOINT,
    TLS_SEND_BUFFER_BYTES,
    ZenohConfigError,
    ZenohEndpoints,
    add_common_flags,
    endpoints_from_args,
    make_zenoh_config,
)
from hil.transport.node import ClockSyncError, Node, Received
from hil.transport.qos import publisher_qos
from hil.transport.router import RouterProcess, format_ready_line, parse_ready_line

SESSION = "t"
WAIT_S = 10.0  # generous upper bound for any single wait; passing runs take milliseconds


def loopback(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def get_json(config: zenoh.Config, key: str):
    return json.loads(config.get_json(key))


# -- config -------------------------------------------------------------------------------

def test_config_is_explicit_loopback_with_multicast_off_and_timestamps_on():
    endpoints = ZenohEndpoints(mode="peer", connect=("tcp/127.0.0.1:7501",), listen=("tcp/127.0.0.1:7502",))
    config = make_zenoh_config(endpoints)
    assert get_json(config, "mode") == "peer"
    assert get_json(config, "scouting/multicast/enabled") is False
    assert get_json(config, "timestamping/enabled") is True
    assert get_json(config, "connect/endpoints") == ["tcp/127.0.0.1:7501"]
    assert get_json(config, "listen/endpoints") == ["tcp/127.0.0.1:7502"]
    assert get_json(config, "transport/unicast/lowlatency") is False


def test_config_without_endpoints_leaves_nothing_implicit():
    config = make_zenoh_config(ZenohEndpoints(mode="peer"))
    assert get_json(config, "listen/endpoints") == []  # not Zenoh's tcp/[::]:0
    assert get_json(config, "connect/endpoints") == []


def test_low_latency_turns_qos_off_and_lease_is_set():
    config = make_zenoh_config(ZenohEndpoints(mode="client", connect=("tcp/127.0.0.1:7447",)),
                               low_latency=True, lease_ms=1000)
    assert get_json(config, "transport/unicast/lowlatency") is True
    assert get_json(config, "transport/unicast/qos/enabled") is False  # Zenoh refuses both on
    assert get_json(config, "transport/link/tx/lease") == 1000


def test_config_file_is_loaded_first_and_flags_override_it(tmp_path):
    path = tmp_path / "zenoh.json5"
    path.write_text(textwrap.dedent("""\
        { // JSON5: comments and trailing commas
          mode: "peer",
          connect: { endpoints: ["tcp/127.0.0.1:7601"] },
          listen: { endpoints: ["tcp/127.0.0.1:7602"] },
          scouting: { multicast: { enabled: true } },
          transport: { link: { tx: { lease: 4321 } } },
        }
        """))
    config = make_zenoh_config(ZenohEndpoints(mode="client", listen=("tcp/127.0.0.1:7603",), config_file=str(path)))
    assert get_json(config, "mode") == "client"
    assert get_json(config, "listen/endpoints") == ["tcp/127.0.0.1:7603"]  # flag wins
    assert get_json(config, "connect/endpoints") == ["tcp/127.0.0.1:7601"]  # no flag: file kept
    assert get_json(config, "scouting/multicast/enabled") is False  # project policy wins
    assert get_json(config, "transport/link/tx/lease") == 4321  # untouched tuning survives


def test_tls_links_get_a_send_buffer_unless_the_file_sets_one(tmp_path):
    # Why: a cut TLS peer is dropped within its lease only if no writer blocks on a full socket
    # (tests/test_secure_profile.py shows it across namespaced hosts).
    config = make_zenoh_config(ZenohEndpoints(mode="client", connect=("tls/127.0.0.1:7447",)))
    assert get_json(config, "transport/link/tls/so_sndbuf") == TLS_SEND_BUFFER_BYTES
    path = tmp_path / "zenoh.json5"
    path.write_text('{ transport: { link: { tls: { so_sndbuf: 123456 } } } }')
    config = make_zenoh_config(ZenohEndpoints(mode="client", connect=("tls/127.0.0.1:7447",), config_file=str(path)))
    assert get_json(config, "transport/link/tls/so_sndbuf") == 123456


@pytest.mark.parametrize("kwargs, match", [
    ({"mode": "bridge"}, "mode 'bridge'"),
    ({"connect": ("127.0.0.1:7447",)}, "connect endpoint '127.0.0.1:7447'"),
    ({"listen": ("",)}, "listen endpoint ''"),
])
def test_bad_endpoints_are_refused(kwargs, match):
    with pytest.raises(ZenohConfigError, match=match):
        ZenohEndpoints(**kwargs)


@pytest.mark.parametrize("lease", [0, -5, 1.5, True])
def test_bad_lease_is_refused(lease):
    with pytest.raises(ZenohConfigError, match="lease_ms"):
        make_zenoh_config(ZenohEndpoints(mode="peer"), lease_ms=lease)


def test_missing_config_file_names_the_file(tmp_path):
    missing = tmp_path / "nope.json5"
    with pytest.raises(ZenohConfigError, match="nope.json5"):
        make_zenoh_config(ZenohEndpoints(config_file=str(missing)))


@pytest.mark.parametrize("argv, expected", [
    ([], ZenohEndpoints(mode="client", connect=(DEFAULT_ROUTER_ENDPOINT,))),
    (["--mode", "peer", "--listen", "tcp/127.0.0.1:1,tcp/127.0.0.1:2", "--connect", "tcp/127.0.0.1:3"],
     ZenohEndpoints(mode="peer", connect=("tcp/127.0.0.1:3",), listen=("tcp/127.0.0.1:1", "tcp/127.0.0.1:2"))),
    (["--zenoh-config", "f.json5"], ZenohEndpoints(mode="client", config_file="f.json5")),
    (["--connect", "tcp/10.0.0.1:7447", "--connect", "tcp/10.0.0.2:7447"],
     ZenohEndpoints(mode="client", connect=("tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447"))),
])
def test_common_flags(argv, expected):
    args = add_common_flags(argparse.ArgumentParser()).parse_args(argv + ["--session", "s7"])
    assert endpoints_from_args(args) == expected
    assert args.session == "s7"


# -- keys ---------------------------------------------------------------------------------

def test_key_layout():
    assert keys.key("s1", "plant", "state") == "hil/s1/plant/state"
    assert keys.events_key("s1") == "hil/s1/events"
    assert keys.liveliness_key("s1", "plant") == "hil/s1/@live/plant"
    assert keys.clock_key("s1", "plant") == "hil/s1/plant/clock"
    assert keys.stream("controller", "command").key("s1") == "hil/s1/controller/command"
    assert keys.stream("plant", "health").key("s1", "plant") == "hil/s1/plant/health"


@pytest.mark.parametrize("bad", ["", "a/b", "*", "**", "a$b", "@x", "q?", "sp ace"])
def test_key_chunks_are_checked(bad):
    with pytest.raises(keys.KeyExprError, match="one chunk"):
        keys.key(bad, "plant", "state")


def test_recorder_wildcard_takes_data_but_not_liveliness_tokens():
    everything = zenoh.KeyExpr(keys.session_prefix("s1") + "/**")
    assert everything.intersects(keys.key("s1", "plant", "state"))
    assert everything.intersects(keys.events_key("s1"))
    assert not everything.intersects(keys.liveliness_key("s1", "plant"))


def test_stream_table_is_complete_and_renders():
    patterns = [spec.pattern() for spec in keys.STREAMS]
    assert len(patterns) == len(set(patterns))
    for expected in ["platform/state", "platform/inject", "controller/command", "controller/status",
                     "controller/setpoint", "plant/measurement", "plant/state", "recorder/status",
                     "<service>/health", "hil/<session>/events", "<service>/clock", "lockstep/tick",
                     "@live/<service>"]:
        assert any(expected in p for p in patterns), expected
    rates = {(s.service, s.stream): s.rate_hz for s in keys.STREAMS}
    assert rates[("controller", "command")] == rates[("plant", "measurement")] == rates[("platform", "state")] == 200
    assert rates[(keys.EACH_SERVICE, "health")] == 2
    table = keys.streams_markdown()
    assert table.count("\n") == len(keys.STREAMS) + 2
    assert all(f"`{p}`" in table for p in patterns)


def test_the_streams_page_is_the_registry_rendered():
    page = (Path(__file__).resolve().parents[1] / "docs" / "streams.md").read_text()
    assert keys.streams_markdown() in page, "docs/streams.md: regenerate its table with keys.streams_markdown()"


def test_every_recorded_stream_resolves_to_its_message_class_and_taps_are_decimated_alike():
    types = keys.recorded_types("s")
    assert types["hil/s/plant/state"].DESCRIPTOR.full_name == "heave_hil.PlantState"
    assert types["hil/s/viz/crane"].DESCRIPTOR.full_name == "foxglove.SceneUpdate"
    assert "hil/s/plant/arm" not in types and not any("@" in k for k in types)  # queryables, taps: not recorded
    assert keys.recorded_type_of_key("s", "hil/s/controller/health").DESCRIPTOR.full_name == "heave_hil.Health"
    assert keys.recorded_type_of_key("s", "hil/other/plant/state") is None
    assert keys.topic("s", "events") == keys.events_key("s") and keys.topic("s", "runner/start") == "hil/s/runner/start"
    assert {keys.by_name(n).viz_every for n in keys.VIZ_TAPPED} == {keys.VIZ_DECIMATION}


# -- qos ----------------------------------------------------------------------------------

@pytest.mark.parametrize("mode, control, congestion, priority, express", [
    ("real-time", True, zenoh.CongestionControl.DROP, zenoh.Priority.REAL_TIME, True),
    ("real-time", False, zenoh.CongestionControl.DROP, zenoh.Priority.DATA, False),
    ("lockstep", True, zenoh.CongestionControl.BLOCK, zenoh.Priority.REAL_TIME, True),
    ("lockstep", False, zenoh.CongestionControl.BLOCK, zenoh.Priority.DATA, False),
])
def test_publisher_qos(mode, control, congestion, priority, express):
    assert publisher_qos(mode, control) == {"congestion_control": congestion, "priority": priority, "express": express}


def test_unknown_time_mode_is_refused():
    with pytest.raises(ValueError, match="time mode 'realtime'"):
        publisher_qos("realtime", True)


# -- real Zenoh ---------------------------------------------------------------------------

def put_until(publisher, payload: bytes, done: threading.Event) -> bool:
    """Publish until `done` is set: declarations take a moment to propagate."""
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        publisher.put(payload)
        if done.wait(0.05):
            return True
    return False


def spawn(code: str) -> tuple[subprocess.Popen, queue.Queue]:
    """A child Python process; its stdout lines arrive on the returned queue."""
    child = subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], stdout=subprocess.PIPE, text=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(l.strip()) for l in child.stdout], daemon=True).start()
    return child, lines


def wait_line(lines: queue.Queue, expected: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while (line := lines.get(timeout=max(0.01, deadline - time.monotonic()))) != expected:
        pass


def test_two_peers_exchange_and_samples_carry_a_timestamp(free_port):
    endpoint = loopback(free_port())
    got: list[Received] = []
    arrived = threading.Event()
    with Node(SESSION, "a", ZenohEndpoints(mode="peer", listen=(endpoint,))) as a, \
         Node(SESSION, "b", ZenohEndpoints(mode="peer", connect=(endpoint,))) as b:
        b.subscribe(b.key("state", service="a"), lambda r: (got.append(r), arrived.set()))
        publisher = a.publisher(a.key("state"), control=True)
        assert put_until(publisher, b"\x01\x02", arrived)
    first = got[0]
    assert first.key == f"hil/{SESSION}/a/state"
    assert first.payload == b"\x01\x02"
    assert first.zenoh_time_ns is not None  # timestamping on: peer-to-peer samples are stamped
    assert abs(first.zenoh_time_ns - first.receive_time_ns) < 1e9


ECHO_CLIENT = """
    import sys, threading
    from hil.transport.config import ZenohEndpoints
    from hil.transport.node import Node
    with Node("t", "echo", ZenohEndpoints(mode="client", connect=(sys.argv[1],))) as node:
        pong = node.publisher(node.key("pong"), control=True)
        node.subscribe(node.key("ping", service="tester"), lambda r: pong.put(r.payload))
        print("ready", flush=True)
        threading.Event().wait()
"""


def test_clients_exchange_through_a_router_process():
    with RouterProcess(["tcp/127.0.0.1:0"]) as router:
        (endpoint,) = router.endpoints
        assert endpoint.startswith("tcp/127.0.0.1:") and not endpoint.endswith(":0")
        child, lines = spawn(ECHO_CLIENT.replace("sys.argv[1]", repr(endpoint)))
        try:
            wait_line(lines, "ready")
            got: list[Received] = []
            arrived = threading.Event()
            with Node(SESSION, "tester", ZenohEndpoints(mode="client", connect=(endpoint,))) as tester:
                tester.subscribe(tester.key("pong", service="echo"), lambda r: (got.append(r), arrived.set()))
                assert put_until(tester.publisher(tester.key("ping"), control=True), b"hello", arrived)
            assert got[0].payload == b"hello"
            assert got[0].zenoh_time_ns is not None
        finally:
            child.kill()
            child.wait()
        assert router.stop() == 0  # SIGTERM ends the router cleanly


ECHO_DIRECT = """
    import os, sys, threading
    from hil.transport.config import ZenohEndpoints
    from hil.transport.node import Node
    seen = threading.local()
    node = Node("t", "echo", ZenohEndpoints(mode="client", connect=(sys.argv[1],))).open()
    pong = node.publisher(node.key("pong"), control=True)

    def answer(r):
        seen.calls = getattr(seen, "calls", 0) + 1  # survives between callbacks only if the thread state is kept
        kind = type(threading.current_thread()).__name__
        pong.put(f"{kind} {seen.calls}".encode())

    node.subscribe(node.key("ping", service="tester"), answer, direct=True)
    print("ready", flush=True)
    sys.stdin.readline()
    os._exit(0)  # as the services end: a kept thread state must not meet the interpreter's finalization
"""


def test_a_direct_subscriber_answers_from_zenohs_own_thread_and_keeps_its_state():
    with RouterProcess(["tcp/127.0.0.1:0"]) as router:
        (endpoint,) = router.endpoints
        child = subprocess.Popen([sys.executable, "-c", textwrap.dedent(ECHO_DIRECT.replace("sys.argv[1]", repr(endpoint)))],
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        lines: queue.Queue = queue.Queue()
        threading.Thread(target=lambda: [lines.put(l.strip()) for l in child.stdout], daemon=True).start()
        try:
            wait_line(lines, "ready")
            got: queue.Queue = queue.Queue()
            with Node(SESSION, "tester", ZenohEndpoints(mode="client", connect=(endpoint,))) as tester:
                tester.subscribe(tester.key("pong", service="echo"), lambda r: got.put(r.payload.decode()))
                ping = tester.publisher(tester.key("ping"), control=True)
                arrived = threading.Event()
                first = tester.subscribe(tester.key("pong", service="echo"), lambda r: arrived.set())
                assert put_until(ping, b"?", arrived)
                first.undeclare()
                answers = []
                for _ in range(20):
                    ping.put(b"?")
                    answers.append(got.get(timeout=WAIT_S))
            kinds = {a.split()[0] for a in answers}
            assert kinds == {"_DummyThread"}, answers  # not zenoh-python's own Python thread (a hand-off)
            assert max(int(a.split()[1]) for a in answers) > 1, answers
        finally:
            child.stdin.close()
            child.wait(10)
        assert router.stop() == 0


def test_ready_line_round_trip():
    line = format_ready_line("abc", ["tcp/127.0.0.1:7447", "tcp/[::1]:7447"])
    assert parse_ready_line(line) == ["tcp/127.0.0.1:7447", "tcp/[::1]:7447"]
    assert parse_ready_line("warming up") is None


TOKEN_PEER = """
    import sys, threading
    from hil.transport.config import ZenohEndpoints
    from hil.transport.node import Node
    with Node("t", "victim", ZenohEndpoints(mode="peer", connect=(sys.argv[1],))):
        print("ready", flush=True)
        threading.Event().wait()
"""


def test_liveliness_sees_a_killed_process_leave(free_port):
    endpoint = loopback(free_port())
    joined, left = threading.Event(), threading.Event()

    def on(event):
        return lambda key: event.set() if keys.service_of_liveliness_key(key) == "victim" else None

    with Node(SESSION, "watcher", ZenohEndpoints(mode="peer", listen=(endpoint,))) as watcher:
        watcher.liveliness_watch(None, on(joined), on(left))
        child, lines = spawn(TOKEN_PEER.replace("sys.argv[1]", repr(endpoint)))
        try:
            assert joined.wait(WAIT_S), "token never seen"
            assert child.poll() is None and not left.is_set()
            os.kill(child.pid, signal.SIGKILL)
            killed_at = time.monotonic()
            assert left.wait(WAIT_S), "kill -9 not seen"
            assert time.monotonic() - killed_at < 2.0  # TCP closes: no lease wait
        finally:
            child.kill()
            child.wait()


def test_liveliness_history_reports_existing_tokens(free_port):
    endpoint = loopback(free_port())
    seen: queue.Queue = queue.Queue()
    with Node(SESSION, "early", ZenohEndpoints(mode="peer", listen=(endpoint,))), \
         Node(SESSION, "late", ZenohEndpoints(mode="peer", connect=(endpoint,))) as late:
        late.liveliness_watch(None, lambda k: seen.put(keys.service_of_liveliness_key(k)), lambda k: None)
        names = set()
        deadline = time.monotonic() + WAIT_S
        while "early" not in names:
            names.add(seen.get(timeout=max(0.01, deadline - time.monotonic())))


def test_clock_queryable_answers_with_the_remote_clock(free_port):
    endpoint = loopback(free_port())
    ahead_ns = 5_000_000_000
    with Node(SESSION, "local", ZenohEndpoints(mode="peer", listen=(endpoint,))) as local, \
         Node(SESSION, "remote", ZenohEndpoints(mode="peer", connect=(endpoint,)),
              clock_ns=lambda: time.time_ns() + ahead_ns):
        measured = None
        deadline = time.monotonic() + WAIT_S
        while measured is None:
            try:
                measured = local.measure_clock_offset("remote", samples=8, timeout_s=1.0)
            except ClockSyncError:
                if time.monotonic() > deadline:
                    raise
        assert measured.samples >= 1
        assert 0 < measured.rtt_ns < 100_000_000
        assert abs(measured.offset_ns - ahead_ns) <= measured.rtt_ns  # the NTP bound, rtt/2, plus slack
        with pytest.raises(ClockSyncError, match="hil/t/nobody/clock"):
            local.measure_clock_offset("nobody", samples=1, timeout_s=0.2)


def test_callback_errors_are_counted_not_raised(free_port):
    endpoint = loopback(free_port())
    later = threading.Event()
    with Node(SESSION, "a", ZenohEndpoints(mode="peer", listen=(endpoint,))) as a, \
         Node(SESSION, "b", ZenohEndpoints(mode="peer", connect=(endpoint,))) as b:
        def fail_then_signal(r: Received):
            if r.payload == b"boom":
                raise RuntimeError("bad input")
            if b.callback_errors:  # an "ok" after a counted "boom"
                later.set()

        b.subscribe(a.key("x"), fail_then_signal)
        publisher = a.publisher(a.key("x"), control=False)
        # Samples on one key from one publisher arrive in order: "ok" after "boom".
        deadline = time.monotonic() + WAIT_S
        while not later.is_set() and time.monotonic() < deadline:
            publisher.put(b"boom")
            publisher.put(b"ok")
            later.wait(0.05)
        assert later.is_set()
        assert b.callback_errors >= 1


def test_node_refuses_use_before_open():
    node = Node(SESSION, "idle", ZenohEndpoints(mode="peer"))
    with pytest.raises(RuntimeError, match="not open"):
        node.publisher(node.key("x"), control=True)


def test_viz_tap_copies_every_nth_sample_only_while_a_viewer_listens(free_port):
    endpoint = loopback(free_port())
    data_key = f"hil/{SESSION}/a/state"
    assert keys.viz_tap_key(data_key) == f"hil/{SESSION}/@viz/a/state"
    assert not zenoh.KeyExpr(keys.session_prefix(SESSION) + "/**").intersects(keys.viz_tap_key(data_key))
    everything: list[bytes] = []
    tapped: list[bytes] = []
    all_in = threading.Event()
    with Node(SESSION, "a", ZenohEndpoints(mode="peer", listen=(endpoint,))) as a, \
         Node(SESSION, "b", ZenohEndpoints(mode="peer", connect=(endpoint,))) as b:
        publisher = a.publisher(data_key, control=True, viz_every=4)
        b.subscribe(keys.session_prefix(SESSION) + "/**", lambda r: everything.append(r.payload))
        assert not publisher.wait_viewed(0.0)  # nobody on the tap yet: puts are not copied
        for i in range(3):
            publisher.put(bytes([200 + i]))
        b.subscribe(keys.viz_tap_prefix(SESSION) + "/**",
                    lambda r: (tapped.append(r.payload), len(tapped) == 3 and all_in.set()))
        assert publisher.wait_viewed(WAIT_S)
        for i in range(12):
            publisher.put(bytes([i]))
        assert all_in.wait(WAIT_S)
        publisher.undeclare()
    assert tapped == [bytes([0]), bytes([4]), bytes([8])]  # the first put after joining, then every 4th
    assert everything and all(everything.count(p) == 1 for p in everything)  # `**` never takes a tap copy


def test_received_reads_its_key_from_the_sample_only_when_asked():
    class Sample:
        reads = 0

        @property
        def key_expr(self):
            Sample.reads += 1
            return "hil/s/plant/measurement"

    r = Received(None, b"x", 1, Sample())
    assert Sample.reads == 0  # the control path never pays for the key
    assert r.key == "hil/s/plant/measurement" and r.key == "hil/s/plant/measurement"
    assert Sample.reads == 1
    assert Received("a/b", b"", 0).key == "a/b"


def test_a_kernel_cap_on_send_buffers_is_warned_of_when_it_cannot_hold_a_lease_of_traffic():
    from hil.transport.config import tls_send_buffer_warning

    assert tls_send_buffer_warning(4 * 1024 * 1024, 1000) is None  # this machine kind's default: 8 MiB
    assert tls_send_buffer_warning(4 * 1024 * 1024, 10_000) is None  # 28 s of traffic
    warning = tls_send_buffer_warning(212_992, 1000)  # a common distribution default: 416 KiB, 1.4 s
    assert warning is not None and "net.core.wmem_max = 212992 B" in warning and "1000 ms lease" in warning
