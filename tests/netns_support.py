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

import subprocess
import sys
from pathlib import Path

import pytest
from hil_process import ROOT, LineProcess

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
            agents.append(self.run(host, argv))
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
