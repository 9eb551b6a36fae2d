"""Hosts in network namespaces for the multi-host tests (no tests here).

`lab_module` fixture: three hosts (ops, ctl, rig) in namespaces of their own, with addresses on
a private /24, veth links and a bridge (hil.testing.netns), made once per test module; a module's own
fixture starts the router on ops and an agent on each host once, and its tests share them, each
with a session (and manifest, recording) of its own name. What a test starts itself (`Lab.run`
inside the test) is stopped when that test ends; everything is removed at the module's
teardown, whatever happened. Processes are waited on through the lines they print, with
timeouts; nothing sleeps for synchronisation.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hil_process import ROOT, LineProcess

from hil.recording.reader import open_recording
from hil.testing import netns

PY = sys.executable
HOSTS = ("ops", "ctl", "rig")
ROUTER_PORT = 7447


class Proc(LineProcess):
    """A process in a namespace (argv from `NamespaceHosts.argv`) with its output collected."""

    def send(self, line: str) -> None:
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()

    def output(self) -> str:
        return "".join(self.stdout) + self.stderr

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


class Lab:
    """Three namespaced hosts; `start_router`, `start_agents`, `manifest`, `hil` run things on them."""

    def __init__(self, net: netns.NamespaceHosts, tmp: Path):
        self.net, self.tmp = net, tmp
        self.procs: list[Proc] = []
        self.router_config: str | None = None
        self.scheme = "tcp"

    def endpoint(self, host: str = "ops", port: int = ROUTER_PORT) -> str:
        return f"{self.scheme}/{self.net.address(host)}:{port}"

    def run(self, host: str, argv: list[str], env: dict[str, str] | None = None, stdin: bool = False) -> Proc:
        proc = Proc(self.net.argv(host, argv), env, stdin)
        self.procs.append(proc)
        return proc

    def stop_since(self, mark: int) -> None:
        """Stop the processes started after `len(self.procs)` was `mark` (what one test started)."""
        for proc in reversed(self.procs[mark:]):
            proc.stop()
        del self.procs[mark:]

    def start_router(self, config: str | None = None, scheme: str = "tcp", *, host: str = "ops",
                     port: int = ROUTER_PORT, site: str | None = "lab", connect: str | None = None,
                     wait: bool = True) -> Proc:
        """A router on `host`; the first one (on ops, the default port) is the lab's: agents and operator attach to it."""
        if host == "ops" and port == ROUTER_PORT:
            self.scheme, self.router_config = scheme, config
        argv = [PY, "-m", "hil.transport.router", "--listen", f"{scheme}/{self.net.address(host)}:{port}",
                "--lease-ms", "1000"]
        if config:
            argv += ["--zenoh-config", config]
        if site:
            argv += ["--site", site]
        if connect:
            argv += ["--connect", connect]
        router = self.run(host, argv)
        if wait:
            router.wait_line(r"^ready ", 30)
        return router

    def start_agents(self, configs: dict[str, str] | None = None) -> list[Proc]:
        agents = []
        for host in HOSTS:
            argv = [PY, "-m", "hil.cli.main", "agent", "--host", host, "--connect", self.endpoint(),
                    "--log-dir", str(self.tmp / f"agent-{host}")]
            if configs and host in configs:
                argv += ["--zenoh-config", configs[host]]
            # a host of its own: its own real-time lease (one machine's lease would refuse the second host)
            agents.append(self.run(host, argv, {**os.environ, "HIL_RT_LEASE_FILE": str(self.tmp / f"rt-{host}.lock")}))
        for agent in agents:
            agent.wait_line(r"^ready agent ", 30)
        return agents

    def manifest(self, *, time_mode: str = "lockstep", duration_s: float = 2.0, extra: str = "",
                 connect: dict[str, str] | None = None, operator_config: str | None = None,
                 service_configs: dict[str, str] | None = None, placement: dict[str, list[str]] | None = None,
                 name: str = "lab", routers: str | None = None, sets: tuple[str, ...] = ()) -> Path:
        """A manifest for these hosts: recorder on ops, controller and platform on ctl, plant on rig.
        sets: more scenario overrides (KEY=VALUE) after the duration."""
        placement = placement or {"ops": ["recorder"], "ctl": ["controller", "platform"], "rig": ["plant"]}
        connect = connect or {}
        overrides = ", ".join(f'"{o}"' for o in (f"duration_s={duration_s}", *sets))
        text = [f'[session]\nname = "{name}"\nscenario = "paper-c"\ntime_mode = "{time_mode}"\n'
                f'set = [{overrides}]\nlease_ms = 1000\n{extra}',
                f'[operator]\nconnect = ["{self.endpoint()}"]\n'
                + (f'zenoh_config = "{operator_config}"\n' if operator_config else ""),
                routers if routers is not None else f'[routers.lab]\nhost = "ops"\nlisten = ["{self.endpoint()}"]\n']
        for host, services in placement.items():
            text.append(f'[hosts.{host}]\nconnect = ["{connect.get(host, self.endpoint())}"]\n'
                        f'services = [{", ".join(repr(s).replace(chr(39), chr(34)) for s in services)}]\n')
        text.append(f'[services.recorder]\nout = "{self.tmp / f"{name}.mcap"}"\n'
                    + (f'zenoh_config = "{service_configs["recorder"]}"\n' if service_configs else ""))
        for service, config in (service_configs or {}).items():
            if service != "recorder":
                text.append(f'[services.{service}]\nzenoh_config = "{config}"\n')
        path = self.tmp / f"{name}.toml"
        path.write_text("\n".join(text))
        return path

    def hil(self, host: str, *args: str) -> Proc:
        """`hil ARGS` on a host (e.g. `hil up MANIFEST` on ops)."""
        return self.run(host, [PY, "-m", "hil.cli.main", *args])

    def close(self) -> None:
        for proc in reversed(self.procs):
            proc.stop()


def skip_reason() -> str | None:
    return netns.available()


@pytest.fixture(scope="module")
def lab_module(tmp_path_factory):
    """Three namespaced hosts for one test module, removed at its teardown (processes first, then
    namespaces and bridge)."""
    reason = skip_reason()
    if reason:
        pytest.skip(reason)
    net = netns.NamespaceHosts(HOSTS).create()
    lab = Lab(net, tmp_path_factory.mktemp("lab"))
    try:
        yield lab
    finally:
        lab.close()
        net.remove()


def per_test(lab: Lab):
    """Generator body of a per-test fixture over a module's lab: what the test starts is stopped after it,
    and a host whose link it took down is brought back up."""
    mark = len(lab.procs)
    try:
        yield lab
    finally:
        lab.stop_since(mark)
        for host in HOSTS:
            lab.net.link_up(host)


def check_link_cut(lab, manifest: Path, session: str, arm_config: str | None = None, gone_within_s: float = 10) -> None:
    """A real-time session of `manifest` (15 s: room for a slow reconnect and re-arm), rig's link cut at
    t ~ 1 s until the router drops the plant's token (the lease), then back: the adapter SAFE, services
    ready again by themselves, valves neutral until an operator's `hil arm` (arm_config: its Zenoh
    config, secure profile), nothing of the cut lost, and no input refused a message as another stream's."""
    up = lab.hil("ops", "up", str(manifest))
    # Before session time 0 every service's clock is checked against the runner's, across hosts (the
    # namespaces share one kernel, so one clock and one host name: the offsets are ~0, and it runs).
    clocks = {up.wait_line(r"^clock (\w+)@\S+: ([-+][0-9.]+) ms", 90).groups() for _ in range(4)}
    assert {s for s, _ in clocks} == {"recorder", "controller", "platform", "plant"}, clocks
    up.wait_line(r"^armed", 30)
    while float(up.wait_line(r"^progress t=([0-9.]+)", 30).group(1)) < 1.0:
        pass
    lab.net.link_down("rig")
    up.wait_line(r"^plant readiness token gone", gone_within_s)  # the lease (1 s) runs out
    lab.net.link_up("rig")
    up.wait_line(r"^plant ready again", 20)  # reconnected by itself
    t_ready = float(up.wait_line(r"^progress t=([0-9.]+)", 30).group(1))
    for attempt in range(3):  # a query sent while the router still routes to the plant's old link finds no one:
        arm = lab.hil("ops", "arm", "--connect", lab.endpoint(), "--session", session,  # the operator asks again
                      *(["--zenoh-config", arm_config] if arm_config else []))
        code = arm.finish(30)
        if code != 3 or "no plant adapter answered" not in arm.output():
            break
    assert code == 0, arm.output()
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
    rec = open_recording(lab.tmp / f"{session}.mcap")
    states = rec.stream(f"hil/{session}/plant/state")
    # Nothing of the cut is lost: what rig published while cut off reached the file once it healed. Away
    # from the cut a loaded host may drop a real-time sample the recovery cannot ask for any more (seen at
    # t = 13.5 s of 15, with one busy process): such a hole must be stated in the file, never silent.
    loss = json.loads(rec.metadata.get("hil.sync", {}).get("loss", "{}"))
    stated = {(g["topic"], g["first_seq"], g["last_seq"]) for g in loss.get("gaps", [])}
    cut_window = (0.5, t_ready + 2.0)  # the link went down at t >= 1 s; the recovery is done a second after
    for stream in ("plant/state", "plant/measurement"):
        recorded = rec.stream(f"hil/{session}/{stream}")
        order = np.argsort(np.asarray(recorded["header.seq"]))
        seq, t_s = np.asarray(recorded["header.seq"])[order], np.asarray(recorded["header.t"])[order]
        holes = [(int(seq[i]) + 1, int(seq[i + 1]) - 1, float(t_s[i]), float(t_s[i + 1]))
                 for i in np.flatnonzero(np.diff(seq) != 1)]
        in_cut = [h for h in holes if h[3] >= cut_window[0] and h[2] <= cut_window[1]]
        silent = [h for h in holes if (f"hil/{session}/{stream}", h[0], h[1]) not in stated]
        assert len(seq) and not in_cut and not silent, (
            f"{stream}: holes (first, last seq, t before, t after) {holes}, in the cut {in_cut}, not stated "
            f"{silent}; cut at t ~ 1 s, ready again at t = {t_ready}; hil.sync loss: {loss}")
    events = list(rec.stream(f"hil/{session}/events"))
    assert not [e.detail for e in events if e.kind == "recording_loss" and cut_window[0] <= e.header.t <= cut_window[1]]
    # Nothing reached an input as another stream's (after a TLS reconnect into a stale session it did).
    assert not [e.detail for e in events if e.kind == "invalid_input"]
    # Scheduled as hil run schedules a real-time session (the manifest's default), each on its own host.
    scheduling = {e.source: e.detail for e in events if "real-time scheduling:" in e.detail}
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
    armed_events = [e for e in events if e.source == "plant" and e.kind == "armed"]
    assert len(armed_events) >= 2, [e.detail for e in armed_events]  # hil up's arm, then the operator's
    if not np.any(u[rearmed] > 0.0):
        stale = [e.detail for e in events
                 if e.source == "plant" and e.kind == "safe_entered" and e.header.t > t_rearm]
        if stale and all(d.startswith("stale_command") for d in stale):
            pytest.skip(f"the loaded host stalled the loop right after the re-arm (deadman): {stale[0]}")
        raise AssertionError("ARMED again but no valve command applied")
