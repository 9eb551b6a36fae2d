"""Zenoh configuration for every heave-hil process, built in one place.

Policy (the same for every service, the router and the benchmarks):

* multicast scouting is always off: a process talks only to the endpoints it is given;
* timestamping is on in every mode, so peer-to-peer samples carry a Zenoh HLC timestamp
  too (Zenoh enables it only in routers by default);
* endpoints are explicit; with no config file and no endpoints, the lists are set empty
  rather than left to Zenoh's defaults (which listen on every interface);
* TLS links get a fixed send buffer (`TLS_SEND_BUFFER_BYTES`) unless the file sets one, so that a
  cut peer is dropped within its lease (why: docs/secure-profile.md);
* a user JSON5 file (``--zenoh-config``) is loaded first and the explicit values above and
  below override it, so TLS, ACL or tuning sections of the file survive.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from typing import Literal

import zenoh

Mode = Literal["client", "peer", "router"]
MODES: tuple[str, ...] = ("client", "peer", "router")

# Where `hil router` listens unless told otherwise, and where clients look for it.
DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_SESSION = "default"
CLIENT_CONNECT_TIMEOUT_MS = 6000  # how long a client keeps trying its router at start (a loaded host can take seconds)
# Zenoh closes a TLS link under its write lock, which a writer blocked on a full socket holds while
# the peer is cut off: the lease then cannot end the session. A buffer that holds a lease of traffic
# (~0.3 MB/s at 200 Hz; Linux doubles it, capped by net.core.wmem_max) keeps the writer from blocking.
TLS_SEND_BUFFER_BYTES = 4 * 1024 * 1024
TLS_SEND_BUFFER_KEY = "transport/link/tls/so_sndbuf"
SESSION_TRAFFIC_BYTES_PER_S = 300_000  # every stream of a 200 Hz session, as the recorder's link carries it


def tls_send_buffer_warning(wmem_max_bytes: int, lease_ms: int) -> str | None:
    """One line when the kernel caps a TLS link's send buffer below a lease of session traffic."""
    effective = 2 * min(TLS_SEND_BUFFER_BYTES, wmem_max_bytes)  # Linux doubles what a socket asks for
    if effective >= SESSION_TRAFFIC_BYTES_PER_S * lease_ms / 1000 * 1.5:  # the lease, its keep-alive period, a margin
        return None
    return (f"warning: net.core.wmem_max = {wmem_max_bytes} B caps a TLS link's send buffer at {effective} B, "
            f"{effective / SESSION_TRAFFIC_BYTES_PER_S:.1f} s of a session's traffic: a client cut off for longer than "
            f"that is not dropped after its {lease_ms} ms lease; raise it (sysctl -w net.core.wmem_max={TLS_SEND_BUFFER_BYTES})")


class ZenohConfigError(ValueError):
    """An endpoint list, mode or option that Zenoh would reject or misread."""


@dataclass(frozen=True)
class ZenohEndpoints:
    """How one process attaches to the Zenoh network."""

    mode: Mode = "client"
    # Locators such as "tcp/127.0.0.1:7447"; a client needs at least one (or a config file).
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    # A Zenoh JSON5 config file loaded before our own settings (TLS, ACL, tuning).
    config_file: str | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ZenohConfigError(f"mode {self.mode!r}: expected one of {', '.join(MODES)}")
        # Accept lists from callers, store tuples so the value stays hashable and frozen.
        object.__setattr__(self, "connect", tuple(self.connect))
        object.__setattr__(self, "listen", tuple(self.listen))
        for role, locators in (("connect", self.connect), ("listen", self.listen)):
            for locator in locators:
                _check_locator(role, locator)


def _check_locator(role: str, locator: str) -> None:
    if not isinstance(locator, str) or "/" not in locator or locator.startswith("/"):
        raise ZenohConfigError(
            f"{role} endpoint {locator!r}: expected '<protocol>/<address>', e.g. 'tcp/127.0.0.1:7447'"
        )


def make_zenoh_config(
    endpoints: ZenohEndpoints,
    *,
    low_latency: bool = False,
    lease_ms: int | None = None,
    admin_space: bool = False,
) -> zenoh.Config:
    """The `zenoh.Config` for `endpoints` under the project's policy (see the module doc).

    low_latency: `transport/unicast/lowlatency` (no batching, ~15 % lower latency here).
        Zenoh refuses it together with QoS, so QoS is switched off as well: priorities are
        then ignored on the wire; congestion control and express still apply. Every node of
        one network must agree on this setting, or their links will not open.
    lease_ms: `transport/link/tx/lease`; a hung peer is declared gone after this (default
        10 s). kill -9 is seen at once regardless, because TCP closes.
    admin_space: read-only Zenoh admin space (a router uses it to report its listening
        locators when asked to listen on port 0).
    """
    if endpoints.config_file is not None:
        try:
            config = zenoh.Config.from_file(endpoints.config_file)
        except Exception as error:  # zenoh raises ZError with the parser's message
            raise ZenohConfigError(f"zenoh config file {endpoints.config_file}: {error}") from error
    else:
        config = zenoh.Config()

    def put(key: str, value: object) -> None:
        config.insert_json5(key, json.dumps(value))

    put("mode", endpoints.mode)
    put("scouting/multicast/enabled", False)
    if endpoints.mode == "client":
        # Zenoh's client default is one connect attempt: a router busy for a moment (a loaded host)
        # would fail an operator command outright. Retry quickly for up to CLIENT_CONNECT_TIMEOUT_MS.
        put("connect/timeout_ms", CLIENT_CONNECT_TIMEOUT_MS)
        put("connect/retry", {"period_init_ms": 50, "period_max_ms": 500, "period_increase_factor": 2.0})
    put("timestamping/enabled", True)
    if config.get_json(TLS_SEND_BUFFER_KEY) == "null":  # a value of the file's own is kept
        put(TLS_SEND_BUFFER_KEY, TLS_SEND_BUFFER_BYTES)
    # No shared-memory transport: our payloads are < 1 kB, and a process that ends by os._exit (the
    # services, to skip a slow interpreter teardown) or a SIGKILL would leave its /dev/shm segment behind.
    put("transport/shared_memory/enabled", False)
    # Without a file nothing implicit may remain; with a file, empty flags keep its lists.
    if endpoints.connect or endpoints.config_file is None:
        put("connect/endpoints", list(endpoints.connect))
    if endpoints.listen or endpoints.config_file is None:
        put("listen/endpoints", list(endpoints.listen))
    if low_latency:
        put("transport/unicast/lowlatency", True)
        put("transport/unicast/qos/enabled", False)
    if lease_ms is not None:
        if isinstance(lease_ms, bool) or not isinstance(lease_ms, int) or lease_ms <= 0:
            raise ZenohConfigError(f"lease_ms {lease_ms!r}: expected a positive integer (milliseconds)")
        put("transport/link/tx/lease", lease_ms)
    if admin_space:
        put("adminspace/enabled", True)
        put("adminspace/permissions", {"read": True, "write": False})
    return config


def add_common_flags(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the Zenoh flags every `hil` service shares; read them back with `endpoints_from_args`."""
    group = parser.add_argument_group("zenoh")
    group.add_argument(
        "--connect", action="append", default=[], metavar="ENDPOINT",
        help=f"endpoint to connect to, e.g. {DEFAULT_ROUTER_ENDPOINT} (repeatable or comma-separated; "
        f"a client with neither this nor --zenoh-config connects to {DEFAULT_ROUTER_ENDPOINT})",
    )
    group.add_argument(
        "--listen", action="append", default=[], metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/127.0.0.1:7450 (repeatable or comma-separated)",
    )
    group.add_argument(
        "--zenoh-config", metavar="FILE", default=None,
        help="Zenoh JSON5 config loaded first (TLS, ACL, tuning); the flags here override it",
    )
    group.add_argument(
        "--session", metavar="NAME", default=DEFAULT_SESSION,
        help=f"session name: keys are hil/<session>/<service>/<stream> (default {DEFAULT_SESSION})",
    )
    group.add_argument(
        "--mode", choices=("client", "peer"), default="client",
        help="attach as a client of a router (default; the usual deployment) or as a peer",
    )
    return parser


def _split(values: list[str]) -> tuple[str, ...]:
    return tuple(part.strip() for value in values for part in value.split(",") if part.strip())


def endpoints_from_args(args: argparse.Namespace) -> ZenohEndpoints:
    """The `ZenohEndpoints` described by flags added with `add_common_flags`."""
    connect = _split(args.connect)
    if args.mode == "client" and not connect and args.zenoh_config is None:
        connect = (DEFAULT_ROUTER_ENDPOINT,)
    return ZenohEndpoints(
        mode=args.mode, connect=connect, listen=_split(args.listen), config_file=args.zenoh_config
    )
