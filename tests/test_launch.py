"""The launch cores without processes: manifest validation, start order, restart policy, agent protocol."""
from __future__ import annotations

import random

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
])
def test_manifest_errors_name_the_file_and_key(path, value, message):
    with pytest.raises(ConfigError, match=message):
        parse_manifest(patched(path, value), "m.toml")


def test_start_order_follows_dependencies():
    assert start_levels(["controller", "plant", "platform", "recorder"]) == [["recorder"], ["plant", "platform"],
                                                                           ["controller"]]
    assert start_levels(["controller"]) == [["controller"]]


@pytest.mark.parametrize("service, asked, code, restarts, stopping, expected", [
    ("controller", RestartPolicy("on-failure", 2), 1, 0, False, True),
    ("controller", RestartPolicy("on-failure", 2), 1, 2, False, False),  # budget used
    ("controller", RestartPolicy("on-failure", 2), 0, 0, False, False),  # a clean exit
    ("controller", RestartPolicy("on-failure", 2), -15, 0, True, False),  # asked to stop
    ("plant", RestartPolicy("on-failure", 5), 1, 0, False, False),  # actuators: never
    ("platform", RestartPolicy("on-failure", 5), -9, 0, False, False),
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
