"""Sessions across hosts: network namespaces made by the test, agents, `hil up` / `hil down`.

The module makes three hosts (ops, ctl, rig) with their own addresses, veth links and a bridge
(tests/netns_support.py), a router on ops and an agent on each host, once; every test runs its own
session (its own name, manifest and recording) through them, and stops what it started itself.
Skipped with the reason when that is not possible (not root, no `ip`).
"""
from __future__ import annotations

import json
import os
import re

import numpy as np
import pytest

from hil.recording.reader import open_recording
from netns_support import lab_module, per_test  # noqa: F401  (fixture)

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
    themselves; valves stay neutral until an operator `hil arm`."""
    manifest = lab.manifest(name="linkcut", time_mode="real-time", duration_s=15.0)  # room for a slow reconnect and re-arm
    up = lab.hil("ops", "up", str(manifest))
    # Before session time 0 every service's clock is checked against the runner's, across hosts (the
    # namespaces share one kernel, so one clock and one host name: the offsets are ~0, and it runs).
    clocks = {up.wait_line(r"^clock (\w+)@\S+: ([-+][0-9.]+) ms", 90).groups() for _ in range(4)}
    assert {s for s, _ in clocks} == {"recorder", "controller", "platform", "plant"}, clocks
    up.wait_line(r"^armed", 30)
    while float(up.wait_line(r"^progress t=([0-9.]+)", 30).group(1)) < 1.0:
        pass
    lab.net.link_down("rig")
    up.wait_line(r"^plant readiness token gone", 10)  # the lease (1 s) runs out
    lab.net.link_up("rig")
    up.wait_line(r"^plant ready again", 20)  # reconnected by itself
    t_ready = float(up.wait_line(r"^progress t=([0-9.]+)", 10).group(1))
    arm = lab.hil("ops", "arm", "--connect", lab.endpoint(), "--session", "linkcut")
    assert arm.finish(30) == 0, arm.output()
    assert "armed" in arm.output()
    code = up.finish(90)
    # The cut is no plan of the scenario: hil up's verdict says so and fails the session, and nothing else
    # failed (a loaded host may add missed deadlines beyond session.max_missed_fraction: also the verdict's).
    failed = [line for line in up.output().splitlines() if line.startswith("hil up: FAILED: ")]
    assert code == 1 and failed, up.output()
    assert failed[0].startswith("hil up: FAILED: SAFE at t = ") and "by no plan of the scenario" in failed[0], failed
    assert all("by no plan" in line or "deadlines" in line for line in failed), failed
    # The summary line: SAFE once or more (a loaded host may stall the loop again after the re-arm).
    assert re.search(r"^hil up: (went SAFE \d+ time\(s\), first at|ended SAFE at) t = ", up.output(), re.M), up.output()
    rec = open_recording(lab.tmp / "linkcut.mcap")
    states = rec.stream("hil/linkcut/plant/state")
    # Nothing of the cut is lost: what rig published while cut off reached the file once it healed. Away
    # from the cut a loaded host may drop a real-time sample the recovery cannot ask for any more (seen at
    # t = 13.5 s of 15, with one busy process): such a hole must be stated in the file, never silent.
    loss = json.loads(rec.metadata.get("hil.sync", {}).get("loss", "{}"))
    stated = {(g["topic"], g["first_seq"], g["last_seq"]) for g in loss.get("gaps", [])}
    cut_window = (0.5, t_ready + 2.0)  # the link went down at t >= 1 s; the recovery is done a second after
    for stream in ("plant/state", "plant/measurement"):
        recorded = rec.stream(f"hil/linkcut/{stream}")
        order = np.argsort(np.asarray(recorded["header.seq"]))
        seq, t_s = np.asarray(recorded["header.seq"])[order], np.asarray(recorded["header.t"])[order]
        holes = [(int(seq[i]) + 1, int(seq[i + 1]) - 1, float(t_s[i]), float(t_s[i + 1]))
                 for i in np.flatnonzero(np.diff(seq) != 1)]
        in_cut = [h for h in holes if h[3] >= cut_window[0] and h[2] <= cut_window[1]]
        silent = [h for h in holes if (f"hil/linkcut/{stream}", h[0], h[1]) not in stated]
        assert len(seq) and not in_cut and not silent, (
            f"{stream}: holes (first, last seq, t before, t after) {holes}, in the cut {in_cut}, not stated "
            f"{silent}; cut at t ~ 1 s, ready again at t = {t_ready}; hil.sync loss: {loss}")
    assert not [e.detail for e in rec.stream("hil/linkcut/events")
                if e.kind == "recording_loss" and cut_window[0] <= e.header.t <= cut_window[1]]
    # Scheduled as hil run schedules a real-time session (the manifest's default), each on its own host.
    scheduling = {e.source: e.detail for e in rec.stream("hil/linkcut/events") if "real-time scheduling:" in e.detail}
    assert set(scheduling) == {"recorder", "controller", "platform", "plant"}, scheduling
    if os.geteuid() == 0:  # the tests' hosts allow it (CI runs as root)
        assert "SCHED_FIFO 50" in scheduling["plant"] and "SCHED_FIFO 40" in scheduling["recorder"], scheduling
    t = np.asarray(states["header.t"])
    arm_state = np.asarray(list(states["arm_state"]))
    u = np.abs(np.asarray(states["u_applied"])).sum(axis=1)
    safe_after_cut = (arm_state == "SAFE") & (t >= t_ready - 0.5)
    assert safe_after_cut.any(), "the adapter was not SAFE after the link returned"
    first_safe = t[safe_after_cut][0]
    rearmed = (arm_state == "ARMED") & (t > first_safe)
    assert rearmed.any(), "actuation did not resume after hil arm"
    t_rearm = t[rearmed][0]
    assert np.all(arm_state[(t >= first_safe) & (t < t_rearm)] == "SAFE")  # nothing re-armed by itself
    assert np.all(u[(t >= first_safe) & (t < t_rearm)] == 0.0)
    armed_events = [e for e in rec.stream("hil/linkcut/events") if e.source == "plant" and e.kind == "armed"]
    assert len(armed_events) >= 2, [e.detail for e in armed_events]  # hil up's arm, then the operator's
    if not np.any(u[rearmed] > 0.0):
        stale = [e.detail for e in rec.stream("hil/linkcut/events")
                 if e.source == "plant" and e.kind == "safe_entered" and e.header.t > t_rearm]
        if stale and all(d.startswith("stale_command") for d in stale):
            pytest.skip(f"the loaded host stalled the loop right after the re-arm (deadman): {stale[0]}")
        raise AssertionError("ARMED again but no valve command applied")
