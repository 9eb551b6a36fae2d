"""What a host agent runs, kept in a small JSON file so that the agent started after it can adopt its services.

The agent rewrites the file atomically (a temporary file renamed over it) at every start, exit and stop:
one record per service process, with what identifies the process beyond its pid, which the kernel
reuses: its start time (psutil's create_time, s since the epoch) and its command line. A new agent
adopts a record's process only if all three still match (`find_process`); a record whose process is
gone, or whose pid now belongs to another process, is reported gone.

    write_state(path, host, records)         # atomically, naming the agent that wrote it
    records = read_state(path, host)         # StateError: a one-line reason (garbage, another host's, or
                                             # written by an agent that still runs)
    process = find_process(record)           # psutil.Process, or None: gone or a reused pid
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import psutil

from hil.launch.policy import RestartPolicy

STATE_VERSION = 1
CREATE_TIME_TOLERANCE_S = 0.01  # create_time is boot time + clock ticks: equal for one process, 10 ms per tick


class StateError(ValueError):
    """A state file that cannot be read as one (its one-line reason)."""


@dataclass(frozen=True)
class ServiceRecord:
    """One service process an agent runs, and what it needs to take it over."""

    session: str
    service: str
    pid: int
    create_time_s: float  # psutil create_time: with the pid and command line, the process's identity
    cmdline: tuple[str, ...]
    flags: tuple[str, ...]
    policy: RestartPolicy
    restarts: int
    log_path: str


def state_path(state_dir: Path, host: str) -> Path:
    return state_dir / f"agent-{host}.state.json"


def write_state(path: Path, host: str, records: list[ServiceRecord]) -> None:
    """The file holds `records`, whole: a reader (or a crash) never sees half of it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    body = {"version": STATE_VERSION, "host": host,
            "agent": {"pid": os.getpid(), "create_time_s": psutil.Process().create_time()},
            "services": [{**asdict(r), "cmdline": list(r.cmdline), "flags": list(r.flags)} for r in records]}
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(body, indent=1))
    os.replace(tmp, path)


def read_state(path: Path, host: str) -> list[ServiceRecord]:
    """The records of `path` ([] when there is none); StateError names what is wrong with it."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        return []
    except OSError as exc:
        raise StateError(f"{path}: cannot read it: {exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise StateError(f"{path}: not JSON: {exc}") from None
    if not isinstance(data, dict) or data.get("version") != STATE_VERSION:
        raise StateError(f"{path}: not an agent state file of version {STATE_VERSION}")
    if data.get("host") != host:
        raise StateError(f"{path}: written by the agent of host {data.get('host')!r}, not {host!r}")
    writer = data.get("agent")
    if not isinstance(writer, dict):
        raise StateError(f"{path}: 'agent' must name the agent that wrote it")
    try:
        writer_pid, writer_start_s = _int(writer["pid"]), float(writer["create_time_s"])
    except (KeyError, TypeError, ValueError) as exc:
        raise StateError(f"{path}: 'agent': {type(exc).__name__}: {exc}") from None
    if writer_pid != os.getpid() and _same_process(writer_pid, writer_start_s):
        raise StateError(f"{path}: the agent that wrote it still runs (pid {writer_pid}): one agent per host")
    services = data.get("services")
    if not isinstance(services, list):
        raise StateError(f"{path}: 'services' must be a list")
    records = []
    for i, item in enumerate(services):
        try:
            policy = item["policy"]
            records.append(ServiceRecord(
                str(item["session"]), str(item["service"]), _int(item["pid"]), float(item["create_time_s"]),
                _strings(item["cmdline"]), _strings(item["flags"]),
                RestartPolicy(str(policy["mode"]), _int(policy["max_restarts"])), _int(item["restarts"]),
                str(item["log_path"])))
        except (KeyError, TypeError, ValueError) as exc:
            raise StateError(f"{path}: service entry {i}: {type(exc).__name__}: {exc}") from None
    return records


def _int(value) -> int:
    if not isinstance(value, int) or isinstance(value, bool):
        raise ValueError(f"{value!r} is not an integer")
    return value


def _strings(value) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"{value!r} is not a list of strings")
    return tuple(value)


def identity(pid: int, settle_s: float = 1.0) -> tuple[float, tuple[str, ...]]:
    """A running process's (create_time_s, cmdline), what a record keeps of it; psutil.Error if it is gone."""
    process = psutil.Process(pid)
    deadline = time.monotonic() + settle_s
    cmdline = process.cmdline()
    while not cmdline and time.monotonic() < deadline:  # measured: empty for a moment just after its exec
        time.sleep(0.005)
        cmdline = process.cmdline()
    return process.create_time(), tuple(cmdline)


def _same_process(pid: int, create_time_s: float) -> bool:
    try:
        return abs(psutil.Process(pid).create_time() - create_time_s) < CREATE_TIME_TOLERANCE_S
    except (psutil.NoSuchProcess, psutil.AccessDenied):
        return False


def find_process(record: ServiceRecord) -> psutil.Process | None:
    """The record's process if it still runs: the same pid, start time and command line (never a reused pid)."""
    try:
        process = psutil.Process(record.pid)
        same = (abs(process.create_time() - record.create_time_s) < CREATE_TIME_TOLERANCE_S
                and tuple(process.cmdline()) == record.cmdline)
        if not same or process.status() == psutil.STATUS_ZOMBIE:
            return None
        return process
    except (psutil.NoSuchProcess, psutil.AccessDenied):
        return None
