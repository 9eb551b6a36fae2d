"""The session manifest: which service runs on which host, and how every host reaches Zenoh (pure).

A manifest is one TOML file, read strictly (an unknown key, a wrong type, an unknown host, a
service missing or placed twice: a `ConfigError` naming the file and the key)::

    [session]
    name = "lab"                  # keys hil/<name>/...
    scenario = "paper-c"          # shipped name or a TOML path (on every host)
    time_mode = "real-time"       # or "lockstep"
    set = ["duration_s=30"]       # scenario overrides
    max_clock_offset_ms = 1.0     # real-time: refuse hosts whose clocks disagree more (default: period/4)

    [operator]                    # where hil up / down / status attach
    connect = ["tcp/10.0.0.1:7447"]

    [routers.lab]                 # one per site (`hil router --site lab`); `connect` chains sites
    host = "ops"
    listen = ["tcp/10.0.0.1:7447"]

    [hosts.ops]                   # every host runs `hil agent --host ops`
    connect = ["tcp/10.0.0.1:7447"]
    services = ["recorder"]       # and "target" somewhere when the scenario is ship to ship ([target])

    [services.recorder]           # optional per-service options
    out = "out/lab.mcap"

    [services.plant]              # real-time scheduling (default: as hil run --mode real-time gives it)
    rt_priority = true            # also per host ([hosts.NAME] rt_priority) and per session
    priority = 50                 # SCHED_FIFO 1-99
    cpus = [1]                    # default: chosen on the host (hil.session.scheduling)

`deploy/manifests/lab-3hosts.toml` is a complete example.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Literal

from hil.config import ConfigError
from hil.config.typed import load_toml_file, load_typed
from hil.launch.policy import ACTUATOR_SERVICES, SERVICE_NAMES, SESSION_SERVICES, TARGET, RestartPolicy
from hil.session.scheduling import rt_flags
from hil.transport.config import ZenohConfigError, ZenohEndpoints
from hil.transport.keys import KeyExprError, check_chunk


@dataclass(frozen=True)
class SessionSpec:
    name: str
    scenario: str = "paper-c"
    time_mode: Literal["lockstep", "real-time"] = "real-time"
    set: tuple[str, ...] = ()  # scenario overrides, KEY=VALUE as for --set
    tick_timeout_s: float = field(default=2.0, metadata={"min": 0.05, "unit": "s"})
    # Zenoh link lease of every service: a cut link is noticed within it (Zenoh's default is 10 s).
    lease_ms: int = field(default=1000, metadata={"min": 100, "max": 60000, "unit": "ms"})
    arm: bool = True  # arm the adapter once everything is ready (false: only `hil arm` does)
    ready_timeout_s: float = field(default=60.0, metadata={"min": 1.0, "unit": "s"})
    # real-time: refuse to start when a service's clock is proven further than this from the runner's
    # (None: a quarter of the control period; hil.transport.clock_sync.default_max_offset_ns)
    max_clock_offset_ms: float | None = field(default=None, metadata={"min": 0.001, "unit": "ms"})
    # real-time: SCHED_FIFO and CPU pinning for every service, as `hil run --mode real-time` gives them
    # (hil.session.scheduling); a host or a service may opt out, a host that refuses it is said so
    rt_priority: bool = True


@dataclass(frozen=True)
class OperatorSpec:
    connect: tuple[str, ...]
    zenoh_config: str | None = None  # JSON5 file on the operator's machine (secure profile: operator role)


@dataclass(frozen=True)
class RouterSpec:
    host: str
    listen: tuple[str, ...]
    connect: tuple[str, ...] = ()  # other routers: chains sites
    zenoh_config: str | None = None


@dataclass(frozen=True)
class HostSpec:
    connect: tuple[str, ...]  # where this host's services (and its agent) attach
    services: tuple[str, ...] = ()
    zenoh_config: str | None = None  # default JSON5 file (on that host) for its services
    rt_priority: bool | None = None  # real-time scheduling of this host's services (None: the session's)


@dataclass(frozen=True)
class ServiceOptions:
    restart: Literal["never", "on-failure"] = "never"
    max_restarts: int = field(default=3, metadata={"min": 0, "max": 100})
    zenoh_config: str | None = None  # overrides the host's
    out: str | None = None  # recorder only: the MCAP file, on the recorder's host
    rt_priority: bool | None = None  # real-time scheduling of this service (None: its host's, else the session's)
    priority: int | None = field(default=None, metadata={"min": 1, "max": 99})  # SCHED_FIFO (None: the rule's)
    cpus: tuple[int, ...] = ()  # pin to these CPUs of its host (empty: the rule picks from the host's own)


@dataclass(frozen=True)
class Placement:
    """One service as it will be started: where, and with what options."""

    service: str
    host: str
    connect: tuple[str, ...]
    zenoh_config: str | None
    restart: RestartPolicy
    out: str | None
    rt_flags: tuple[str, ...] = ()  # real-time: --rt-priority / --cpu for the service (empty: normal scheduling)


@dataclass(frozen=True)
class Manifest:
    source: str
    session: SessionSpec
    operator: OperatorSpec
    routers: dict[str, RouterSpec]
    hosts: dict[str, HostSpec]
    placements: dict[str, Placement]  # service -> placement

    def operator_endpoints(self) -> ZenohEndpoints:
        return ZenohEndpoints(mode="client", connect=self.operator.connect, config_file=self.operator.zenoh_config)

    def hosts_in_use(self) -> list[str]:
        return sorted({p.host for p in self.placements.values()})


TOP_LEVEL = ("session", "operator", "routers", "hosts", "services")


def load_manifest(path: str | os.PathLike[str]) -> Manifest:
    """Read and validate a manifest file; every problem is a `ConfigError` naming file and key."""
    source = os.fspath(path)
    return parse_manifest(load_toml_file(path), source)


def parse_manifest(data: dict, source: str) -> Manifest:
    for key in data:
        if key not in TOP_LEVEL:
            raise ConfigError(source, key, f"unknown table; expected one of: {', '.join(TOP_LEVEL)}")
    for key in ("session", "operator", "hosts"):
        if key not in data:
            raise ConfigError(source, key, "missing required table")
    session = load_typed(SessionSpec, _table(data, "session", source), source, prefix="session")
    operator = load_typed(OperatorSpec, _table(data, "operator", source), source, prefix="operator")
    _check_endpoints(operator.connect, source, "operator.connect", required=True)
    routers = {name: load_typed(RouterSpec, spec, source, prefix=f"routers.{name}")
               for name, spec in _named_tables(data, "routers", source).items()}
    hosts = {name: load_typed(HostSpec, spec, source, prefix=f"hosts.{name}")
             for name, spec in _named_tables(data, "hosts", source).items()}
    options = {name: load_typed(ServiceOptions, spec, source, prefix=f"services.{name}")
               for name, spec in _named_tables(data, "services", source).items()}
    if not hosts:
        raise ConfigError(source, "hosts", "no hosts: expected at least one [hosts.NAME] table")

    for name, router in routers.items():
        try:
            check_chunk("router", name)
        except KeyExprError as exc:
            raise ConfigError(source, f"routers.{name}", str(exc)) from None
        if router.host not in hosts:
            raise ConfigError(source, f"routers.{name}.host", f"unknown host {router.host!r}; hosts: {', '.join(hosts)}")
        _check_endpoints(router.listen, source, f"routers.{name}.listen", required=True)
        _check_endpoints(router.connect, source, f"routers.{name}.connect")
    where: dict[str, str] = {}
    for host_name, host in hosts.items():
        _check_endpoints(host.connect, source, f"hosts.{host_name}.connect", required=True)
        for service in host.services:
            if service not in SERVICE_NAMES:
                raise ConfigError(source, f"hosts.{host_name}.services",
                                  f"unknown service {service!r}; expected some of: {', '.join(SERVICE_NAMES)}")
            if service in where:
                raise ConfigError(source, f"hosts.{host_name}.services",
                                  f"service {service!r} is placed twice: on {where[service]!r} and on {host_name!r}")
            where[service] = host_name
    missing = [s for s in SESSION_SERVICES if s not in where]
    if missing:
        raise ConfigError(source, "hosts", f"no host runs {', '.join(missing)}: every session needs "
                                           f"{', '.join(SESSION_SERVICES)} (list them in some hosts.NAME.services)")
    for service, opts in options.items():
        if service not in SERVICE_NAMES:
            raise ConfigError(source, f"services.{service}",
                              f"unknown service; expected one of: {', '.join(SERVICE_NAMES)}")
        if opts.restart != "never" and service in ACTUATOR_SERVICES:
            raise ConfigError(source, f"services.{service}.restart",
                              f"{service} drives actuators and is never restarted automatically; expected \"never\"")
        if opts.out is not None and service != "recorder":
            raise ConfigError(source, f"services.{service}.out", "only the recorder writes a file")
        if any(cpu < 0 for cpu in opts.cpus):
            raise ConfigError(source, f"services.{service}.cpus", f"{list(opts.cpus)}: expected CPU numbers >= 0")
    placements = {}
    for service, host_name in where.items():
        opts = options.get(service, ServiceOptions())
        host = hosts[host_name]
        placements[service] = Placement(
            service, host_name, host.connect, opts.zenoh_config or host.zenoh_config,
            RestartPolicy(opts.restart, opts.max_restarts if opts.restart != "never" else 0),
            (opts.out or f"out/{session.name}.mcap") if service == "recorder" else None,
            _rt_flags(service, session, host, opts))
    return Manifest(source, session, operator, routers, hosts, placements)


def check_target_placement(m: Manifest, scenario: str, has_target: bool) -> None:
    """Ship to ship needs the target's generator placed, any other scenario refuses it (the manifest alone
    cannot tell: whether the scenario has a [target] is the scenario's, after its overrides)."""
    if has_target and TARGET not in m.placements:
        raise ConfigError(m.source, "hosts", f"no host runs {TARGET}: scenario {scenario!r} is ship to ship ([target]) "
                                             f"and needs the target's generator (list \"{TARGET}\" in some "
                                             "hosts.NAME.services)")
    if not has_target and TARGET in m.placements:
        raise ConfigError(m.source, f"hosts.{m.placements[TARGET].host}.services",
                          f"service {TARGET!r} placed, but scenario {scenario!r} has no [target]: there is no second "
                          f"platform to move (remove \"{TARGET}\", or run a ship-to-ship scenario)")


def _rt_flags(service: str, session: SessionSpec, host: HostSpec, opts: ServiceOptions) -> tuple[str, ...]:
    """The most specific of service, host and session decides whether a real-time service is scheduled so."""
    wanted = next(v for v in (opts.rt_priority, host.rt_priority, session.rt_priority) if v is not None)
    if session.time_mode != "real-time" or not wanted:
        return ()
    return tuple(rt_flags(service, opts.priority, opts.cpus))


def _table(data: dict, key: str, source: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ConfigError(source, key, f"expected a table, got {type(value).__name__}")
    return value


def _named_tables(data: dict, key: str, source: str) -> dict[str, dict]:
    tables = _table(data, key, source)
    for name, value in tables.items():
        if not isinstance(value, dict):
            raise ConfigError(source, f"{key}.{name}", f"expected a table [{key}.{name}], got {type(value).__name__}")
    return tables


def _check_endpoints(endpoints: tuple[str, ...], source: str, key: str, required: bool = False) -> None:
    if required and not endpoints:
        raise ConfigError(source, key, "expected at least one endpoint, e.g. \"tcp/10.0.0.1:7447\"")
    try:
        ZenohEndpoints(mode="client", connect=endpoints)
    except ZenohConfigError as exc:
        raise ConfigError(source, key, str(exc)) from None

