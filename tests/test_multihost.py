"""Sessions across hosts: network namespaces made by the test, agents, `hil up` / `hil down`.

The module makes three hosts (ops, ctl, rig) with their own addresses, veth links and a bridge
(tests/netns_support.py), a router on ops and an agent on each host, once; every test runs its own
session (its own name, manifest and recording) through them, and stops what it started itself.
Skipped with the reason when that is not possible (not root, no `ip`).
"""
from __future__ import annotations

import pytest

from hil.recording.reader import open_recording
from netns_support import check_link_cut, lab_module, per_test  # noqa: F401  (fixture)

pytestmark = [pytest.mark.slow, pytest.mark.netns]
DT = 0.005
FAR_PORT = 7448


@pytest.fixture(scope="module")
def plain_lab(lab_module):
    """The plain profile: the lab's router (site "lab") on ops, an agent on every host, for the whole module."""
    lab_module.start_router()
    lab_module.start_agents()
    return lab_module


@pytest.fixture
def lab(plain_lab):
    yield from per_test(plain_lab)


def test_up_refuses_before_anything_starts(lab):
    # A host with no agent (the manifest places the plant on "spare", which runs none).
    no_agent = lab.manifest(name="noagent", placement={"ops": ["recorder"], "ctl": ["controller", "platform"],
                                                       "spare": ["plant"]})
    bad = lab.manifest(name="twice", placement={"ops": ["recorder", "plant"], "ctl": ["controller", "platform"],
                                                "rig": ["plant"]})
    # A router of the manifest that is not running (or not linked): named, before anything starts.
    no_router = lab.manifest(name="norouter", routers=f'[routers.lab]\nhost = "ops"\nlisten = ["{lab.endpoint()}"]\n'
                             f'[routers.far]\nhost = "rig"\nlisten = ["tcp/{lab.net.address("rig")}:{FAR_PORT}"]\n'
                             f'connect = ["{lab.endpoint()}"]\n')
    ups = {path: lab.hil("ops", "up", str(path)) for path in (no_agent, bad, no_router)}  # in parallel
    for up in ups.values():
        assert up.finish(60) == 2, up.output()
        assert "started" not in up.output(), up.output()
    assert "no agent answering for host spare" in ups[no_agent].output(), ups[no_agent].output()
    assert "hosts.rig.services: service 'plant' is placed twice" in ups[bad].output(), ups[bad].output()
    out = ups[no_router].output()
    assert f"router 'far' (host rig, listen tcp/{lab.net.address('rig')}:{FAR_PORT}): not seen (seen: lab)" in out, out
    assert "router 'lab'" not in out, out


def test_lockstep_session_across_three_hosts_recorded_on_one(lab):
    """The plant's host attaches to a second router (site "far", on rig) chained to the lab's:
    `hil up` sees both routers' tokens through the chain, and the session runs across it."""
    far = f"tcp/{lab.net.address('rig')}:{FAR_PORT}"
    lab.start_router(host="rig", port=FAR_PORT, site="far", connect=lab.endpoint())
    routers = (f'[routers.lab]\nhost = "ops"\nlisten = ["{lab.endpoint()}"]\n'
               f'[routers.far]\nhost = "rig"\nlisten = ["{far}"]\nconnect = ["{lab.endpoint()}"]\n')
    manifest = lab.manifest(name="lockstep", time_mode="lockstep", duration_s=2.0, routers=routers,
                            connect={"rig": far})
    up = lab.hil("ops", "up", str(manifest))
    up.wait_line(r"^routers seen: far, lab$", 30)
    started = [up.wait_line(r"^started (\w+) on (\w+)", 60).groups() for _ in range(4)]
    assert started[0] == ("recorder", "ops") and started[-1] == ("controller", "ctl")  # dependency order
    assert set(started) == {("recorder", "ops"), ("plant", "rig"), ("platform", "ctl"), ("controller", "ctl")}
    up.wait_line(r"^all services ready", 60)
    up.wait_line(r"^finished: 400/400 ticks", 60)
    assert up.finish(60) == 0, up.output()
    assert "hil up: ended ARMED; armed 100.0 % of the session" in up.output(), up.output()  # the verdict
    rec = open_recording(lab.tmp / "lockstep.mcap")
    states = rec.stream("hil/lockstep/plant/state")
    assert list(states["header.seq"]) == list(range(400))  # every tick, recorded on ops
    commands = rec.stream("hil/lockstep/controller/command")
    assert list(commands["header.seq"]) == list(range(400))
    assert set(states["arm_state"]) == {"ARMED"}
    # Nothing of the session is left running: the agents report no process of it.
    status = lab.hil("ops", "status", "--manifest", str(manifest))
    status.finish(30)
    out = status.output()
    assert "host rig: agent up; plant not started" in out and "host ctl: agent up;" in out, out


def test_link_cut_makes_plant_safe_and_only_rearm_resumes(lab):
    """rig's link down mid-run: the adapter goes SAFE; back up: services reconnect and report ready by
    themselves; valves stay neutral until an operator `hil arm`; the cut loses nothing from the file."""
    check_link_cut(lab, lab.manifest(name="linkcut", time_mode="real-time", duration_s=15.0), "linkcut")
