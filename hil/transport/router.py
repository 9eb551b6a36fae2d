"""A Zenoh router inside a Python process: `hil router --listen tcp/127.0.0.1:7447`.

Services attach to it as clients (peers attached to one router do not relay through it).
Once listening it prints one line to stdout, which a parent process waits for::

    ready zid=<router zid> endpoints=tcp/127.0.0.1:7447[,<more>]

The endpoints are the ones actually bound (so ``tcp/127.0.0.1:0`` reports the chosen port),
read from the router's admin space. Without a config file the admin space is enabled
read-only (as zenohd does); with one, the file decides, and if it leaves the admin space off
the ready line repeats the requested endpoints.

With ``--site NAME`` (the manifest's ``[routers.NAME]``) the router also declares the liveliness
token ``hil/@router/NAME``: `hil up` checks that every router of its manifest is seen that way
from the operator's endpoints, which for a router of another site means the chain links them
(liveliness travels over router links only).
"""
from __future__ import annotations

import argparse
import json
import queue
import signal
import subprocess
import sys
import threading
from collections.abc import Sequence
from typing import TextIO

import zenoh

from hil.transport.config import DEFAULT_ROUTER_ENDPOINT, ZenohEndpoints, make_zenoh_config, tls_send_buffer_warning

READY_PREFIX = "ready "
ROUTER_PREFIX = "hil/@router"
ZENOH_DEFAULT_LEASE_MS = 10_000  # what a router without --lease-ms gives its clients


def router_key(site: str) -> str:
    """The liveliness token of the router of `site` (one key chunk)."""
    from hil.transport.keys import check_chunk

    return f"{ROUTER_PREFIX}/{check_chunk('site', site)}"


def site_of_router_key(key: str) -> str:
    return key[len(ROUTER_PREFIX) + 1:].split("/", 1)[0]


class RouterStartError(RuntimeError):
    """The router process exited, or did not report ready in time."""


def _bound_locators(session: zenoh.Session, fallback: Sequence[str]) -> list[str]:
    try:
        for reply in session.get(f"@/{session.zid()}/router", timeout=2.0):
            if reply.ok is not None:
                return list(json.loads(reply.ok.payload.to_string())["locators"])
    except (zenoh.ZError, KeyError, ValueError):
        pass  # admin space off or unreadable: report what we were asked to listen on
    return list(fallback)


def _wmem_max_bytes() -> int:
    try:
        with open("/proc/sys/net/core/wmem_max") as f:
            return int(f.read())
    except (OSError, ValueError):
        return 1 << 30  # not Linux, or unreadable: nothing to warn about that we could know


def format_ready_line(zid: str, endpoints: Sequence[str]) -> str:
    return f"{READY_PREFIX}zid={zid} endpoints={','.join(endpoints)}"


def parse_ready_line(line: str) -> list[str] | None:
    """The endpoints of a ready line, or None if `line` is not one."""
    if not line.startswith(READY_PREFIX):
        return None
    fields = dict(part.split("=", 1) for part in line[len(READY_PREFIX):].split() if "=" in part)
    return [e for e in fields.get("endpoints", "").split(",") if e]


def run_router(
    listen: Sequence[str],
    config_file: str | None = None,
    stop_event: threading.Event | None = None,
    *,
    lease_ms: int | None = None,
    out: TextIO | None = None,
    site: str | None = None,
    connect: Sequence[str] = (),
) -> None:
    """Run a router until `stop_event` is set or, in the main thread, SIGTERM/SIGINT arrives.

    site: declare ``hil/@router/<site>`` (see the module's docstring).
    """
    token_key = router_key(site) if site is not None else None  # a bad name fails before Zenoh starts
    stop = stop_event if stop_event is not None else threading.Event()
    out = out if out is not None else sys.stdout
    config = make_zenoh_config(
        ZenohEndpoints(mode="router", listen=tuple(listen), connect=tuple(connect), config_file=config_file),
        lease_ms=lease_ms,
        admin_space=config_file is None,  # with a file, the file decides
    )
    if config_file is None:
        # With multicast off there is nothing to scout for: skip Zenoh's 500 ms wait in open.
        config.insert_json5("scouting/delay", "0")
    if any(endpoint.startswith("tls/") for endpoint in listen):
        warning = tls_send_buffer_warning(_wmem_max_bytes(), lease_ms or ZENOH_DEFAULT_LEASE_MS)
        if warning:
            print(warning, file=sys.stderr, flush=True)

    previous: dict[int, object] = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGTERM, signal.SIGINT):
            previous[signum] = signal.signal(signum, lambda *_: stop.set())
    try:
        with zenoh.open(config) as session:  # returns once every listener is bound
            endpoints = _bound_locators(session, listen)
            token = session.liveliness().declare_token(token_key) if token_key else None
            line = format_ready_line(str(session.zid()), endpoints)
            print(line + (f" site={site}" if site else ""), file=out, flush=True)
            while not stop.wait(1.0):  # the timeout only lets signal handlers run promptly
                pass
            if token is not None:
                token.undeclare()
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


class RouterProcess:
    """A router in a child process (``python -m hil.transport.router``), for tests and `hil run`.

    ``with RouterProcess(["tcp/127.0.0.1:0"]) as router: router.endpoints`` — entering waits
    for the ready line; leaving sends SIGTERM, then kills after `stop_timeout_s`.
    """

    def __init__(
        self,
        listen: Sequence[str] = (DEFAULT_ROUTER_ENDPOINT,),
        *,
        config_file: str | None = None,
        lease_ms: int | None = None,
        ready_timeout_s: float = 15.0,
        stop_timeout_s: float = 5.0,
    ) -> None:
        self.argv = [sys.executable, "-m", "hil.transport.router"]
        for endpoint in listen:
            self.argv += ["--listen", endpoint]
        if config_file is not None:
            self.argv += ["--zenoh-config", config_file]
        if lease_ms is not None:
            self.argv += ["--lease-ms", str(lease_ms)]
        self.ready_timeout_s = ready_timeout_s
        self.stop_timeout_s = stop_timeout_s
        self.process: subprocess.Popen[str] | None = None
        self.endpoints: list[str] = []

    def start(self) -> list[str]:
        self.process = subprocess.Popen(self.argv, stdout=subprocess.PIPE, text=True)
        lines: queue.Queue[str | None] = queue.Queue()

        def pump(stream: TextIO) -> None:
            for line in stream:
                lines.put(line.rstrip("\n"))
            lines.put(None)

        threading.Thread(target=pump, args=(self.process.stdout,), daemon=True).start()
        while True:
            try:
                line = lines.get(timeout=self.ready_timeout_s)
            except queue.Empty:
                self.stop()
                raise RouterStartError(f"router not ready within {self.ready_timeout_s} s: {self.argv}")
            if line is None:
                code = self.process.wait()
                raise RouterStartError(f"router exited with {code} before ready: {self.argv}")
            endpoints = parse_ready_line(line)
            if endpoints is not None:
                self.endpoints = endpoints
                return endpoints

    def stop(self) -> int | None:
        if self.process is None or self.process.poll() is not None:
            return None if self.process is None else self.process.returncode
        self.process.terminate()
        try:
            return self.process.wait(self.stop_timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()

    def __enter__(self) -> RouterProcess:
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hil router", description="Run a Zenoh router for heave-hil.")
    parser.add_argument(
        "--listen", action="append", default=[], metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable or comma-separated; default {DEFAULT_ROUTER_ENDPOINT})",
    )
    parser.add_argument("--zenoh-config", metavar="FILE", default=None,
                        help="Zenoh JSON5 config loaded first (TLS, ACL); --listen overrides its endpoints")
    parser.add_argument("--lease-ms", type=int, default=None,
                        help="link lease: a hung client is declared gone after this (Zenoh default 10000)")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="another site's router to link to (repeatable or comma-separated): chains sites")
    parser.add_argument("--site", default=None, metavar="NAME",
                        help="the manifest's router name ([routers.NAME]): declares hil/@router/NAME, "
                             "which `hil up` checks for")
    args = parser.parse_args(argv)
    listen = [part.strip() for value in args.listen for part in value.split(",") if part.strip()]
    if not listen and args.zenoh_config is None:
        listen = [DEFAULT_ROUTER_ENDPOINT]
    try:
        connect = [part.strip() for value in args.connect for part in value.split(",") if part.strip()]
        run_router(listen, args.zenoh_config, lease_ms=args.lease_ms, site=args.site, connect=connect)
    except zenoh.ZError as error:
        print(f"hil router: {error}", file=sys.stderr)
        return 1
    except ValueError as error:  # KeyExprError (--site), ZenohConfigError (an endpoint, the file)
        print(f"hil router: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
