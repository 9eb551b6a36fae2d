"""Operator commands for a running session: `hil arm | disarm | estop | setpoint | status`.

Each attaches to the session like a service (`--connect`, `--session`, `--mode`, `--zenoh-config`)
but declares no liveliness token. Exit codes: 0 done; 1 refused by the session (the reason on one
line); 3 no answer (no such session reachable at the endpoints given). Never a traceback. A request that
finds no route yet (a service just reconnected) is asked again until `--timeout-s`.

    hil arm --connect tcp/127.0.0.1:7447 --session local
    hil setpoint 1.3 0.8 --duration-s 4
    hil status
"""
from __future__ import annotations

import argparse
import queue
import sys
import time

from hil.cli.status import StatusCollector, format_rows
from hil.config import ConfigError
from hil.messages.heave_hil_pb2 import (
    ArmReply,
    ArmRequest,
    Event,
    Setpoint,
    SetpointReply,
)
from hil.transport import keys
from hil.transport.client import OperatorClient
from hil.transport.config import ZenohConfigError, add_common_flags, endpoints_from_args

DEFAULT_SESSION = "local"  # the shipped scenarios' recording.session, i.e. what `hil run` starts
REPLY_TIMEOUT_S = 2.0
EXIT_REFUSED, EXIT_NO_ANSWER = 1, 3
ARM_OUTCOMES = {"armed", "disarmed", "estop", "safe_entered"}


class OperatorFailed(Exception):
    def __init__(self, message: str, code: int):
        super().__init__(message)
        self.code = code


def add_flags(p: argparse.ArgumentParser) -> None:
    add_common_flags(p)
    p.set_defaults(session=DEFAULT_SESSION)
    p.add_argument("--timeout-s", type=float, default=REPLY_TIMEOUT_S, help="how long to wait for an answer")


def _client(args) -> OperatorClient:
    return OperatorClient(endpoints_from_args(args))


ASK_AGAIN_S = 0.1  # an empty answer well before the timeout: no route yet (a service reconnecting), ask again


def ask_until_answered(query, timeout_s: float, clock=time.monotonic, nap=time.sleep) -> list[bytes]:
    """`query(timeout_s)`'s replies; while it comes back empty well before its timeout (the router knew no
    queryable yet: just after a reconnect, it learns the service's again within a lease), asked again until
    `timeout_s` has passed. An empty answer that took the whole timeout is final: nobody answered."""
    deadline = clock() + timeout_s
    while True:
        remaining = deadline - clock()
        replies = query(max(remaining, 0.0))
        left = deadline - clock()
        if replies or left <= ASK_AGAIN_S:
            return replies
        nap(ASK_AGAIN_S)


def first_reply(client: OperatorClient, args, key: str, request: bytes, who: str) -> bytes:
    """The first answer of the queryable `key` (served by `who`), or OperatorFailed with what to check."""
    replies = ask_until_answered(lambda timeout_s: client.query(key, request, timeout_s), args.timeout_s)
    if not replies:
        raise OperatorFailed(f"no {who} answered on {key} within {args.timeout_s:g} s "
                             f"(is session {args.session!r} running at {', '.join(client.endpoints.connect)}?)",
                             EXIT_NO_ANSWER)
    return replies[0]


def arm_action(args, action: str) -> str:
    """arm / disarm / estop through the adapter's queryable; waits for the adapter's event."""
    key = keys.key(args.session, "plant", "arm")
    events: queue.SimpleQueue = queue.SimpleQueue()
    with _client(args) as client:
        client.subscribe(keys.events_key(args.session), lambda _k, payload, _t: events.put(Event.FromString(payload)))
        request = ArmRequest(action=action, note=f"hil {action}").SerializeToString()
        reply = ArmReply.FromString(first_reply(client, args, key, request, "plant adapter"))
        if not reply.accepted:
            raise OperatorFailed(f"{action} refused (adapter {reply.arm_state}): {reply.detail}", EXIT_REFUSED)
        deadline = time.monotonic() + args.timeout_s
        while time.monotonic() < deadline:
            try:
                ev = events.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                break
            if ev.source == "plant" and (ev.kind in ARM_OUTCOMES or "arm refused" in ev.detail):
                if "arm refused" in ev.detail:
                    raise OperatorFailed(f"{action} refused: {ev.detail}", EXIT_REFUSED)
                return f"{action}: {ev.kind}: {ev.detail}"
        return f"{action}: accepted (adapter was {reply.arm_state}); {reply.detail}"


def setpoint(args) -> str:
    key = keys.key(args.session, "controller", "setpoint")
    request = Setpoint(target=[args.x1, args.x2], duration_s=args.duration_s or 0.0, note="hil setpoint")
    with _client(args) as client:
        reply = SetpointReply.FromString(first_reply(client, args, key, request.SerializeToString(), "controller"))
    if not reply.accepted:
        raise OperatorFailed(f"setpoint refused: {reply.detail}", EXIT_REFUSED)
    return f"setpoint accepted at t = {reply.start_t:.3f} s: {reply.detail}"


def status(args) -> str:
    if args.manifest:
        return manifest_status(args)
    prefix = keys.session_prefix(args.session)
    with _client(args) as client:
        alive = [keys.service_of_liveliness_key(k) for k in client.alive(keys.liveliness_prefix(args.session),
                                                                          args.timeout_s)]
        collector = StatusCollector(prefix, alive)
        client.subscribe(prefix + "/**", collector.sample)
        time.sleep(args.window_s)  # listening window: health comes at 2 Hz (not synchronisation)
        now_ns = time.time_ns()
    rows = list(collector.rows.values())
    if not rows:
        raise OperatorFailed(f"no live services in session {args.session!r} at {', '.join(client.endpoints.connect)}",
                             EXIT_NO_ANSWER)
    return f"session {args.session}: {sum(r.alive for r in rows)} live services\n" + format_rows(rows, now_ns,
                                                                                                  args.window_s)


def manifest_status(args) -> str:
    """Per host of a manifest: its agent and its processes; then the session's live services."""
    from hil.launch.manifest import load_manifest
    from hil.launch.up import host_status

    lines, problems = host_status(args.manifest)
    m = load_manifest(args.manifest)
    args.manifest, args.session = None, m.session.name
    args.connect, args.zenoh_config = list(m.operator.connect), m.operator.zenoh_config
    try:
        lines.append(status(args))
    except OperatorFailed as exc:
        problems.append(str(exc))
    if problems:
        raise OperatorFailed("\n".join(lines + problems), EXIT_NO_ANSWER)
    return "\n".join(lines)


def add_parsers(sub) -> None:
    """The operator subcommands of `hil` (called by hil.cli.main.build_parser)."""
    for action, text in (("arm", "arm the plant adapter (leaves SAFE; resets the controller's integrators)"),
                         ("disarm", "disarm the plant adapter (valves neutral, load-holding valves closed)"),
                         ("estop", "e-stop: the adapter goes SAFE at once; only `hil arm` leaves it")):
        p = sub.add_parser(action, help=text)
        add_flags(p)
        p.set_defaults(func=lambda a, act=action: run(lambda: arm_action(a, act), act))
    p = sub.add_parser("setpoint", help="move the tool-point target (global frame, m), checked against the workspace")
    p.add_argument("x1", type=float, help="horizontal, outward, m")
    p.add_argument("x2", type=float, help="vertical, up, m")
    p.add_argument("--duration-s", type=float, default=None,
                   help="minimum-jerk move duration (default: about 0.1 m/s, at least 1 s)")
    add_flags(p)
    p.set_defaults(func=lambda a: run(lambda: setpoint(a), "setpoint"))
    p = sub.add_parser("status", help="the live services of a session with their health")
    p.add_argument("--window-s", type=float, default=1.2, help="how long to listen for health and messages")
    p.add_argument("--manifest", default=None, metavar="FILE",
                   help="per host of this manifest: its agent and processes (its session and operator endpoints)")
    add_flags(p)
    p.set_defaults(func=lambda a: run(lambda: status(a), "status"))


def run(work, name: str) -> int:
    try:
        print(work(), flush=True)
        return 0
    except OperatorFailed as exc:
        print(f"hil {name}: {exc}", file=sys.stderr)
        return exc.code
    except (ZenohConfigError, keys.KeyExprError, ConfigError) as exc:
        print(f"hil {name}: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # zenoh errors (bad endpoint, refused link): one line, no traceback
        print(f"hil {name}: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_NO_ANSWER
