"""Test hosts on one machine: network namespaces joined by veth links to one bridge.

``with NamespaceHosts(["ops", "ctl", "rig"]) as net:`` makes one namespace per host, each with
its own address on a private /24 and a veth link to a bridge in the root namespace; leaving
removes all of it (and kills what still runs inside). Names carry a random tag so parallel
tests never collide; the bridge has no address, so nothing outside the hosts is reachable.

    net.address("ctl")            -> "10.77.13.2"
    net.argv("ctl", [python, ...]) -> ["ip", "netns", "exec", "<ns>", python, ...]
    net.link_down("rig") / net.link_up("rig")   (a partition: the host's veth in the root namespace)

Needs root and iproute2 (`available()` says why not).
"""
from __future__ import annotations

import os
import secrets
import shutil
import signal
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass

PREFIX = "hh"


class NamespaceError(RuntimeError):
    """An `ip` command failed (its stderr is in the message)."""


def available() -> str | None:
    """None if namespaces can be made here, else the reason why not."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    if shutil.which("ip") is None:
        return "iproute2 (`ip`) is not installed"
    probe = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    if probe.returncode != 0:
        return f"`ip netns` does not work here: {probe.stderr.strip()}"
    return None


def _ip(*args: str, netns: str | None = None) -> str:
    argv = ["ip", "netns", "exec", netns, "ip", *args] if netns else ["ip", *args]
    done = subprocess.run(argv, capture_output=True, text=True)
    if done.returncode != 0:
        raise NamespaceError(f"{' '.join(argv)}: {done.stderr.strip()}")
    return done.stdout


@dataclass(frozen=True)
class Host:
    name: str
    netns: str
    address: str
    veth_root: str  # the link's end in the root namespace (down = the host is cut off)


class NamespaceHosts:
    def __init__(self, names: Sequence[str], *, subnet_octet: int | None = None):
        if len(set(names)) != len(names) or not names:
            raise ValueError(f"host names {list(names)!r}: expected distinct names")
        self.tag = secrets.token_hex(3)  # 6 hex digits: interface names stay within 15 characters
        octet = subnet_octet if subnet_octet is not None else int(self.tag[:2], 16)
        self.bridge = f"{PREFIX}br{self.tag}"
        self.hosts = {name: Host(name, f"{PREFIX}-{self.tag}-{name}", f"10.77.{octet}.{i + 1}",
                                 f"{PREFIX}v{self.tag}{i}") for i, name in enumerate(names)}
        self._made: list[str] = []

    def create(self) -> NamespaceHosts:
        try:
            _ip("link", "add", self.bridge, "type", "bridge")
            self._made.append("bridge")
            _ip("link", "set", self.bridge, "up")
            for h in self.hosts.values():
                _ip("netns", "add", h.netns)
                self._made.append(h.netns)
                inner = f"{PREFIX}i{self.tag}"
                _ip("link", "add", h.veth_root, "type", "veth", "peer", "name", inner)
                _ip("link", "set", inner, "netns", h.netns)
                _ip("link", "set", inner, "name", "eth0", netns=h.netns)
                _ip("addr", "add", f"{h.address}/24", "dev", "eth0", netns=h.netns)
                _ip("link", "set", "eth0", "up", netns=h.netns)
                _ip("link", "set", "lo", "up", netns=h.netns)
                _ip("link", "set", h.veth_root, "master", self.bridge)
                _ip("link", "set", h.veth_root, "up")
        except BaseException:
            self.remove()
            raise
        return self

    def remove(self) -> None:
        """Kill what runs in the namespaces, delete them (their veths go too) and the bridge."""
        for h in self.hosts.values():
            if h.netns not in self._made:
                continue
            pids = subprocess.run(["ip", "netns", "pids", h.netns], capture_output=True, text=True).stdout.split()
            for pid in pids:
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except (ProcessLookupError, ValueError):
                    pass
            subprocess.run(["ip", "netns", "del", h.netns], capture_output=True)
        if "bridge" in self._made:
            subprocess.run(["ip", "link", "del", self.bridge], capture_output=True)
        self._made.clear()

    def __enter__(self) -> NamespaceHosts:
        return self.create()

    def __exit__(self, *_exc: object) -> None:
        self.remove()

    def address(self, name: str) -> str:
        return self.hosts[name].address

    def argv(self, name: str, argv: Sequence[str]) -> list[str]:
        return ["ip", "netns", "exec", self.hosts[name].netns, *argv]

    def link_down(self, name: str) -> None:
        _ip("link", "set", self.hosts[name].veth_root, "down")

    def link_up(self, name: str) -> None:
        _ip("link", "set", self.hosts[name].veth_root, "up")
