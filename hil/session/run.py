"""`hil run`: a session as separate processes — a router and the four services — on loopback.

Starts ``python -m hil.transport.router`` on a free port (waits for its ready line), then
services.platform_generator, services.controller, services.plant_adapter and
services.recorder as Zenoh clients of it; waits for each one's readiness token; arms the
plant adapter (the operator's arm, which also resets the controller's integrators); in
lockstep publishes the start tick and waits for the adapter's done/aborted tick; waits until
the recorder has the last tick's messages (by seq, with a timeout); stops everything
(SIGTERM, then SIGKILL after a timeout) and computes the metrics from the recording.

A service that exits early, a lockstep timeout alarm, or a run that does not finish in time
ends the session with the failing participant named in `RunOutcome.failures`.

Which module is which service, their flags, links, scheduling and stop are hil.session.processes;
how the session went (SAFE by plan or not, missed deadlines) is judged at the end by hil.review.verdict.

backend="mavlink" (real time only): the plant adapter drives the rig over MAVLink 2 and the
platform generator drives the Stewart platform's controller (docs/rig-interface.md); without a
`rig` endpoint the runner first starts `hil rig-emulator` on two free loopback UDP ports (rig and
platform links) and waits for its ready line, and stops it after the services.
"""
from __future__ import annotations

import json
import queue
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from hil.messages import codec
from hil.messages.heave_hil_pb2 import (
    ArmReply,
    ArmRequest,
    Event,
    Health,
    SessionStart,
    Tick,
)
from hil.recording.session_file import RecordingError
from hil.review import metrics as metrics_mod
from hil.review.series import load_session
from hil.review.verdict import Verdict
from hil.review.verdict import of_recording as verdict_of_recording
from hil.scenario.build import build
from hil.scenario.events import split_planned_kills
from hil.scenario.schema import load_scenario
from hil.session import orderly_end
from hil.session.lockstep import PHASE_ABORTED, PHASE_DONE, PHASE_START
from hil.session.processes import (
    LOOP_LINKS,
    READY_TIMEOUT_S,
    STOP_TIMEOUT_S,
    Child,
    SessionFailed,
    default_loop_link,
    free_loopback_port,
    hardware_args,
    peer_args,
    rt_args,
    rt_router,
    say_line,
    session_services,
    spawn,
    start_emulator,
    stop_all,
)
from hil.session.rt_lease import RealTimeLease
from hil.sim.session import period_of
from hil.transport import keys
from hil.transport.config import ZenohEndpoints
from hil.transport.node import Node
from hil.transport.router import RouterProcess

PREPARE_LIMIT_S = 600.0  # and none may take longer than this to become ready, progress or not
PREPARING_SAY_EVERY_S = 5.0
RECORDER_TIMEOUT_S = 5.0
START_LEAD_S = 0.25  # real-time: session time 0 is this long after the runner sends SessionStart
ARM_AFTER_S = 0.1  # real-time: `hil run` arms the adapter this long after session time 0
BACKENDS = ("sim", "mavlink")


@dataclass
class RunOutcome:
    ok: bool
    failures: list[str]
    ticks_done: int
    ticks_total: int
    wall_s: float
    ticks_per_s: float
    path: Path
    metrics: dict | None
    events: list[tuple[str, str, str]]  # (source, kind, detail)
    exit_codes: dict[str, int | None]
    expected: list[str] = field(default_factory=list)  # what a scenario's kill events caused, as planned
    verdict: Verdict | None = None  # how the adapter spent the session (None: no recording to judge)


def run_session(scenario: str, overrides: list[str], *, mode: str = "lockstep", out: Path | None = None,
                tick_timeout_s: float = 2.0, run_timeout_s: float | None = None, verbose: bool = True,
                rt_priority: bool = False, arm: bool = True, listen: str = "tcp/127.0.0.1:0",
                loop_link: str | None = None, viewer: str | None = None, backend: str = "sim",
                rig: str | None = None, platform_rig: str | None = None,
                signing_key: str | None = None, max_clock_offset_ns: int | None = None,
                foxglove: FoxgloveServe | None = None, rt_wait_s: float = 0.0) -> RunOutcome:
    """Run one session as processes; loop_link: how the services are linked (see LOOP_LINKS; None: the
    mode's default_loop_link); real time with rt_priority first takes the host's real-time lease
    (hil.session.rt_lease), waiting up to rt_wait_s for another session to end (HostBusy if it does not);
    backend "mavlink": the rig at `rig` (and the platform controller at `platform_rig`) over MAVLink,
    or a rig emulator started here when `rig` is None."""
    loop_link = default_loop_link(mode) if loop_link is None else loop_link
    if loop_link not in LOOP_LINKS:
        raise ValueError(f"loop_link {loop_link!r}: expected one of {', '.join(LOOP_LINKS)}")
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if backend == "mavlink":
        from hil.safety.hardware import check_time_mode

        check_time_mode(mode)  # a HardwareTimeModeError saying why lockstep cannot drive hardware
    loaded = load_scenario(scenario, overrides)
    setup = build(loaded)
    sc = setup.scenario
    session = sc.recording.session
    out = Path(out or f"out/{sc.name}-{mode}.mcap")
    out.parent.mkdir(parents=True, exist_ok=True)
    n = int(round(sc.duration_s / setup.control_dt_s))
    say = say_line if verbose else (lambda _line: None)
    failures: list[str] = []
    events: list[tuple[str, str, str]] = []
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    children: dict[str, Child] = {}
    ticks_done, wall_s = 0, 0.0
    emulator: Child | None = None  # hil rig-emulator, when the MAVLink backend has no rig of its own
    lease = RealTimeLease(session)
    if mode == "real-time" and rt_priority:
        lease.acquire(rt_wait_s, say)
        say(f"real-time lease: {lease.path}")
    router = RouterProcess([listen], stop_timeout_s=STOP_TIMEOUT_S)
    try:
        endpoint = router.start()[0]
    except BaseException:
        lease.release()
        raise
    say(f"router {endpoint} pid={router.process.pid}")
    if mode == "real-time":
        said = rt_router(router.process.pid) if rt_priority else ""
        if rt_priority:
            say(f"router real-time scheduling: {said}")
        if not rt_priority or "refused" in said:
            say(f"real-time scheduling {'off (--no-rt-priority)' if not rt_priority else 'refused by the OS'}: the "
                "loop shares the CPUs with every other job, and a busy host can delay a command past the adapter's "
                "3-period deadman (SAFE); run as root or with CAP_SYS_NICE for SCHED_FIFO and CPU pinning")
    say(f"session {session}")
    node: Node | None = None
    viewer_proc = None  # --viewer: hil.playback.live_viewer in its own process (never on the loop's path)
    foxglove_proc = None  # --foxglove-port: hil.playback.foxglove_bridge, its own process too
    try:
        if backend == "mavlink" and rig is None:
            emulator, rig, platform_rig = start_emulator(scenario, overrides, signing_key, rt_priority, say)
        if viewer is not None:
            viewer_proc = _start_viewer(session, endpoint, viewer, scenario, overrides, say)
        if foxglove is not None:
            foxglove_proc = _start_foxglove(session, endpoint, foxglove, scenario, overrides, say)
        node, tick_pub = open_runner_node(session, ZenohEndpoints(mode="client", connect=(endpoint,)), mode, inbox, say)
        ready: set[str] = set()

        common = ["--session", session, "--connect", endpoint, "--mode", "client", "--time-mode", mode,
                  "--scenario", scenario, "--tick-timeout-s", str(tick_timeout_s)]
        for item in overrides:
            common += ["--set", item]
        services = session_services(setup.target is not None)  # ship to ship: the target's generator too
        peer_endpoints = {name: f"tcp/127.0.0.1:{free_loopback_port()}" for name in services} if loop_link != "router" else {}
        order = list(services.items())
        if loop_link == "peer":  # the plant listens before the controller connects to it
            order.sort(key=lambda item: item[0] == "controller")
        started: list[str] = []
        for name, module in order:
            argv = [sys.executable, "-m", module, *common] + (["--out", str(out)] if name == "recorder" else [])
            if rt_priority and mode == "real-time":
                argv += rt_args(name)
            argv += peer_args(loop_link, name, peer_endpoints, started)
            argv += hardware_args(backend, name, rig, platform_rig, signing_key)
            started.append(name)
            child = children[name] = spawn(name, argv, inbox)
            say(f"started {name} pid={child.process.pid}")

        def check_children() -> None:
            if router.process.poll() is not None:  # no transport left: no adapter's tick can end the run
                raise SessionFailed(f"router exited with {router.process.returncode}: the session's transport is "
                                    "gone; every service stopped, the recording ends where the router did")
            for c in [*children.values(), *([emulator] if emulator is not None else [])]:
                code = c.process.poll()
                if code is not None and not c.stopping:
                    c.stopping = True
                    why = f"{c.name} exited with {code}: " + " | ".join(list(c.stderr_tail)[-3:])
                    if c.name == "recorder" and running:  # the file ends here: recording.on_failure decides
                        detail = f"{why.rstrip(': ')}; the file ends at its last flush (`hil recover` rewrites it whole)"
                        inbox.put(("event", ("recorder", "recording_failed", detail)))
                        continue
                    failures.append(why)
                    if c.name == "plant":  # the adapter ends every run: without it there is nothing to wait for
                        raise SessionFailed(failures.pop())

        running = False  # from the run's start, a recorder's exit is a recording failure (drive_run's policy)
        wait_until_ready(inbox, set(services), ready, events, failures, check_children, say=say)
        say("all services ready")
        if foxglove_proc is not None and foxglove.wait_s > 0:
            _wait_for_foxglove_client(foxglove_proc, foxglove.wait_s, say)
        running = True
        events_before_run = len(events)

        ticks_done, wall_s = drive_run(node, tick_pub, inbox, mode=mode, n=n, dt_s=setup.control_dt_s, arm=arm,
                                       tick_timeout_s=tick_timeout_s, run_timeout_s=run_timeout_s,
                                       failures=failures, events=events, check=check_children, say=say,
                                       expected_loss=lambda item: item == "recorder" or children[item].stopping,
                                       clock_services=list(services), max_clock_offset_ns=max_clock_offset_ns,
                                       on_recording_failure=sc.recording.on_failure)
        say(f"finished: {ticks_done}/{n} ticks in {wall_s:.2f} s ({ticks_done / wall_s if wall_s else 0:.0f} ticks/s)")
        if not recording_failed(failures):  # else the file ended early: nothing more to wait for
            wait_for_recorder(node, session, ticks_done, failures, events, inbox, events_before_run, mode, backend)
    except SessionFailed as exc:
        if str(exc) not in failures:
            failures.append(str(exc))
    finally:
        exit_codes = stop_all(children, say)
        if viewer_proc is not None:
            viewer_proc.stop()
            say(f"viewer: {viewer_proc.summary}")
        if foxglove_proc is not None:
            foxglove_proc.stop()
            say(f"foxglove: {foxglove_proc.summary}")
        if node is not None:
            node.close()
        router.stop()
        if emulator is not None:  # after the adapter: it disarms the rig on its way out
            exit_codes["rig-emulator"] = stop_all({"rig-emulator": emulator}, say, ["rig-emulator"])["rig-emulator"]
            children["rig-emulator"] = emulator
        lease.release()  # every process of the session has ended
    for name, code in exit_codes.items():
        if code not in (0, None) and not any(f.startswith(name) or f"{name} exited" in f for f in failures):
            failures.append(f"{name} exited with {code}: " + " | ".join(list(children[name].stderr_tail)[-3:]))
    metrics = None
    if out.exists() and exit_codes.get("recorder") == 0:
        try:
            series, scenario_rec, _, _ = load_session(out)
            metrics = metrics_mod.compute(series, scenario_rec, period_of(setup))
        except metrics_mod.NoSamplesError as exc:  # e.g. stopped before the first tick: say so, keep the file
            failures.append(f"no metrics: {exc}")
        except RecordingError as exc:  # a real rig sends no RIG_TRUTH: no plant/state to judge
            if backend == "sim":
                raise
            say(f"no metrics: {exc}")
    verdict = None
    if out.exists() and exit_codes.get("recorder") == 0:  # did the session do its job? (hil.review.verdict)
        verdict = verdict_of_recording(out, session, sc, armed_expected=arm)
        failures.extend(verdict.failures)
    failures, expected = split_planned_kills(loaded, failures, ticks_done, setup.control_dt_s)
    return RunOutcome(not failures, failures, ticks_done, n, wall_s, ticks_done / wall_s if wall_s else 0.0, out,
                      metrics, events, exit_codes, expected, verdict)


def open_runner_node(session: str, endpoints: ZenohEndpoints, mode: str, inbox, say) -> tuple[Node, object]:
    """The runner's node: readiness tokens, events, ticks into `inbox`; the plant's progress printed.

    Returns the node and the lockstep tick publisher (keep it: Zenoh undeclares a dropped publisher).
    """
    node = Node(session, "runner", endpoints, time_mode=mode).open()
    node.liveliness_watch(f"{keys.session_prefix(session)}/@ready",
                          lambda k: inbox.put(("ready", keys.service_of_liveliness_key(k))),
                          lambda k: inbox.put(("gone", keys.service_of_liveliness_key(k))))

    def on_event(r) -> None:
        try:
            ev = codec.message_in(r.payload, "events", Event)
        except codec.BadInput as exc:  # not an event of the session's services: refused, never shown as one
            inbox.put(("refused", f"events: {exc}"))
            return
        inbox.put(("event", (ev.source, ev.kind, ev.detail)))

    def on_tick(r) -> None:
        try:
            inbox.put(("tick", codec.message_in(r.payload, "lockstep/tick", Tick)))
        except codec.BadInput as exc:  # another stream's message, or bytes of none: never the session's end
            inbox.put(("refused", f"lockstep/tick: {exc}"))  # said once, counted (drive_run)

    said_t = [None]  # the session time of the last progress line: a plant that stands still says it once

    def on_health(r) -> None:
        try:
            h = codec.message_in(r.payload, "plant/health", Health)
        except codec.BadInput:  # progress lines are a courtesy: a bad one is just not shown
            return
        if h.service == "plant" and h.header.t != said_t[0]:
            said_t[0] = h.header.t
            say(f"progress t={h.header.t:.3f}")

    node.subscribe(keys.events_key(session), on_event)
    node.subscribe(node.key("tick", "lockstep"), on_tick)
    node.subscribe(node.key("health", "plant"), on_health)
    return node, node.publisher(node.key("tick", "lockstep"))


def wait_until_ready(inbox, expected: set[str], ready: set[str], events: list, failures: list[str], check,
                     timeout_s: float = READY_TIMEOUT_S, say=None, clock=time.monotonic) -> None:
    """Until every service of `expected` is in `ready` (filled from the inbox); SessionFailed otherwise.

    A service fails to become ready only on a stall: `timeout_s` without being ready and without a
    heartbeat of progress (("preparing", (service, what)) in the inbox: hil.session.heartbeat), or PREPARE_LIMIT_S
    in all. check(): appends to `failures` when a participant is gone (a process exited, an agent said so).
    """
    start = clock()
    progress_at = dict.fromkeys(expected, start)
    doing: dict[str, str] = {}
    said_at: dict[str, float] = {}
    while not expected <= ready and not failures:
        check()
        try:
            kind, item = inbox.get(timeout=0.2)
        except queue.Empty:
            kind, item = None, None
        now = clock()
        if kind == "ready":
            ready.add(item)
        elif kind == "event":
            events.append(item)
        elif kind == "preparing":
            service, what = item
            progress_at[service], doing[service] = now, what
            if say is not None and now - said_at.get(service, -1e9) >= PREPARING_SAY_EVERY_S:
                said_at[service] = now
                say(f"{service}: {what}")
        for service in sorted(expected - ready):
            stalled = now - progress_at.get(service, start) > timeout_s
            if stalled or now - start > PREPARE_LIMIT_S:
                what = f" (last seen {doing[service]})" if service in doing else ""
                limit = (f"{timeout_s:g} s without progress" if stalled else f"{PREPARE_LIMIT_S:g} s")
                failures.append(f"not ready within {limit}: {service}{what}")
                break
    if failures:
        raise SessionFailed("; ".join(failures))


CLOCK_PINGS = 8  # per service before a real-time start; the smallest round trip is kept
CLOCK_PING_TIMEOUT_S = 1.0


def check_session_clocks(node: Node, services, max_offset_ns: int, say) -> None:
    """Real-time: every service's clock agrees with the runner's within `max_offset_ns`, or SessionFailed.

    t0_ns is chosen on the runner's clock and every service schedules its periods from it on its
    own clock, so a disagreement shifts that service's loop by as much (docs/recording-sync.md).
    """
    from hil.transport.clock_sync import best_of, clock_problems

    estimates = {}
    for service in sorted(services):
        exchanges, reply = node.clock_exchanges(service, samples=CLOCK_PINGS, timeout_s=CLOCK_PING_TIMEOUT_S)
        est = estimates[service] = best_of(exchanges)
        if est is not None:
            host = reply.host if reply is not None else "?"
            say(f"clock {service}@{host}: {est.offset_ns / 1e6:+.3f} ms (± {est.uncertainty_ns / 1e6:.3f} ms)")
    problems = clock_problems(estimates, max_offset_ns)
    if problems:
        raise SessionFailed(f"real-time session not started: clocks disagree ({'; '.join(problems)}); session time 0 "
                            f"is taken on the runner's clock, so keep the hosts on NTP or PTP "
                            f"(or raise max_clock_offset_ms, knowing the loops then run that far apart)")


def drive_run(node: Node, tick_pub, inbox, *, mode: str, n: int, dt_s: float, arm: bool, tick_timeout_s: float,
              run_timeout_s: float | None, failures: list[str], events: list, check, say,
              expected_loss, clock_services=(), max_clock_offset_ns: int | None = None,
              on_recording_failure: str = "stop") -> tuple[int, float]:
    """Arm, start the session clock, and wait for the adapter's done/aborted tick: (ticks done, wall s).

    expected_loss(service): True when a readiness token going away is no news (a stop under way).
    A token that comes back (a reconnected link) is reported as ready again; nothing re-arms.
    Real-time: before t0 is chosen the clocks of `clock_services` are checked against the runner's
    (`check_session_clocks`; limit `max_clock_offset_ns`, default a quarter of `dt_s`).
    The recorder's recording_failed: a failure of the session; on_recording_failure "stop" ends the run in
    order (hil.session.orderly_end: real time, the platform ramps to neutral with the adapter armed, then
    the adapter is disarmed; lockstep, disarmed at the current tick; never SAFE), "continue" runs on to the end.
    """
    ticks_done, wall_s = 0, 0.0
    t0_ns: int | None = None  # real time: session time 0 on the runner's clock

    def this_run_end(tick: Tick) -> bool:  # the adapter's done/aborted tick of this run (not a stray one)
        return tick.phase in (PHASE_DONE, PHASE_ABORTED) and tick.ticks_total == n and tick.tick <= n

    if mode == "real-time" and clock_services:
        from hil.transport.clock_sync import default_max_offset_ns

        limit_ns = max_clock_offset_ns if max_clock_offset_ns is not None else default_max_offset_ns(dt_s)
        check_session_clocks(node, clock_services, limit_ns, say)
    if mode == "lockstep":
        _arm(node, arm, say)

    expected_end = n * dt_s if mode == "real-time" else 0.0
    limit = run_timeout_s if run_timeout_s is not None else max(60.0, 5.0 + expected_end * 2 + n * 0.01)
    start_wall = time.perf_counter()
    if mode == "real-time":  # one session time for every service: wall time since t0
        t0_ns = time.time_ns() + int(START_LEAD_S * 1e9)
        start_pub = node.publisher(node.key("start", "runner"))
        start_pub.put(SessionStart(header={"t": 0.0, "seq": 0, "boot": "runner", "publish_time_ns": time.time_ns(),
                                           "stream": "runner/start"},
                                   t0_ns=t0_ns, periods_total=n, mode=mode).SerializeToString())
        say(f"session start t0_ns={t0_ns}")
        # Arm a running loop, as an operator would: start-up transients of the first periods
        # (first routes, first callbacks) happen disarmed, with the valves neutral.
        threading.Event().wait(max(0.0, (t0_ns - time.time_ns()) / 1e9 + ARM_AFTER_S))
        _arm(node, arm, say)
    if mode == "lockstep":
        tick_pub.put(Tick(header={"t": 0.0, "seq": 0, "boot": "runner", "publish_time_ns": time.time_ns(),
                                  "stream": "lockstep/tick"},
                          tick=0, ticks_total=n, phase=PHASE_START).SerializeToString())
    say(f"running {n} ticks ({mode})")
    deadline = time.monotonic() + limit
    grace_until = None  # after a failure: time for the adapter to go SAFE and end the run itself
    deferred: list[str] = []  # failures that do not end the run (a recording failure under "continue")
    refused = 0  # messages on the runner's inputs (events, lockstep/tick) that were not what the key carries
    finished = False
    while not finished:
        check()
        if failures and grace_until is None:
            grace_until = time.monotonic() + 3.0 * tick_timeout_s + 1.0
        if grace_until is not None and time.monotonic() > grace_until:
            break
        try:
            kind, item = inbox.get(timeout=0.2)
        except queue.Empty:
            if time.monotonic() > deadline:
                failures.append(f"run not finished within {limit:.0f} s")
                break
            continue
        if kind == "event":
            events.append(item)
            if item[1] == "lockstep_timeout":
                failures.append(f"lockstep timeout alarm from {item[0]}: {item[2]}")
            elif item[1] == "recording_failed":
                if on_recording_failure == "stop":  # an unrecorded test is no result: end it in order
                    say(f"recording failed: {item[2]}; ending the session in order (recording.on_failure = \"stop\")")
                    watch = orderly_end.Watch(inbox, events, failures, check, this_run_end)
                    orderly_end.end_in_order(node, watch, mode=mode, t0_ns=t0_ns, dt_s=dt_s, say=say)
                    failures.append(f"recording failed: {item[2]}")
                    if watch.run_end is not None:  # the run ended while it was being ended
                        ticks_done = watch.run_end.tick
                        if watch.run_end.phase == PHASE_ABORTED:
                            failures.append(f"run aborted at tick {watch.run_end.tick}: {watch.run_end.detail}")
                    wall_s = time.perf_counter() - start_wall
                    break
                deferred.append(f"recording failed: {item[2]}")  # fails the session, but does not end it
                say(f"recording failed: {item[2]}; running on unrecorded (recording.on_failure = \"continue\")")
        elif kind == "tick" and item.phase in (PHASE_DONE, PHASE_ABORTED) and not this_run_end(item):
            # not this run's end: said, and ignored
            say(f"ignored a {item.phase} tick that is not this run's: tick {item.tick} of {item.ticks_total}")
        elif kind == "refused":
            refused += 1
            if refused == 1:  # a flood is said once and counted
                say(f"refused {item} (further ones counted)")
        elif kind == "tick" and this_run_end(item):
            wall_s = time.perf_counter() - start_wall
            ticks_done = item.tick
            finished = True
            if item.phase == PHASE_ABORTED:
                failures.append(f"run aborted at tick {item.tick}: {item.detail}")
        elif kind == "gone" and not expected_loss(item):
            say(f"{item} readiness token gone")
        elif kind == "ready":
            say(f"{item} ready again")
    if not wall_s:
        wall_s = time.perf_counter() - start_wall
    failures.extend(deferred)
    if refused > 1:
        say(f"refused {refused} messages on the runner's inputs (events, lockstep/tick) in all")
    return ticks_done, wall_s


def _start_viewer(session: str, endpoint: str, viewer: str, scenario: str, overrides: list[str], say):
    """--viewer [SINK]: the live viewer subscribed before any service starts ("" : the default viewer URL)."""
    from hil.playback.live_viewer import ViewerProcess

    try:
        proc = ViewerProcess(session, endpoint, viewer or None, scenario, overrides).start()
    except RuntimeError as exc:
        raise SessionFailed(str(exc)) from exc
    say(f"started viewer pid={proc.process.pid} -> {viewer or 'the default viewer URL'}")
    return proc


@dataclass(frozen=True)
class FoxgloveServe:
    """`hil run --foxglove-port`: where the Foxglove bridge serves, and how long the run waits for a client."""

    port: int = 8765  # 0: any free port (the bridge says which)
    host: str = "127.0.0.1"  # loopback unless asked: the protocol has no login
    wait_s: float = 0.0  # > 0: before the first tick, wait up to this for a client to subscribe


def _start_foxglove(session: str, endpoint: str, serve: FoxgloveServe, scenario: str, overrides: list[str], say):
    """The Foxglove bridge, serving before any service starts (clients may connect at any time)."""
    from hil.playback.foxglove_bridge import bridge_process

    try:
        proc = bridge_process(session, endpoint, scenario, overrides, host=serve.host, port=serve.port).start()
    except RuntimeError as exc:
        raise SessionFailed(str(exc)) from exc
    say(f"started Foxglove bridge pid={proc.process.pid}: {proc.ready_detail}")
    return proc


def _wait_for_foxglove_client(proc, wait_s: float, say) -> None:
    """--foxglove-wait-s: the first tick waits for a client's subscription, so it sees the session from its start."""
    say(f"waiting up to {wait_s:g} s for a Foxglove client to subscribe ({proc.ready_detail})")
    if proc.subscribed.wait(wait_s):
        say("a Foxglove client subscribed")
    else:
        say(f"no Foxglove client subscribed within {wait_s:g} s: running without one")


def _arm(node: Node, arm: bool, say) -> None:
    """The operator's arm: refused until the adapter has seen the controller's token."""
    deadline = time.monotonic() + 5.0
    while arm:
        reply = None
        for r in node.session.get(node.key("arm", "plant"),
                                  payload=ArmRequest(action="arm", note="hil run").SerializeToString(), timeout=2.0):
            if r.ok is not None:
                reply = ArmReply.FromString(r.ok.payload.to_bytes())
        if reply is not None and reply.accepted:
            break
        if time.monotonic() > deadline:
            raise SessionFailed(f"plant refused to arm: {reply.detail if reply else 'no reply'}")
        threading.Event().wait(0.02)  # retry back-off while the adapter learns of the controller
    say("armed" if arm else "not armed: valves stay neutral until `hil arm`")


def recording_failed(failures: list[str]) -> bool:
    return any(f.startswith("recording failed: ") for f in failures)


def wait_for_recorder(node: Node, session: str, ticks_done: int, failures: list[str], events: list, inbox,
                       events_before_run: int, mode: str = "lockstep", backend: str = "sim") -> None:
    """Until the recorder holds plant/state and controller/* up to the last tick (and every event seen)."""
    last = ticks_done - 1
    wanted = {keys.topic(session, "plant/state"): last, keys.topic(session, "controller/command"): last,
              keys.topic(session, "controller/status"): last}
    if mode == "real-time":  # commands may be missed there; plant/state k-1 goes out in period k
        wanted = {keys.topic(session, "plant/state"): ticks_done - 2}
    if backend == "mavlink":  # every rig sample is a measurement; plant/state only if the rig sends its truth
        wanted = {keys.topic(session, "plant/measurement"): ticks_done - 1}
    deadline = time.monotonic() + RECORDER_TIMEOUT_S
    while time.monotonic() < deadline:
        while True:
            try:
                kind, item = inbox.get_nowait()
            except queue.Empty:
                break
            if kind == "event":
                events.append(item)
        progress = None
        for r in node.session.get(node.key("progress", "recorder"), timeout=1.0):
            if r.ok is not None:
                progress = json.loads(r.ok.payload.to_bytes())
        if progress is not None:
            topics = progress["topics"]
            counts = topics.get(keys.topic(session, "events"), [0, -1])[0]
            if all(topics.get(tp, [0, -1])[1] >= seq for tp, seq in wanted.items()) and counts >= len(events) - events_before_run:
                return
    failures.append(f"recorder did not see the last tick ({last}) within {RECORDER_TIMEOUT_S} s")


def print_outcome(outcome: RunOutcome, prog: str = "hil run") -> None:
    if outcome.metrics is not None:
        print(metrics_mod.format_table(outcome.metrics))
    for source, kind, detail in outcome.events:
        if kind not in ("service_started", "service_stopped", "armed"):
            print(f"event {source} {kind}: {detail}")
    if outcome.verdict is not None:
        print(f"{prog}: {outcome.verdict.summary}")
    for note in outcome.expected:
        print(f"{prog}: as planned: {note}")
    for failure in outcome.failures:
        print(f"{prog}: FAILED: {failure}", file=sys.stderr)
