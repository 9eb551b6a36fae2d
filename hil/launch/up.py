"""`hil up MANIFEST`, `hil down MANIFEST`, `hil status --manifest MANIFEST`: a session across hosts.

`hil up` checks everything before it starts anything: the manifest (hil.launch.manifest), the
scenario, the router at the operator's endpoints, every router of the manifest by its token
``hil/@router/<name>`` (`hil router --site NAME`; a chained router seen through the chain is linked
to it), and that every host in use has an agent answering with no service of this session
already running. Real time: before session time 0 every service's clock is checked against the
runner's (hil.session.run.check_session_clocks). Then it asks the agents to start
the services level by level (hil.launch.policy.start_levels), waiting for each level's
readiness tokens, and runs the session with the same pieces as `hil run` (hil.session.run:
arm, session clock, done tick, recorder check). When it ends, or fails, it asks the agents to
stop the services: the recorder last. A host whose agent went away gets AGENT_BACK_WAIT_S to have one
back first: a restarted agent adopts its predecessor's services ("<service> adopted") and stops them, their
exit codes unknown; an adopted recorder's file is read when it is complete.

During a run a service whose link drops loses its readiness token and gets it back by itself
when the link returns ("<service> ready again"); the plant adapter stays SAFE until an
operator `hil arm`.
"""
from __future__ import annotations

import queue
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

from hil.config import ConfigError
from hil.launch import protocol as proto
from hil.launch.manifest import Manifest, check_target_placement, load_manifest
from hil.launch.policy import restarted_out, start_levels
from hil.review import metrics as metrics_mod
from hil.session.processes import STOP_ORDER, SessionFailed, say_line
from hil.session.run import (
    RunOutcome,
    drive_run,
    open_runner_node,
    recording_failed,
    wait_for_recorder,
    wait_until_ready,
)

AGENT_TIMEOUT_S = 3.0
STOP_TIMEOUT_S = 6.0
AGENT_BACK_WAIT_S = 10.0  # at the end, how long a host whose agent is gone is given to get one back (a restart)


class UpError(RuntimeError):
    """A check before anything started failed (agent not answering, router unreachable, ...)."""


@dataclass
class Tracked:
    """What hil up knows of one service it asked an agent to start."""

    service: str
    host: str
    stopping: bool = False
    exit_code: int | None = None
    stopped: bool = False  # its agent answered the stop: it no longer runs (an adopted one's code is unknown)
    adopted: bool = False  # a restarted agent took it over from its predecessor


def scenario_overrides(m: Manifest) -> list[str]:
    """The manifest's overrides, and its session name as the scenario's (the recording's metadata agrees)."""
    return [*m.session.set, f'recording.session="{m.session.name}"']


def service_flags(m: Manifest, service: str) -> list[str]:
    """The flags an agent passes to `service` (every service gets the session's, the recorder its file)."""
    p, s = m.placements[service], m.session
    flags = ["--session", s.name, "--connect", ",".join(p.connect), "--mode", "client", "--time-mode", s.time_mode,
             "--scenario", s.scenario, "--tick-timeout-s", str(s.tick_timeout_s), "--lease-ms", str(s.lease_ms)]
    for item in scenario_overrides(m):
        flags += ["--set", item]
    if p.zenoh_config:
        flags += ["--zenoh-config", p.zenoh_config]
    if p.out:
        flags += ["--out", p.out]
    return flags + list(p.rt_flags)


def scheduling_summary(m: Manifest) -> str:
    """How each service is asked to be scheduled; what a host refuses its service says when it starts."""
    parts = []
    for service, p in sorted(m.placements.items()):
        if not p.rt_flags:
            parts.append(f"{service} on {p.host} off (the manifest): it shares its CPUs with every other job, "
                         "and a busy host can delay it past the adapter's deadman (SAFE)")
            continue
        flags = dict(zip(p.rt_flags[::2], p.rt_flags[1::2]))
        cpus = [v for k, v in zip(p.rt_flags[::2], p.rt_flags[1::2]) if k == "--cpu"]
        parts.append(f"{service} on {p.host} SCHED_FIFO {flags['--rt-priority']}"
                     + (f", CPU {'/'.join(cpus)}" if cpus else ""))
    return "; ".join(parts)


def _request(agents, host: str, request, timeout_s: float = AGENT_TIMEOUT_S) -> proto.Reply:
    payload = agents.request(host, proto.encode(request), timeout_s)
    if payload is None:
        raise UpError(f"agent of host {host!r} did not answer within {timeout_s:g} s")
    return proto.decode_reply(payload)


ROUTER_TIMEOUT_S = 3.0


def missing_routers(m: Manifest, seen_sites: set[str]) -> list[str]:
    """One line per manifest router not seen (pure): its name, host and endpoints, and what to check."""
    problems = []
    for name, router in m.routers.items():
        if name in seen_sites:
            continue
        where = f"router {name!r} (host {router.host}, listen {', '.join(router.listen)})"
        if not seen_sites:
            why = f"no router token at all: is it running with `hil router --site {name}`?"
        else:
            why = (f"not seen (seen: {', '.join(sorted(seen_sites))}): it is not running with `--site {name}`"
                   + (f", or it is not linked to the routers seen (check routers.{name}.connect and the "
                      f"other routers' connect)" if len(m.routers) > 1 else ""))
        problems.append(f"{where}: {why}")
    return problems


def check_routers(session, m: Manifest, timeout_s: float = ROUTER_TIMEOUT_S) -> set[str]:
    """Every router of the manifest is seen by its token `hil/@router/<name>` from the operator's endpoints.

    A token travels over router links only, so a router of another site seen from here is linked
    to this site's router (the chain works). Returns the sites seen; UpError names the missing ones.
    """
    from hil.transport.router import ROUTER_PREFIX, site_of_router_key

    seen = {site_of_router_key(str(r.ok.key_expr))
            for r in session.liveliness().get(f"{ROUTER_PREFIX}/*", timeout=timeout_s) if r.ok is not None}
    problems = missing_routers(m, seen)
    if problems:
        raise UpError(f"{m.source}: " + "; ".join(problems) + f" (looked from {', '.join(m.operator.connect)})")
    return seen


def check_agents(agents, m: Manifest) -> None:
    """Every host in use has a live agent that answers, and none runs this session yet."""
    hosts = m.hosts_in_use()
    alive = agents.alive(AGENT_TIMEOUT_S)
    missing = [h for h in hosts if h not in alive]
    if missing:
        raise UpError(f"{m.source}: no agent answering for host{'s' if len(missing) > 1 else ''} "
                      f"{', '.join(missing)} (no hil/@agent/<host> token at {', '.join(m.operator.connect)}); "
                      f"start `hil agent --host NAME --connect ...` there")
    for host in hosts:
        reply = _request(agents, host, proto.StatusRequest())
        running = [p for p in reply.processes if p.session == m.session.name and p.state == "running"]
        if running:
            raise UpError(f"session {m.session.name!r} already has {', '.join(p.service for p in running)} running on "
                          f"host {host!r}: `hil down {m.source}` first")


def up(manifest_path: str, *, verbose: bool = True, run_timeout_s: float | None = None) -> RunOutcome:
    say = say_line if verbose else (lambda _line: None)  # whole lines: Zenoh callbacks say things too
    m = load_manifest(manifest_path)
    from hil.scenario.build import build
    from hil.scenario.schema import load_scenario
    from hil.sim.session import period_of
    from hil.transport.agent_link import AgentClient

    setup = build(load_scenario(m.session.scenario, scenario_overrides(m)))  # a bad scenario fails here, not remotely
    check_target_placement(m, setup.scenario.name, setup.target is not None)  # ship to ship: its generator placed
    n = int(round(setup.scenario.duration_s / setup.control_dt_s))
    session, mode = m.session.name, m.session.time_mode
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    failures: list[str] = []
    events: list[tuple[str, str, str]] = []
    tracked: dict[str, Tracked] = {}
    exits: list[proto.ProcessEvent] = []  # agents' exit events, read by check()
    exits_lock = threading.Lock()
    recorder_restarts: list[int] = []  # a restarted recorder writes a new file: the session's record is split
    agents_gone: set[str] = set()  # hosts whose agent went away during the session (and is not back)
    agents_back = threading.Condition()  # notified when a gone agent is back
    try:
        node, tick_pub = open_runner_node(session, m.operator_endpoints(), mode, inbox, say)
    except Exception as exc:  # zenoh: router unreachable, credentials refused
        raise UpError(f"cannot join Zenoh at {', '.join(m.operator.connect)} (operator of {m.source}): {exc}") from None
    agents = AgentClient(node.session)
    ticks_done, wall_s = 0, 0.0
    out_path = Path(m.placements["recorder"].out)
    try:
        if m.routers:
            say(f"routers seen: {', '.join(sorted(check_routers(node.session, m)))}")
        check_agents(agents, m)  # refused here: nothing has started
    except BaseException:
        node.close()
        raise
    try:
        say(f"session {session}: {n} ticks ({mode}); hosts {', '.join(m.hosts_in_use())}")
        if mode == "real-time":
            say(f"real-time scheduling: {scheduling_summary(m)}")

        def on_agent_event(host: str, payload: bytes) -> None:
            try:
                ev = proto.decode_event(payload)
            except proto.ProtocolError as exc:
                say(f"agent {host}: undecodable event: {exc}")
                return
            if ev.session != session:
                return
            if ev.kind == "preparing":  # a heartbeat from the service's host (hil.session.heartbeat)
                inbox.put(("preparing", (ev.service, ev.detail)))
                return
            if ev.kind in ("exited", "stopped"):
                with exits_lock:
                    exits.append(ev)
            if ev.kind == "adopted":
                if ev.service in tracked:
                    tracked[ev.service].adopted = True
                say(f"{ev.service} adopted by the new agent of {host} pid={ev.pid} ({ev.detail})")
            if ev.kind == "restarted":
                say(f"{ev.service} restarted on {host} (restart {ev.restarts}) pid={ev.pid}")
                if ev.service == "recorder":
                    recorder_restarts.append(ev.restarts)

        agents.subscribe_events(on_agent_event)

        def on_agent_token(host: str, alive: bool) -> None:  # the loop does not need its agent: said, not ended
            if host not in m.hosts_in_use():
                return
            with agents_back:
                if not alive and host not in agents_gone:
                    agents_gone.add(host)
                    say(f"agent of host {host} gone (the agent, or its link): its services run on unsupervised (an "
                        "exit of theirs is not reported, and they cannot be stopped until it is back)")
                elif alive and host in agents_gone:
                    agents_gone.discard(host)
                    agents_back.notify_all()
                    say(f"agent of host {host} back (a restarted agent adopts the services its predecessor left "
                        "running: `<service> adopted` for each)")

        agents.watch_tokens(on_agent_token)

        def check() -> None:
            with exits_lock:
                pending, exits[:] = list(exits), []
            for ev in pending:
                t = tracked.get(ev.service)
                if t is None or t.stopping or ev.stop_requested:
                    continue
                tail = " | ".join(ev.stderr_tail)
                if ev.restarting:
                    say(f"{ev.service} on {ev.host} exited with {ev.exit_code}; restarting: {tail}")
                else:
                    t.exit_code = ev.exit_code
                    t.stopping = True
                    code = "an unknown code" if ev.exit_code is None else ev.exit_code  # None: adopted, not its child
                    failures.append(f"{ev.service} on host {ev.host} exited with {code}"
                                    + (f" ({ev.detail})" if ev.detail else "") + (f": {tail}" if tail else ""))

        ready: set[str] = set()
        for level in start_levels(list(m.placements)):
            for service in level:
                p = m.placements[service]
                reply = _request(agents, p.host, proto.StartRequest(session, service, tuple(service_flags(m, service)),
                                                                    p.restart))
                if not reply.ok:
                    raise SessionFailed(f"agent of {p.host} refused to start {service}: {reply.error}")
                tracked[service] = Tracked(service, p.host)
                pid = reply.processes[0].pid if reply.processes else 0
                say(f"started {service} on {p.host} pid={pid}")
            wait_until_ready(inbox, set(level), ready, events, failures, check, m.session.ready_timeout_s, say=say)
        say("all services ready")
        events_before_run = len(events)
        ticks_done, wall_s = drive_run(node, tick_pub, inbox, mode=mode, n=n, dt_s=setup.control_dt_s,
                                       arm=m.session.arm, tick_timeout_s=m.session.tick_timeout_s,
                                       run_timeout_s=run_timeout_s, failures=failures, events=events, check=check,
                                       say=say, expected_loss=lambda s: s not in tracked or tracked[s].stopping,
                                       clock_services=list(tracked),
                                       max_clock_offset_ns=None if m.session.max_clock_offset_ms is None
                                       else int(round(m.session.max_clock_offset_ms * 1e6)),
                                       on_recording_failure=setup.scenario.recording.on_failure)
        say(f"finished: {ticks_done}/{n} ticks in {wall_s:.2f} s ({ticks_done / wall_s if wall_s else 0:.0f} ticks/s)")
        if not recording_failed(failures):
            wait_for_recorder(node, session, ticks_done, failures, events, inbox, events_before_run, mode)
    except (SessionFailed, UpError, proto.ProtocolError) as exc:
        if str(exc) not in failures:
            failures.append(str(exc))
    finally:
        exit_codes = stop_services(agents, m, tracked, say, gone=agents_gone, back=agents_back)
        node.close()
    if recorder_restarts:
        files = [str(out_path)] + [restarted_out(str(out_path), k) for k in recorder_restarts]
        failures.append(f"the recording is split: the recorder was restarted {len(recorder_restarts)} time(s), so "
                        f"{', '.join(files)} each hold a part and the gaps between them are lost "
                        "(`hil recover` rewrites a torn one whole)")
    for service, t in tracked.items():  # a service nobody could stop (or that no agent knows any more) is no clean end
        if not t.stopped:
            failures.append(f"{service} on host {t.host} not stopped: its agent did not answer; it may "
                            f"still run (`hil down {manifest_path}` once the agent is back, or stop it by hand)")
    metrics, verdict = None, None
    if out_path.exists() and recorder_closed(exit_codes, tracked.get("recorder"), out_path):  # readable from here
        from hil.review.series import load_session
        from hil.review.verdict import of_recording as verdict_of_recording

        series, scenario_rec, _, _ = load_session(out_path)
        verdict = verdict_of_recording(out_path, session, setup.scenario, armed_expected=m.session.arm)
        failures.extend(f for f in verdict.failures if f not in failures)
        try:
            metrics = metrics_mod.compute(series, scenario_rec, period_of(setup))
        except metrics_mod.NoSamplesError as exc:  # e.g. stopped before the first period: say so, keep the file
            if failures:
                say(f"no metrics: {exc}")
            else:
                failures.append(f"no metrics: {exc}")
    return RunOutcome(not failures, failures, ticks_done, n, wall_s, ticks_done / wall_s if wall_s else 0.0, out_path,
                      metrics, events, exit_codes, verdict=verdict)


def recorder_closed(exit_codes: dict[str, int | None], recorder: Tracked | None, out_path: Path) -> bool:
    """The recorder ended cleanly: exit 0, or, adopted by a restarted agent (its code unknown), stopped with its
    file complete (summary and footer written)."""
    if exit_codes.get("recorder") == 0:
        return True
    if recorder is None or not (recorder.adopted and recorder.stopped and exit_codes.get("recorder") is None):
        return False
    from hil.recording.reader import open_recording

    return not open_recording(out_path).truncated


def stop_services(agents, m: Manifest, tracked: dict[str, Tracked], say, gone: set[str] = frozenset(),
                  back: threading.Condition | None = None) -> dict[str, int | None]:
    """Stop what was started: the recorder after the others (it records their last words). A host whose
    agent is gone (`gone`) is given AGENT_BACK_WAIT_S to get one back (`back` is notified then; a restarted
    agent adopts its predecessor's services); if none is back it is not asked, and its services' codes stay unknown."""
    codes: dict[str, int | None] = {}
    for t in tracked.values():
        t.stopping = True
    waiting = sorted({t.host for t in tracked.values()} & set(gone))
    if waiting and back is not None:
        say(f"stop: waiting up to {AGENT_BACK_WAIT_S:g} s for the agent of {', '.join(waiting)} to be back")
        with back:
            back.wait_for(lambda: not set(waiting) & set(gone), AGENT_BACK_WAIT_S)
    first = [s for s in STOP_ORDER if s in tracked and s != "recorder"]
    for group in (first, ["recorder"] if "recorder" in tracked else []):
        by_host: dict[str, list[str]] = {}
        for service in group:
            by_host.setdefault(tracked[service].host, []).append(service)
        for host in sorted(set(by_host) & set(gone)):
            say(f"stop on {host}: its agent is gone; not stopped: {', '.join(by_host.pop(host))}")
        threads = [threading.Thread(target=_stop_on_host, args=(agents, m.session.name, host, services, codes, say,
                                                                 tracked))
                   for host, services in by_host.items()]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    return codes


def _stop_on_host(agents, session: str, host: str, services: list[str], codes: dict, say,
                  tracked: dict[str, Tracked]) -> None:
    try:
        reply = _request(agents, host, proto.StopRequest(session, tuple(services), STOP_TIMEOUT_S),
                         STOP_TIMEOUT_S + AGENT_TIMEOUT_S)
    except (UpError, proto.ProtocolError) as exc:
        say(f"stop on {host}: {exc}")
        for service in services:
            codes[service] = None
        return
    for p in reply.processes:
        codes[p.service] = p.exit_code
        if p.service in tracked:
            tracked[p.service].stopped = p.state == "exited"
            tracked[p.service].adopted |= p.adopted
            if p.adopted:
                say(f"stopped {p.service} on {host} (adopted: exit code unknown)")


def down(manifest_path: str) -> tuple[list[str], list[str]]:
    """Stop every service of the manifest's session on every host: (lines to print, problems)."""
    from hil.transport.agent_link import AgentClient

    m = load_manifest(manifest_path)
    lines, problems = [], []
    try:
        agents = AgentClient.open(m.operator_endpoints())
    except Exception as exc:
        raise UpError(f"cannot join Zenoh at {', '.join(m.operator.connect)}: {exc}") from None
    try:
        for host in m.hosts_in_use():
            try:
                reply = _request(agents, host, proto.StopRequest(m.session.name, None, STOP_TIMEOUT_S),
                                 STOP_TIMEOUT_S + AGENT_TIMEOUT_S)
            except UpError as exc:
                problems.append(str(exc))
                continue
            stopped = ", ".join(f"{p.service} (exit {'unknown: adopted' if p.adopted else p.exit_code})"
                                for p in reply.processes) or "nothing running"
            lines.append(f"{host}: {stopped}")
    finally:
        agents.close()
    return lines, problems


def host_status(manifest_path: str) -> tuple[list[str], list[str]]:
    """Per host: its agent, and the processes of the manifest's session there."""
    from hil.transport.agent_link import AgentClient

    m = load_manifest(manifest_path)
    lines, problems = [], []
    agents = AgentClient.open(m.operator_endpoints())
    try:
        alive = agents.alive(AGENT_TIMEOUT_S)
        for host in sorted(m.hosts):
            placed = [s for s, p in m.placements.items() if p.host == host]
            if host not in alive:
                problems.append(f"{host}: no agent ({', '.join(placed) or 'no services'} placed there)")
                continue
            try:
                reply = _request(agents, host, proto.StatusRequest())
            except UpError as exc:
                problems.append(str(exc))
                continue
            procs = {p.service: p for p in reply.processes if p.session == m.session.name}
            parts = []
            for service in placed:
                p = procs.get(service)
                parts.append(f"{service} not started" if p is None else
                             f"{service} {p.state} pid={p.pid}" + (" adopted" if p.adopted else "")
                             + (f" exit={p.exit_code}" if p.exit_code is not None else "")
                             + (f" restarts={p.restarts}" if p.restarts else ""))
            lines.append(f"host {host}: agent up; " + ("; ".join(parts) or "no services placed"))
    finally:
        agents.close()
    return lines, problems


def cmd_up(args) -> int:
    from hil.session.run import print_outcome

    try:
        outcome = up(args.manifest)
    except (UpError, ConfigError) as exc:
        print(f"hil up: {exc}", file=sys.stderr)
        return 2
    print(f"{args.manifest}: {outcome.ticks_done}/{outcome.ticks_total} ticks in {outcome.wall_s:.2f} s "
          f"({outcome.ticks_per_s:.0f} ticks/s), recorded to {outcome.path}")
    print_outcome(outcome, prog="hil up")
    return 0 if outcome.ok else 1


def cmd_down(args) -> int:
    try:
        lines, problems = down(args.manifest)
    except (UpError, ConfigError) as exc:
        print(f"hil down: {exc}", file=sys.stderr)
        return 2
    for line in lines:
        print(line)
    for problem in problems:
        print(f"hil down: {problem}", file=sys.stderr)
    return 3 if problems else 0


def add_parsers(sub) -> None:
    p = sub.add_parser("up", help="validate a manifest, start its services on their hosts' agents, run the session")
    p.add_argument("manifest", help="a manifest TOML file (deploy/manifests/)")
    p.set_defaults(func=cmd_up)
    p = sub.add_parser("down", help="stop every service of a manifest's session on every host")
    p.add_argument("manifest")
    p.set_defaults(func=cmd_down)
    from hil.launch.agent import DESCRIPTION, add_arguments

    p = sub.add_parser("agent", help=DESCRIPTION.lower().rstrip("."), description=DESCRIPTION)
    add_arguments(p)
    p.set_defaults(func=cmd_agent)


def cmd_agent(args) -> int:
    from hil.launch.agent import run

    return run(args)
