"""`hil agent --host NAME --connect ENDPOINT`: one per machine; starts, stops and watches services.

The agent joins Zenoh with explicit endpoints (multicast scouting is off everywhere), declares
``hil/@agent/<host>`` and answers requests on ``hil/@agent/<host>/request`` (hil.launch.protocol):
start a service of a session, stop some or all of a session's services, report its processes.
It publishes every start, exit, restart and stop on ``hil/@agent/<host>/events``.

Each service runs as ``python -m services.<module>`` in its own process group, its output in
``<log-dir>/<session>-<service>.log``. Restart policy per service (hil.launch.policy): "never"
or "on-failure" within a budget; the plant adapter and the platform generators (the crane's and, ship
to ship, the target's) are never restarted automatically, whatever the request says. SIGTERM stops every
service (adopted ones too), then the agent.

A service started with real-time scheduling (``--rt-priority``) needs this host's real-time lease
(hil.session.rt_lease), as `hil run --rt-priority` does: the agent takes it for the session at its first
such start, shares it with that session's other services, and drops it when none of them runs any more.
A start for another session while it is held is refused at once, naming the holder (a request has no
time to wait in).

Services run in process groups of their own and outlive their agent. What the agent runs is kept in
``<state-dir>/agent-<host>.state.json`` (default: the log dir; hil.launch.agent_state), rewritten atomically at
every start, exit and stop. An agent started after one that died adopts each service still running whose pid,
start time and command line match (never a reused pid), says which are gone, and publishes an "adopted" event
per adopted service. An adopted process is not its child: it is watched by polling, its exit code is unknown
(None; its "exited" event says so), and it is never restarted automatically, whatever its policy. Its stderr
pipe is opened again through /proc, so its lines reach its log again; what it wrote while no agent read it is
lost (the write failed with EPIPE). A real-time service's session takes the lease back on adoption (the dead
agent's flock went with it); if another session holds it by then, the agent says so and adopts it anyway.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import psutil

from hil.launch import protocol as proto
from hil.launch.agent_state import ServiceRecord, StateError, find_process, identity, read_state, state_path, write_state
from hil.launch.policy import ACTUATOR_SERVICES, PolicyError, RestartPolicy, effective_policy, restarted_out, service_argv, should_restart
from hil.transport.config import ZenohConfigError, add_common_flags, endpoints_from_args
from hil.session.heartbeat import heartbeat_of
from hil.session.rt_lease import HostBusy, RealTimeLease

STDERR_TAIL_LINES = 20
ADOPTED_POLL_S = 0.2  # how often an adopted process (not our child: no wait) is looked at
ADOPTED_NOTE = "not this agent's child: its exit code is unknown, and it is never restarted automatically"
DESCRIPTION = "Start, stop and watch heave-hil services on this host (one agent per machine)."


@dataclass
class Managed:
    """One service process of one session, across its restarts."""

    session: str
    service: str
    flags: list[str]
    policy: RestartPolicy
    log_path: Path
    process: subprocess.Popen | None = None  # a child of this agent
    adopted: psutil.Process | None = None  # or a predecessor's child, adopted: watched by polling
    identity: tuple[float, tuple[str, ...]] | None = None  # (create_time_s, cmdline) of the process, for a successor
    adoption_note: str = ""  # what its adoption could not do (the real-time lease)
    restarts: int = 0
    stop_requested: bool = False
    stderr_tail: deque = field(default_factory=lambda: deque(maxlen=STDERR_TAIL_LINES))

    @property
    def real_time(self) -> bool:
        """Started with real-time scheduling: it needs the host's real-time lease."""
        return "--rt-priority" in self.flags[::2]

    @property
    def pid(self) -> int:
        if self.process is not None:
            return self.process.pid
        return self.adopted.pid if self.adopted is not None else 0

    def running(self) -> bool:
        if self.process is not None:
            return self.process.poll() is None
        return self.adopted is not None and _adopted_alive(self.adopted)

    def exit_code(self) -> int | None:
        """The exit code of an exited child; None while it runs, and always for an adopted process (unknown)."""
        return self.process.poll() if self.process is not None else None

    def wait(self, timeout_s: float) -> bool:
        """Until the process ends or `timeout_s` passes: whether it ended."""
        if self.process is not None:
            try:
                self.process.wait(timeout_s)
                return True
            except subprocess.TimeoutExpired:
                return False
        deadline = time.monotonic() + timeout_s
        while self.running():
            if time.monotonic() >= deadline:
                return False
            time.sleep(min(ADOPTED_POLL_S, max(0.0, deadline - time.monotonic())))
        return True

    def signal(self, signum: int) -> None:
        """To the service's process group (its own: started with start_new_session)."""
        if self.pid and self.running():
            try:
                os.killpg(self.pid, signum)
                if signum == signal.SIGTERM:
                    os.killpg(self.pid, signal.SIGCONT)  # a SIGSTOPped service handles its SIGTERM too
            except ProcessLookupError:
                pass

    def info(self) -> proto.ProcessInfo:
        return proto.ProcessInfo(self.session, self.service, self.pid, "running" if self.running() else "exited",
                                 self.exit_code(), self.restarts, self.policy.mode, str(self.log_path),
                                 tuple(self.stderr_tail)[-5:], adopted=self.adopted is not None)

    def record(self) -> ServiceRecord | None:
        """What the state file keeps of it (None: nothing runs)."""
        if self.identity is None or not self.running():
            return None
        return ServiceRecord(self.session, self.service, self.pid, self.identity[0], self.identity[1],
                             tuple(self.flags), self.policy, self.restarts, str(self.log_path))


def _adopted_alive(process: psutil.Process) -> bool:
    try:  # is_running compares the start time too: a reused pid is not ours
        return process.is_running() and process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


class Supervisor:
    """The agent's processes; `handle(payload) -> payload` is the request queryable's body."""

    def __init__(self, host: str, log_dir: Path, publish, python: str = sys.executable, state_dir: Path | None = None,
                 say=lambda line: print(line, file=sys.stderr, flush=True)):
        self.host = host
        self.log_dir = log_dir
        self.state_path = state_path(state_dir or log_dir, host)
        self.say = say  # one line for the agent's operator (stderr)
        self.publish = publish  # bytes -> None: the event publisher
        self.python = python
        self.lock = threading.Lock()
        self.procs: dict[tuple[str, str], Managed] = {}
        self.leases: dict[str, RealTimeLease] = {}  # session -> this host's real-time lease, while it needs it

    # -- requests (Zenoh threads) --------------------------------------------------------
    def handle(self, payload: bytes) -> bytes:
        try:
            request = proto.decode_request(payload)
            if isinstance(request, proto.StartRequest):
                reply = self.start(request)
            elif isinstance(request, proto.StopRequest):
                reply = self.stop(request)
            else:
                reply = proto.Reply(True, processes=self.infos())
        except (proto.ProtocolError, PolicyError) as exc:
            reply = proto.Reply(False, f"{self.host}: {exc}")
        except OSError as exc:  # the process could not be started (log dir, executable)
            reply = proto.Reply(False, f"{self.host}: {exc}")
        return proto.encode(reply)

    def infos(self, session: str | None = None) -> tuple[proto.ProcessInfo, ...]:
        with self.lock:
            return tuple(m.info() for m in self.procs.values() if session is None or m.session == session)

    def start(self, req: proto.StartRequest) -> proto.Reply:
        service_argv(self.python, req.service, list(req.flags))  # refuses before anything starts
        with self.lock:
            old = self.procs.get((req.session, req.service))
            if old is not None and old.running():
                return proto.Reply(False, f"{self.host}: {req.service} of session {req.session} already runs "
                                          f"(pid {old.pid})", (old.info(),))
            if "--rt-priority" in req.flags[::2] and req.session not in self.leases:
                try:  # flock is per open file: this agent's lease for another session refuses it too, naming that one
                    self.leases[req.session] = RealTimeLease(req.session).acquire()
                except HostBusy as exc:
                    return proto.Reply(False, f"{self.host}: {req.service} of session {req.session}: {exc}")
            self.log_dir.mkdir(parents=True, exist_ok=True)
            managed = Managed(req.session, req.service, list(req.flags), effective_policy(req.service, req.restart),
                              self.log_dir / f"{req.session}-{req.service}.log")
            self.procs[(req.session, req.service)] = managed
            self._spawn(managed)
            return proto.Reply(True, processes=(managed.info(),))

    def _spawn(self, m: Managed) -> None:
        flags = list(m.flags)
        if m.restarts and "--out" in flags:  # a restarted recorder never writes over its first file
            i = flags.index("--out") + 1
            flags[i] = restarted_out(flags[i], m.restarts)
        log = open(m.log_path, "a", buffering=1)
        log.write(f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} start {m.service} (restart {m.restarts}): "
                  f"{' '.join(flags)}\n")
        m.process = subprocess.Popen(service_argv(self.python, m.service, flags), stdout=log,
                                     stderr=subprocess.PIPE, text=True, start_new_session=True)
        log.close()  # the child holds its own descriptor
        try:  # Popen returns after the exec: this is the service's own command line
            m.identity = identity(m.process.pid)
        except psutil.Error:
            m.identity = None  # already gone: its watcher reports the exit
        self._save()
        self._event(m, "restarted" if m.restarts else "started")
        threading.Thread(target=self._watch, args=(m, m.process), daemon=True,
                         name=f"watch-{m.session}-{m.service}").start()

    def _copy_stderr(self, m: Managed, stderr) -> None:
        """The service's stderr into its log, until its end: heartbeats forwarded, the other lines kept in the tail."""
        with open(m.log_path, "a", buffering=1) as log, stderr:
            for line in stderr:
                log.write(line)
                beat = heartbeat_of(line)
                if beat is not None:  # forwarded, so the runner's readiness wait sees work, not a stall
                    self._event(m, "preparing", detail=beat[1])
                    continue
                m.stderr_tail.append(line.rstrip("\n"))

    def _watch(self, m: Managed, process: subprocess.Popen) -> None:
        self._copy_stderr(m, process.stderr)
        code = process.wait()
        with self.lock:
            if m.process is not process:
                return
            restart = should_restart(m.policy, code, m.restarts, m.stop_requested)
            note = ""
            if code != 0 and not m.stop_requested and not restart:
                note = ("never restarted automatically: it drives actuators" if m.service in ACTUATOR_SERVICES
                        else f"restart policy {m.policy.mode}, {m.restarts} of {m.policy.max_restarts} restarts used")
            if not restart:
                self._release_if_done(m.session)  # before the event: who sees the exit finds the lease free
                self._save()
            self._event(m, "stopped" if m.stop_requested else "exited", code, restarting=restart, detail=note)
            if restart:
                m.restarts += 1
                self._spawn(m)

    def _watch_adopted(self, m: Managed) -> None:
        """An adopted process ends unseen by wait(): looked at every ADOPTED_POLL_S; its code stays unknown."""
        stderr = _reopen_stderr(m.pid)
        if stderr is not None:
            self._copy_stderr(m, stderr)
        while m.running():
            time.sleep(ADOPTED_POLL_S)
        with self.lock:
            if self.procs.get((m.session, m.service)) is not m and not m.stop_requested:
                return  # replaced by a new start
            self._release_if_done(m.session)
            self._save()
            self._event(m, "stopped" if m.stop_requested else "exited", None, detail=ADOPTED_NOTE)

    # -- adoption (at start, before any request) ------------------------------------------------
    def adopt(self) -> list[Managed]:
        """Take over the services the previous agent of this host left running (its state file): each whose
        pid, start time and command line still match. Says one line per adopted or gone service, or why the
        file is unusable; the adopted ones are announced by `announce` (once events can go out)."""
        try:
            records = read_state(self.state_path, self.host)
        except StateError as exc:
            self.say(f"hil agent {self.host}: {exc}; adopting nothing")
            return []
        adopted = []
        with self.lock:
            for r in records:
                process = find_process(r)
                if process is None:
                    self.say(f"hil agent {self.host}: {r.service} of session {r.session} (pid {r.pid}) is gone")
                    continue
                m = Managed(r.session, r.service, list(r.flags), r.policy, Path(r.log_path), adopted=process,
                            identity=(r.create_time_s, r.cmdline), restarts=r.restarts)
                if m.real_time and r.session not in self.leases:
                    try:  # its holder, the previous agent, is dead: the kernel dropped its flock
                        self.leases[r.session] = RealTimeLease(r.session).acquire()
                    except (HostBusy, OSError) as exc:  # taken by another session meanwhile, or no lease file
                        m.adoption_note = f"real-time lease not taken back: {exc}"
                        self.say(f"hil agent {self.host}: {r.service} of session {r.session}: {m.adoption_note}")
                self.procs[(r.session, r.service)] = m
                adopted.append(m)
                self.say(f"hil agent {self.host}: adopted {r.service} of session {r.session} pid {r.pid}")
            self._save()
        for m in adopted:
            threading.Thread(target=self._watch_adopted, args=(m,), daemon=True,
                             name=f"watch-{m.session}-{m.service}").start()
        return adopted

    def announce(self, adopted: list[Managed]) -> None:
        """An "adopted" event per adopted service: `hil up` knows its services are supervised again."""
        for m in adopted:
            self._event(m, "adopted", detail="; ".join(filter(None, (ADOPTED_NOTE, m.adoption_note))))

    def _save(self) -> None:
        """Under self.lock (or before any thread runs): the state file holds what runs now."""
        records = [r for r in (m.record() for m in self.procs.values()) if r is not None]
        try:
            write_state(self.state_path, self.host, records)
        except OSError as exc:  # supervision goes on; only a successor's adoption is lost
            self.say(f"hil agent {self.host}: state file not written: {exc}")

    def stop(self, req: proto.StopRequest) -> proto.Reply:
        with self.lock:
            targets = [m for (s, name), m in self.procs.items()
                       if s == req.session and (req.services is None or name in req.services)]
            for m in targets:
                m.stop_requested = True
        for m in targets:  # every one signalled first, then each awaited: stops run in parallel
            m.signal(signal.SIGTERM)
        deadline = time.monotonic() + req.timeout_s
        for m in targets:
            if not m.wait(max(0.0, deadline - time.monotonic())):
                m.signal(signal.SIGKILL)
                m.wait(req.timeout_s)
        infos = tuple(m.info() for m in targets)
        with self.lock:
            for m in targets:
                self.procs.pop((m.session, m.service), None)
            self._release_if_done(req.session)
            self._save()
        return proto.Reply(True, processes=infos)

    def _release_if_done(self, session: str) -> None:
        """Under self.lock: the session's real-time lease, dropped once none of its real-time services runs here."""
        lease = self.leases.get(session)
        if lease is None:
            return
        if any(m.session == session and m.real_time and m.running() for m in self.procs.values()):
            return
        lease.release()
        del self.leases[session]

    def stop_everything(self, timeout_s: float = 6.0) -> None:
        for session in sorted({s for s, _ in self.procs}):
            self.stop(proto.StopRequest(session, None, timeout_s))

    def _event(self, m: Managed, kind: str, code: int | None = None, *, restarting: bool = False,
               detail: str = "") -> None:
        event = proto.ProcessEvent(self.host, m.session, m.service, kind, m.pid, code,
                                   m.restarts, m.stop_requested, restarting, detail, tuple(m.stderr_tail)[-3:])
        try:
            self.publish(proto.encode(event))
        except Exception as exc:  # telemetry: an event that cannot go out never stops supervision
            print(f"hil agent {self.host}: event not published: {exc}", file=sys.stderr)


def _reopen_stderr(pid: int):
    """An adopted process's stderr pipe, opened again through /proc (a pipe opens there like a FIFO), so its
    lines reach its log again; None when it is no pipe or cannot be opened (what it wrote with no reader is lost)."""
    path = f"/proc/{pid}/fd/2"
    try:
        if not os.readlink(path).startswith("pipe:"):
            return None
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # never blocks waiting for a writer
    except OSError:
        return None
    os.set_blocking(fd, True)
    return open(fd, "r", errors="replace")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", required=True, help="this host's name in manifests (one Zenoh key chunk)")
    parser.add_argument("--log-dir", default=None, help="service logs (default: out/agent-<host>)")
    parser.add_argument("--state-dir", default=None,
                        help="where the agent keeps what it runs, for the agent after it to adopt (default: --log-dir)")
    parser.add_argument("--lease-ms", type=int, default=1000, help="Zenoh link lease of the agent (ms)")
    add_common_flags(parser)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hil agent", description=DESCRIPTION)
    add_arguments(parser)
    return run(parser.parse_args(argv))


def run(args: argparse.Namespace) -> int:
    from hil.transport.agent_link import AgentLink
    from hil.transport.keys import KeyExprError

    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    supervisor: Supervisor | None = None
    try:
        endpoints = endpoints_from_args(args)
        holder: dict = {}
        log_dir = Path(args.log_dir or f"out/agent-{args.host}")
        supervisor = Supervisor(args.host, log_dir, lambda payload: holder["link"].publish_event(payload),
                                state_dir=Path(args.state_dir) if args.state_dir else log_dir)
        adopted = supervisor.adopt()  # before the link: the first request already finds them
        link = holder["link"] = AgentLink(args.host, endpoints, supervisor.handle, lease_ms=args.lease_ms).open()
        supervisor.announce(adopted)
    except (ZenohConfigError, KeyExprError) as exc:
        print(f"hil agent: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # zenoh: a router that cannot be reached, a refused login
        print(f"hil agent: cannot join Zenoh at {', '.join(args.connect) or 'the config file'}: {exc}", file=sys.stderr)
        return 1
    print(f"ready agent {args.host} connect={','.join(endpoints.connect)}", flush=True)
    try:
        while not stop.wait(1.0):  # the timeout only lets signal handlers run promptly
            pass
    finally:
        supervisor.stop_everything()
        link.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
