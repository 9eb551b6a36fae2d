"""Requests to a host agent and its replies and events, as typed values with a JSON encoding (pure).

A control-plane exchange a few times per session, so JSON (readable with any Zenoh tool)
rather than protobuf. Every decode checks its fields and raises `ProtocolError` naming what
was wrong; an agent answers a bad request with ``{"ok": false, "error": ...}``.

    StartRequest(session, service, flags, restart)   -> Reply(ok, error, processes)
    StopRequest(session, services | None, timeout_s) -> Reply(ok, error, processes)   (None: all)
    StatusRequest()                                  -> Reply(ok, error, processes)
    ProcessEvent: what the agent publishes when a process starts, exits, restarts or is stopped, and, after
                  a restart of the agent, per service of its predecessor's it adopted (hil.launch.agent).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

from hil.launch.policy import RestartPolicy

OPS = ("start", "stop", "status")
# preparing: a heartbeat of progress (detail: what); adopted: a new agent took the service over from its predecessor
EVENT_KINDS = ("started", "exited", "restarted", "stopped", "preparing", "adopted")


class ProtocolError(ValueError):
    """A request, reply or event that does not decode."""


@dataclass(frozen=True)
class StartRequest:
    session: str
    service: str
    flags: tuple[str, ...]
    restart: RestartPolicy = RestartPolicy()


@dataclass(frozen=True)
class StopRequest:
    session: str
    services: tuple[str, ...] | None = None  # None: every service of the session on this host
    timeout_s: float = 6.0


@dataclass(frozen=True)
class StatusRequest:
    pass


@dataclass(frozen=True)
class ProcessInfo:
    session: str
    service: str
    pid: int
    state: str  # "running" | "exited"
    exit_code: int | None  # None while it runs, and for an adopted process (not the agent's child: unknown)
    restarts: int
    restart_policy: str
    log: str  # the process's log file on the agent's host
    stderr_tail: tuple[str, ...] = ()
    adopted: bool = False  # started by the agent before this one (hil.launch.agent)


@dataclass(frozen=True)
class Reply:
    ok: bool
    error: str = ""
    processes: tuple[ProcessInfo, ...] = ()


@dataclass(frozen=True)
class ProcessEvent:
    host: str
    session: str
    service: str
    kind: str  # one of EVENT_KINDS
    pid: int
    exit_code: int | None = None
    restarts: int = 0
    stop_requested: bool = False
    restarting: bool = False  # "exited" and the policy starts it again
    detail: str = ""
    stderr_tail: tuple[str, ...] = field(default_factory=tuple)


Request = StartRequest | StopRequest | StatusRequest


def encode(value) -> bytes:
    if isinstance(value, (StartRequest, StopRequest, StatusRequest)):
        op = {StartRequest: "start", StopRequest: "stop", StatusRequest: "status"}[type(value)]
        return json.dumps({"op": op, **asdict(value)}).encode()
    return json.dumps(asdict(value)).encode()


def _load(payload: bytes, what: str) -> dict:
    try:
        data = json.loads(payload.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProtocolError(f"{what}: not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ProtocolError(f"{what}: expected a JSON object, got {type(data).__name__}")
    return data


def _field(data: dict, name: str, types, what: str, default=...):
    if name not in data:
        if default is ...:
            raise ProtocolError(f"{what}: missing field {name!r}")
        return default
    value = data[name]
    allowed = types if isinstance(types, tuple) else (types,)
    if not isinstance(value, allowed) or (isinstance(value, bool) and bool not in allowed):  # True is an int
        raise ProtocolError(f"{what}: field {name!r} = {value!r} has the wrong type")
    return value


def _strings(value, name: str, what: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ProtocolError(f"{what}: field {name!r} must be a list of strings, got {value!r}")
    return tuple(value)


def decode_request(payload: bytes) -> Request:
    data = _load(payload, "request")
    op = _field(data, "op", str, "request")
    what = f"{op} request"
    known = {"start": {"op", "session", "service", "flags", "restart"},
             "stop": {"op", "session", "services", "timeout_s"}, "status": {"op"}}
    if op not in known:
        raise ProtocolError(f"request: op {op!r}: expected one of {', '.join(OPS)}")
    unknown = set(data) - known[op]
    if unknown:
        raise ProtocolError(f"{what}: unknown fields {sorted(unknown)}")
    if op == "status":
        return StatusRequest()
    session = _field(data, "session", str, what)
    if op == "start":
        restart = _field(data, "restart", dict, what, {})
        mode = restart.get("mode", "never")
        if mode not in ("never", "on-failure"):
            raise ProtocolError(f"{what}: restart mode {mode!r}: expected 'never' or 'on-failure'")
        max_restarts = restart.get("max_restarts", 0)
        if not isinstance(max_restarts, int) or isinstance(max_restarts, bool) or max_restarts < 0:
            raise ProtocolError(f"{what}: restart max_restarts {max_restarts!r}: expected an integer >= 0")
        return StartRequest(session, _field(data, "service", str, what),
                            _strings(_field(data, "flags", list, what), "flags", what), RestartPolicy(mode, max_restarts))
    services = _field(data, "services", (list, type(None)), what, None)
    timeout_s = _field(data, "timeout_s", (int, float), what, 6.0)
    return StopRequest(session, None if services is None else _strings(services, "services", what), float(timeout_s))


def _process(d: dict) -> ProcessInfo:
    try:
        return ProcessInfo(**{**d, "stderr_tail": tuple(d.get("stderr_tail", ()))})
    except TypeError as exc:
        raise ProtocolError(f"process entry {d!r}: {exc}") from None


def decode_reply(payload: bytes) -> Reply:
    data = _load(payload, "reply")
    processes = _field(data, "processes", list, "reply", [])
    return Reply(bool(_field(data, "ok", bool, "reply")), str(data.get("error", "")),
                 tuple(_process(p) for p in processes))


def decode_event(payload: bytes) -> ProcessEvent:
    data = _load(payload, "event")
    if data.get("kind") not in EVENT_KINDS:
        raise ProtocolError(f"event: kind {data.get('kind')!r}: expected one of {', '.join(EVENT_KINDS)}")
    try:
        return ProcessEvent(**{**data, "stderr_tail": tuple(data.get("stderr_tail", ()))})
    except TypeError as exc:
        raise ProtocolError(f"event {data!r}: {exc}") from None
