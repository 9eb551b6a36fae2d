"""The launch cores without processes: manifest validation, start order, restart policy, agent protocol."""
from __future__ import annotations

import os
import random
import signal

import pytest

from hil.config import ConfigError
from hil.launch import protocol as proto
from hil.launch.manifest import load_manifest, parse_manifest
from hil.launch.policy import (
    PolicyError,
    RestartPolicy,
    effective_policy,
    restarted_out,
    service_argv,
    should_restart,
    start_levels,
)
from hil.testing.delay_relay import delivery_time_s

GOOD = {
    "session": {"name": "lab", "time_mode": "lockstep"},
    "operator": {"connect": ["tcp/10.0.0.1:7447"]},
    "routers": {"lab": {"host": "ops", "listen": ["tcp/10.0.0.1:7447"]}},
    "hosts": {"ops": {"connect": ["tcp/10.0.0.1:7447"], "services": ["recorder"]},
              "ctl": {"connect": ["tcp/10.0.0.1:7447"], "services": ["controller", "platform"]},
              "rig": {"connect": ["tcp/10.0.0.1:7447"], "services": ["plant"]}},
}


def patched(path: tuple, value) -> dict:
    import copy

    data = copy.deepcopy(GOOD)
    node = data
    for key in path[:-1]:
        node = node.setdefault(key, {})
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


def test_the_shipped_manifests_load():
    for name in ("lab-3hosts.toml", "lab-3hosts-secure.toml"):
        m = load_manifest(f"deploy/manifests/{name}")
        assert {p.host for p in m.placements.values()} == {"ops", "ctl", "rig"}


def test_a_good_manifest_places_every_service():
    m = parse_manifest(GOOD, "m.toml")
    assert m.placements["plant"].host == "rig" and m.placements["recorder"].out == "out/lab.mcap"
    assert m.hosts_in_use() == ["ctl", "ops", "rig"]


@pytest.mark.parametrize("path, value, message", [
    (("routers", "lab", "host"), "nowhere", r"m.toml: routers.lab.host: unknown host 'nowhere'"),
    (("hosts", "rig", "services"), ["plant", "recorder"], r"hosts.rig.services: service 'recorder' is placed twice"),
    (("hosts", "rig", "services"), [], r"m.toml: hosts: no host runs plant"),
    (("hosts", "rig", "services"), ["plnt"], r"hosts.rig.services: unknown service 'plnt'"),
    (("services", "plant", "restart"), "on-failure", r"services.plant.restart: plant drives actuators"),
    (("services", "controller", "out"), "x.mcap", r"services.controller.out: only the recorder"),
    (("hosts", "rig", "speed"), 3, r"hosts.rig.speed: unknown key"),
    (("session", "time_mode"), "fast", r"session.time_mode: expected one of"),
    (("operator", "connect"), ["10.0.0.1:7447"], r"operator.connect: connect endpoint '10.0.0.1:7447'"),
    (("operator",), None, r"m.toml: operator: missing required table"),
    (("services", "plant", "priority"), 120, r"services.plant.priority: .*120"),
    (("services", "plant", "cpus"), [-1], r"services.plant.cpus: \[-1\]: expected CPU numbers >= 0"),
    (("hosts", "rig", "rt_priority"), "yes", r"hosts.rig.rt_priority: expected"),
])
def test_manifest_errors_name_the_file_and_key(path, value, message):
    with pytest.raises(ConfigError, match=message):
        parse_manifest(patched(path, value), "m.toml")


def test_real_time_services_are_scheduled_as_hil_run_schedules_them_unless_the_manifest_opts_out():
    """Real time: every service gets SCHED_FIFO by hil.session.scheduling's rule, pinned on its own host
    (--cpu auto) unless the manifest names CPUs; the most specific of service, host and session decides."""
    from hil.launch.up import service_flags

    real_time = patched(("session", "time_mode"), "real-time")
    m = parse_manifest(real_time, "m.toml")
    assert m.placements["plant"].rt_flags == ("--rt-priority", "50", "--cpu", "auto")
    assert m.placements["controller"].rt_flags == ("--rt-priority", "50", "--cpu", "auto")
    assert m.placements["recorder"].rt_flags == ("--rt-priority", "40")  # below the loop, unpinned
    assert service_flags(m, "plant")[-4:] == ["--rt-priority", "50", "--cpu", "auto"]
    assert all(not p.rt_flags for p in parse_manifest(GOOD, "m.toml").placements.values())  # lockstep: none
    real_time["hosts"]["ctl"]["rt_priority"] = False
    real_time["services"] = {"controller": {"rt_priority": True, "priority": 60, "cpus": [0, 1]}}
    m = parse_manifest(real_time, "m.toml")
    assert m.placements["platform"].rt_flags == ()  # its host's opt-out
    assert m.placements["controller"].rt_flags == ("--rt-priority", "60", "--cpu", "0", "--cpu", "1")
    real_time["session"]["rt_priority"] = False
    m = parse_manifest(real_time, "m.toml")
    assert m.placements["plant"].rt_flags == () and m.placements["controller"].rt_flags != ()


@pytest.mark.parametrize("service, allowed, expected", [
    ("controller", {0, 1}, [0]), ("plant", {0, 1}, [1]), ("platform", {0, 1}, [1]), ("recorder", {0, 1}, []),
    ("controller", {3}, [3]), ("plant", {3}, [3]), ("plant", {2, 5, 7}, [7]),
])
def test_the_scheduling_rule_keeps_plant_and_controller_apart_where_it_can(service, allowed, expected):
    from hil.session.scheduling import default_cpus

    assert default_cpus(service, allowed) == expected


def test_cpu_auto_resolves_on_the_services_own_host():
    import os

    from services._shell import resolve_cpus

    mine = sorted(os.sched_getaffinity(0))
    assert resolve_cpus("controller", ["auto"]) == [mine[0]] and resolve_cpus("plant", ["auto"]) == [mine[-1]]
    assert resolve_cpus("plant", [0, 1]) == [0, 1]


def test_start_order_follows_dependencies():
    assert start_levels(["controller", "plant", "platform", "recorder"]) == [["recorder"], ["plant", "platform"],
                                                                           ["controller"]]
    # ship to ship: the target's generator at the platform's level, before the controller that follows it
    assert start_levels(["controller", "target", "plant", "platform", "recorder"]) == [
        ["recorder"], ["plant", "platform", "target"], ["controller"]]
    assert start_levels(["controller"]) == [["controller"]]


@pytest.mark.parametrize("service, asked, code, restarts, stopping, expected", [
    ("controller", RestartPolicy("on-failure", 2), 1, 0, False, True),
    ("controller", RestartPolicy("on-failure", 2), 1, 2, False, False),  # budget used
    ("controller", RestartPolicy("on-failure", 2), 0, 0, False, False),  # a clean exit
    ("controller", RestartPolicy("on-failure", 2), -15, 0, True, False),  # asked to stop
    ("plant", RestartPolicy("on-failure", 5), 1, 0, False, False),  # actuators: never
    ("platform", RestartPolicy("on-failure", 5), -9, 0, False, False),
    ("target", RestartPolicy("on-failure", 5), 1, 0, False, False),  # the second platform's: never either
])
def test_restart_policy(service, asked, code, restarts, stopping, expected):
    assert should_restart(effective_policy(service, asked), code, restarts, stopping) is expected


def test_service_argv_refuses_what_is_not_a_service_flag():
    assert service_argv("py", "plant", ["--session", "s"]) == ["py", "-m", "services.plant_adapter", "--session", "s"]
    with pytest.raises(PolicyError, match="unknown service 'sh'"):
        service_argv("py", "sh", [])
    with pytest.raises(PolicyError, match="flag '--exec' is not allowed"):
        service_argv("py", "plant", ["--exec", "rm"])
    assert restarted_out("out/lab.mcap", 2) == "out/lab.restart2.mcap"


SHIP_TO_SHIP = patched(("hosts", "ctl", "services"), ["controller", "platform", "target"])


def test_a_ship_to_ship_manifest_places_the_target_as_hil_run_starts_it():
    """"target" is a service a manifest may place: the target's generator's module, the session's flags
    as every service's, never restarted, and in real time scheduled as the platform's generator is."""
    from hil.launch.up import service_flags
    from hil.session.scheduling import rt_flags

    m = parse_manifest(SHIP_TO_SHIP, "m.toml")
    assert m.placements["target"].host == "ctl" and m.placements["target"].restart == RestartPolicy("never", 0)
    assert service_flags(m, "target") == service_flags(m, "platform")  # same host, same session: same flags
    argv = service_argv("py", "target", service_flags(m, "target"))
    assert argv[:3] == ["py", "-m", "services.target_generator"]
    real_time = patched(("session", "time_mode"), "real-time")
    real_time["hosts"]["ctl"]["services"] = ["controller", "platform", "target"]
    m = parse_manifest(real_time, "m.toml")
    assert m.placements["target"].rt_flags == m.placements["platform"].rt_flags == tuple(rt_flags("platform"))
    assert m.placements["target"].rt_flags == ("--rt-priority", "45", "--cpu", "auto")  # a notch below the loop
    real_time["services"] = {"target": {"restart": "on-failure"}}
    with pytest.raises(ConfigError, match=r"m.toml: services.target.restart: target drives actuators"):
        parse_manifest(real_time, "m.toml")


def test_the_target_is_placed_exactly_when_the_scenario_is_ship_to_ship():
    from hil.launch.manifest import check_target_placement

    check_target_placement(parse_manifest(SHIP_TO_SHIP, "m.toml"), "ship-to-ship", True)
    check_target_placement(parse_manifest(GOOD, "m.toml"), "paper-c", False)
    with pytest.raises(ConfigError, match=r"^m.toml: hosts: no host runs target: scenario 'ship-to-ship' is ship "
                                          r"to ship \(\[target\]\) and needs the target's generator"):
        check_target_placement(parse_manifest(GOOD, "m.toml"), "ship-to-ship", True)
    with pytest.raises(ConfigError, match=r"^m.toml: hosts.ctl.services: service 'target' placed, but scenario "
                                          r"'paper-c' has no \[target\]"):
        check_target_placement(parse_manifest(SHIP_TO_SHIP, "m.toml"), "paper-c", False)


@pytest.mark.parametrize("scenario, services, message", [
    ("ship-to-ship", ["controller", "platform"], "hosts: no host runs target: scenario 'ship-to-ship'"),
    ("paper-c", ["controller", "platform", "target"], "hosts.ctl.services: service 'target' placed, but scenario "
                                                      "'paper-c' has no [target]"),
])
def test_hil_up_refuses_a_target_placement_that_does_not_fit_its_scenario_in_one_line(tmp_path, scenario, services,
                                                                                      message):
    """Before anything is joined or started (the operator's endpoint is a closed port): exit 2, one line."""
    import json

    from hil_process import hil_in_process

    path = tmp_path / "m.toml"
    path.write_text(f'[session]\nname = "s2s"\nscenario = "{scenario}"\ntime_mode = "lockstep"\n'
                    f'[operator]\nconnect = ["tcp/127.0.0.1:9"]\n'
                    f'[hosts.ops]\nconnect = ["tcp/127.0.0.1:9"]\nservices = ["recorder", "plant"]\n'
                    f'[hosts.ctl]\nconnect = ["tcp/127.0.0.1:9"]\nservices = {json.dumps(services)}\n')
    done = hil_in_process("up", str(path))
    assert done.returncode == 2 and done.stdout == "", done.stdout + done.stderr
    assert done.stderr.startswith(f"hil up: {path}: {message}") and done.stderr.count("\n") == 1, done.stderr


def test_protocol_round_trip_and_errors():
    req = proto.StartRequest("lab", "controller", ("--session", "lab"), RestartPolicy("on-failure", 3))
    assert proto.decode_request(proto.encode(req)) == req
    stop = proto.StopRequest("lab", ("plant",), 4.0)
    assert proto.decode_request(proto.encode(stop)) == stop
    assert proto.decode_request(proto.encode(proto.StatusRequest())) == proto.StatusRequest()
    with pytest.raises(proto.ProtocolError, match="op 'reboot'"):
        proto.decode_request(b'{"op": "reboot"}')
    with pytest.raises(proto.ProtocolError, match="not JSON"):
        proto.decode_request(b"\xff")
    with pytest.raises(proto.ProtocolError, match="unknown fields"):
        proto.decode_request(b'{"op": "status", "x": 1}')
    ev = proto.ProcessEvent("rig", "lab", "plant", "exited", 42, 1, detail="never restarted")
    assert proto.decode_event(proto.encode(ev)) == ev


def test_relay_delivery_keeps_order_and_adds_the_delay():
    rng = random.Random(1)
    previous = 0.0
    for read in [0.0, 0.0001, 0.0002, 0.01]:
        due = delivery_time_s(read, 0.001, 0.0005, previous, rng)
        assert due >= previous and read + 0.001 <= due <= max(previous, read + 0.0015)
        previous = due


def test_the_agent_forwards_a_services_heartbeats_as_preparing_events(tmp_path):
    """A service still compiling says so on stderr (hil.session.heartbeat); its agent publishes each such
    line as a "preparing" event, which `hil up`'s readiness wait takes as progress, and keeps them out of
    the stderr tail it reports on an exit."""
    import threading

    from hil.launch.agent import Supervisor

    child = tmp_path / "python"  # stands in for the interpreter: the agent runs `<python> -m <module> ...`
    child.write_text("#!/bin/sh\necho \"preparing plant: compiling the plant's kernels, 2 s\" >&2\n"
                     "echo 'plant: an ordinary line' >&2\nexit 3\n")
    child.chmod(0o755)
    events: list[proto.ProcessEvent] = []
    exited = threading.Event()

    def publish(payload: bytes) -> None:
        event = proto.decode_event(payload)  # what goes out decodes: the kind is one of EVENT_KINDS
        events.append(event)
        if event.kind == "exited":
            exited.set()

    agent = Supervisor("rig", tmp_path, publish, python=str(child))
    reply = agent.start(proto.StartRequest("lab", "plant", ()))
    assert reply.ok, reply.error
    assert exited.wait(30), [e.kind for e in events]
    assert [(e.kind, e.detail) for e in events if e.kind == "preparing"] == [
        ("preparing", "compiling the plant's kernels, 2 s")]
    assert events[-1].exit_code == 3 and events[-1].stderr_tail == ("plant: an ordinary line",)
    agent.stop_everything(timeout_s=5.0)


def test_the_loop_runs_above_what_feeds_it_and_the_recorder_below_both():
    from hil.session.scheduling import FEED_PRIORITY, RECORDER_PRIORITY, RT_PRIORITY, default_priority, thread_priority

    assert default_priority("plant") == default_priority("controller") == RT_PRIORITY
    assert RT_PRIORITY > default_priority("platform") == FEED_PRIORITY > default_priority("recorder") == RECORDER_PRIORITY
    assert thread_priority(RT_PRIORITY, "health") == FEED_PRIORITY  # housekeeping never holds the loop's CPU
    assert thread_priority(RT_PRIORITY, None) == thread_priority(RT_PRIORITY, "MainThread") == RT_PRIORITY
    assert thread_priority(RECORDER_PRIORITY, "health") == RECORDER_PRIORITY  # never raised


def test_real_time_links_the_loop_peer_to_peer_and_lockstep_keeps_the_router():
    from hil.session.processes import default_loop_link, peer_args

    assert default_loop_link("real-time") == "peer" and default_loop_link("lockstep") == "router"
    ends = {"plant": "tcp/127.0.0.1:1", "controller": "tcp/127.0.0.1:2"}
    assert peer_args("peer", "plant", ends, []) == ["--mode", "peer", "--listen", ends["plant"]]
    assert peer_args("peer", "controller", ends, ["plant"]) == ["--mode", "peer", "--connect", ends["plant"]]
    assert peer_args("peer", "platform", ends, ["plant", "controller"]) == []  # the rest stay the router's clients


def test_an_agent_holds_the_hosts_real_time_lease_for_one_session_at_a_time(tmp_path, monkeypatch):
    """A real-time start takes this host's lease for its session (hil.session.rt_lease), the session's other
    services share it, another session's real-time start is refused naming the holder, and the lease is
    dropped when the session's last service here is stopped or exits."""
    import threading

    from hil.launch.agent import Supervisor
    from hil.session.rt_lease import HostBusy, RealTimeLease, read_holder

    lease = tmp_path / "rt.lock"
    monkeypatch.setenv("HIL_RT_LEASE_FILE", str(lease))
    child = tmp_path / "python"  # stands in for the interpreter: runs until it is signalled
    child.write_text("#!/bin/sh\nexec sleep 600\n")
    child.chmod(0o755)
    exited = threading.Event()
    agent = Supervisor("rig", tmp_path, lambda p: exited.set() if proto.decode_event(p).kind == "exited" else None,
                       python=str(child))
    rt = ("--rt-priority", "50")
    try:
        assert agent.start(proto.StartRequest("a", "plant", rt)).ok
        assert agent.start(proto.StartRequest("a", "controller", rt)).ok  # the same session shares it
        assert read_holder(lease).session == "a"
        with pytest.raises(HostBusy):
            RealTimeLease("elsewhere", lease).acquire()  # a `hil run --rt-priority` on this host is refused
        refused = agent.start(proto.StartRequest("b", "plant", rt))
        assert not refused.ok and "another real-time session" in refused.error and "session 'a'" in refused.error
        assert agent.start(proto.StartRequest("b", "recorder", ())).ok  # no real-time scheduling: no lease
        agent.stop(proto.StopRequest("a", ("controller",), 5.0))
        assert read_holder(lease).session == "a"  # its plant still runs
        agent.stop(proto.StopRequest("a", None, 5.0))
        RealTimeLease("next", lease).acquire().release()  # free again
        assert agent.start(proto.StartRequest("b", "plant", rt)).ok
        os.kill(next(m.process.pid for (s, n), m in agent.procs.items() if (s, n) == ("b", "plant")), signal.SIGKILL)
        assert exited.wait(30)  # the plant is never restarted: session b has no real-time service left here
        RealTimeLease("next", lease).acquire().release()
    finally:
        agent.stop_everything(timeout_s=5.0)


def test_every_service_hil_up_can_place_has_a_role_in_the_secure_profile():
    """A service the agents start must be able to publish its own streams under the secure profile: its user in
    the router's subjects, a rule for hil/*/<service>/** and its tokens, and a role the dev certificates make."""
    from pathlib import Path

    from hil.launch.policy import SERVICE_NAMES

    deploy = Path(__file__).resolve().parents[1] / "deploy"
    router = (deploy / "zenoh" / "router-secure.json5").read_text()
    roles = next(line for line in (deploy / "make-dev-certs.sh").read_text().splitlines() if line.startswith("roles="))
    for service in SERVICE_NAMES:
        assert f'{{ id: "{service}", usernames: ["{service}"] }}' in router, service
        assert f'"hil/*/{service}/**"' in router and f'"hil/*/@live/{service}"' in router, service
        assert f'{{ id: "{service}", rules: ["{service}-own"' in router, service
        assert service in roles.split('"')[1].split(), (service, roles)


def test_a_restarted_agent_adopts_the_services_its_predecessor_left_running(tmp_path):
    """Agent A (a process of its own) starts two services and is killed -9; agent B, with the same state
    directory, adopts both (each one announced), reads their stderr again, reports them running, and stops
    them: the processes are gone. A recorded pid whose start time differs (a reused pid) is not adopted; a state
    file whose agent still runs, or a garbage one, gives one line and adopts nothing."""
    import json
    import subprocess
    import sys
    import threading

    import psutil

    from hil.launch.agent import Supervisor
    from hil.launch.agent_state import state_path

    child = tmp_path / "python"  # stands in for the interpreter: says it is alive on stderr until it is signalled
    child.write_text("#!/bin/sh\ntrap '' PIPE\nwhile :; do echo \"preparing $2: alive\" >&2; sleep 0.2; done\n")
    child.chmod(0o755)
    agent_a = (f"import json, os, signal; from pathlib import Path; from hil.launch import protocol as proto\n"
               f"from hil.launch.agent import Supervisor; from hil.launch.policy import RestartPolicy\n"
               f"a = Supervisor('rig', Path({str(tmp_path)!r}), lambda p: None, python={str(child)!r})\n"
               f"assert a.start(proto.StartRequest('lab', 'recorder', ('--out', 'x.mcap'))).ok\n"
               f"assert a.start(proto.StartRequest('lab', 'controller', (), RestartPolicy('on-failure', 2))).ok\n"
               f"print(json.dumps({{p.service: p.pid for p in a.infos()}}), flush=True)\n"
               f"os.kill(os.getpid(), signal.SIGKILL)\n")
    done = subprocess.run([sys.executable, "-c", agent_a], capture_output=True, text=True, timeout=60)
    assert done.returncode == -signal.SIGKILL, done.stderr
    pids = json.loads(done.stdout)
    events: list[proto.ProcessEvent] = []
    heard = {"recorder": threading.Event(), "controller": threading.Event()}

    def publish(payload: bytes) -> None:
        event = proto.decode_event(payload)
        events.append(event)
        if event.kind == "preparing":
            heard[event.service].set()

    lines: list[str] = []
    b = Supervisor("rig", tmp_path, publish, python=str(child), say=lines.append)
    try:
        adopted = b.adopt()
        b.announce(adopted)
        assert sorted(m.service for m in adopted) == ["controller", "recorder"], lines
        assert sorted((e.kind, e.service, e.pid) for e in events if e.kind == "adopted") == [
            ("adopted", "controller", pids["controller"]), ("adopted", "recorder", pids["recorder"])]
        assert all(h.wait(30) for h in heard.values()), events  # their stderr reaches the new agent
        status = {p.service: p for p in proto.decode_reply(b.handle(proto.encode(proto.StatusRequest()))).processes}
        assert {s: (p.state, p.pid, p.adopted) for s, p in status.items()} == {
            s: ("running", pid, True) for s, pid in pids.items()}
        assert status["controller"].restart_policy == "on-failure" and status["recorder"].exit_code is None
        reply = b.stop(proto.StopRequest("lab", None, 5.0))
        assert {(p.service, p.state, p.exit_code) for p in reply.processes} == {
            ("recorder", "exited", None), ("controller", "exited", None)}  # stopped; their codes are unknown
        assert not any(psutil.pid_exists(pid) and psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
                       for pid in pids.values())
    finally:
        b.stop_everything(timeout_s=5.0)

    c = Supervisor("rig", tmp_path, lambda p: None, python=str(child), say=lambda _line: None)
    try:
        assert c.start(proto.StartRequest("lab", "recorder", ())).ok
        pid = c.infos()[0].pid
        path = state_path(tmp_path, "rig")
        state = json.loads(path.read_text())
        state["services"][0]["create_time_s"] -= 5.0  # the pid is another process's now
        path.write_text(json.dumps(state))
        lines.clear()
        d = Supervisor("rig", tmp_path, lambda p: None, python=str(child), say=lines.append)
        assert d.adopt() == [] and d.infos() == ()
        assert lines == [f"hil agent rig: recorder of session lab (pid {pid}) is gone"], lines
        state["agent"] = {"pid": pid, "create_time_s": psutil.Process(pid).create_time()}  # a writer that still runs
        path.write_text(json.dumps(state))
        lines.clear()
        assert Supervisor("rig", tmp_path, lambda p: None, python=str(child), say=lines.append).adopt() == []
        assert len(lines) == 1 and f"still runs (pid {pid})" in lines[0], lines
        path.write_text("{not json")
        lines.clear()
        assert Supervisor("rig", tmp_path, lambda p: None, python=str(child), say=lines.append).adopt() == []
        assert len(lines) == 1 and "not JSON" in lines[0] and lines[0].endswith("adopting nothing"), lines
    finally:
        c.stop_everything(timeout_s=5.0)
