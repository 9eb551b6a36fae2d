"""Process supervision for a session on this machine: the services' processes, their flags, their stop.

What `hil run` (hil.session.run) starts and how: which module is which service (SERVICES), how they are
linked (LOOP_LINKS, peer_args), real-time scheduling and CPU placement (rt_args, rt_router), the MAVLink
backend's flags and the rig emulator (hardware_args, start_emulator), free loopback ports, and the stop
(SIGTERM, then SIGKILL after STOP_TIMEOUT_S). A Child keeps a service's stderr tail to explain a failure
and notes its heartbeats of progress (hil.session.heartbeat) apart from it.
"""
from __future__ import annotations

import faulthandler
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from hil.session.heartbeat import heartbeat_of
from hil.session.scheduling import EMULATOR_PRIORITY, FEED_PRIORITY, default_cpus, rt_flags

# How the services reach each other: "router" (all clients of it), "peer" (plant and controller
# also linked directly, peer to peer: the lowest-latency path for the loop) or "mesh" (every
# service a peer of every other); the runner is a client of the router in all three (peer_args).
LOOP_LINKS = ("router", "peer", "mesh")


def default_loop_link(mode: str) -> str:
    """Real time links plant and controller directly: the measurement -> command exchange is then one
    round trip between two processes, not two through the router (200 Hz, 20 s: latency p50 477 ->
    336 us, p99 1348 -> 497 us; 500 Hz: missed deadlines 0.38 % -> 0.08 %; docs/realtime.md). Lockstep
    keeps the router, where it is as fast (docs/lockstep.md) and one link serves everything."""
    return "peer" if mode == "real-time" else "router"
SERVICES = {  # service name -> module
    "recorder": "services.recorder",
    "platform": "services.platform_generator",
    "controller": "services.controller",
    "plant": "services.plant_adapter",
}
# Ship to ship ([target]): the second platform's generator, a service of its own.
TARGET_SERVICE = ("target", "services.target_generator")


def session_services(has_target: bool) -> dict[str, str]:
    """The services of a session, name -> module: SERVICES, and the target's generator for ship to ship."""
    return {**SERVICES, TARGET_SERVICE[0]: TARGET_SERVICE[1]} if has_target else dict(SERVICES)


# Stopped in this order: the motion first, then the loop, the recorder last (it keeps the evidence).
STOP_ORDER: tuple[str, ...] = ("platform", "target", "controller", "plant", "recorder")
READY_TIMEOUT_S = 30.0  # a service neither ready nor showing progress for this long has stalled
# A clean stop of a loaded 2-core host can take seconds; a hang is still killed. 6 s was overrun twice
# in CI in the all-peer lockstep layout (the recorder once, the plant once; not reproduced locally).
STOP_TIMEOUT_S = 10.0


class SessionFailed(RuntimeError):
    pass


@dataclass
class Child:
    name: str
    process: subprocess.Popen
    stderr_tail: deque = field(default_factory=lambda: deque(maxlen=30))
    stopping: bool = False
    inbox: queue.SimpleQueue | None = None  # gets ("preparing", (name, what)) per heartbeat line (hil.session.heartbeat)
    progress_at: float = field(default_factory=time.monotonic)  # its start or its last heartbeat
    stacks: list[str] | None = None  # while not None, every stderr line goes here too (dump_stacks)
    stacks_grew: threading.Event = field(default_factory=threading.Event)  # set on each line added to stacks

    def pump(self) -> None:
        for line in self.process.stderr:
            line = line.rstrip("\n")
            if self.stacks is not None:  # a stack dump: shown apart, never in the tail that explains a failure
                self.stacks.append(line)
                self.stacks_grew.set()
                continue
            beat = heartbeat_of(line)
            if beat is not None:
                self.progress_at = time.monotonic()
                if self.inbox is not None:
                    self.inbox.put(("preparing", (self.name, beat[1])))
                continue  # progress, not an error: kept out of the tail that explains a failure
            self.stderr_tail.append(line)


_SAY_LOCK = threading.Lock()


def say_line(line: str) -> None:
    """One line, whole: Zenoh callbacks (progress) and the main thread (clock checks) both say things,
    and print() writes the text and its newline apart, so two lines could share one."""
    with _SAY_LOCK:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()


def rt_args(name: str) -> list[str]:
    """--rt-priority on this host: hil.session.scheduling's rule with this process's CPUs."""
    return rt_flags(name, cpus=default_cpus(name, os.sched_getaffinity(0)))


def rt_router(pid: int) -> str:
    """SCHED_FIFO for every thread of the router process, a notch below the loop: it carries the platform's
    states (half a period ahead), the recorder's copies and the operator's queries, but with the loop
    peer-linked (hil run's real-time default) not the measurement -> command exchange."""
    return fifo_all_threads(pid, FEED_PRIORITY)


def fifo_all_threads(pid: int, priority: int) -> str:
    """SCHED_FIFO `priority` for every thread of process `pid`; what was done, in words."""
    done, refused = 0, ""
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            os.sched_setscheduler(int(task.name), os.SCHED_FIFO, os.sched_param(priority))
            done += 1
        except OSError as exc:
            refused = str(exc)
    return f"SCHED_FIFO {priority} on {done} threads" + (f"; refused: {refused}" if refused else "")


def spawn(name: str, argv: list[str], inbox: queue.SimpleQueue | None = None) -> Child:
    """A service's process, in a session of its own (the runner's terminal signals do not reach it: the
    runner stops it), its stderr pumped into the Child."""
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    child = Child(name, proc, inbox=inbox)
    threading.Thread(target=child.pump, daemon=True).start()
    return child


EMULATOR_READY_PREFIX = "ready rig-emulator"


def start_emulator(scenario: str, overrides: list[str], signing_key: str | None, rt_priority: bool,
                    say) -> tuple[Child, str, str]:
    """`hil rig-emulator` on two free loopback UDP ports (rig, platform), once it prints its ready line."""
    rig, platform = f"udp:127.0.0.1:{free_udp_port()}", f"udp:127.0.0.1:{free_udp_port()}"
    argv = [sys.executable, "-m", "services.rig_emulator", "--listen", rig, "--platform-listen", platform,
            "--scenario", scenario]
    for item in overrides:
        argv += ["--set", item]
    if signing_key:
        argv += ["--signing-key", signing_key]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    child = Child("rig-emulator", proc)
    threading.Thread(target=child.pump, daemon=True).start()
    lines: queue.SimpleQueue = queue.SimpleQueue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout] + [lines.put(None)], daemon=True).start()
    while True:
        try:
            line = lines.get(timeout=0.2)
        except queue.Empty:
            if time.monotonic() - child.progress_at < READY_TIMEOUT_S:  # still starting, or compiling (hil.session.heartbeat)
                continue
            line = None
        if line is not None and line.startswith(EMULATOR_READY_PREFIX):
            break
        if line is None:
            stop_all({"rig-emulator": child}, say, ["rig-emulator"])
            why = " | ".join(list(child.stderr_tail)[-3:]) or f"not ready within {READY_TIMEOUT_S:.0f} s without progress"
            raise SessionFailed(f"rig-emulator did not start: {why}")
    say(f"started rig-emulator pid={proc.pid} rig {rig} platform {platform}")
    if rt_priority:
        say(f"rig-emulator real-time scheduling: {rt_emulator(proc.pid)}")
    return child, rig, platform


def rt_emulator(pid: int) -> str:
    """--rt-priority: the emulator stands in for the rig's own hardware, so it gets the plant adapter's CPU (the
    controller's stays its own, as rt_args arranges) one notch below the loop, for every thread: the adapter's
    receive of a measurement preempts the emulator's plant integration and its MAVLink sends instead of
    waiting for them."""
    cpu = sorted(os.sched_getaffinity(0))[-1]
    refused = ""
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            os.sched_setaffinity(int(task.name), {cpu})
        except OSError as exc:
            refused = f"; CPU pinning refused: {exc}"
    return f"{fifo_all_threads(pid, EMULATOR_PRIORITY)}, CPU {cpu}{refused}"


def hardware_args(backend: str, name: str, rig: str | None, platform_rig: str | None,
                   signing_key: str | None) -> list[str]:
    """The MAVLink backend's flags: the adapter drives the rig, the generator the platform's controller."""
    if backend != "mavlink":
        return []
    key = ["--signing-key", signing_key] if signing_key else []
    if name == "plant":
        return ["--backend", "mavlink", "--rig", rig, *key]
    if name == "platform" and platform_rig:
        return ["--platform-rig", platform_rig, *key]
    return []


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def free_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def peer_args(loop_link: str, name: str, endpoints: dict[str, str], started: list[str]) -> list[str]:
    """The Zenoh flags of one service beyond "client of the router" (see LOOP_LINKS).

    "peer": plant and controller are peers of the router and of each other: measurement and
    command travel one direct hop instead of two through the router, which still carries
    everything to the platform, the recorder and the runner. "mesh": every service is a peer,
    listening on its own endpoint and connected to the router and to each service started
    before it. Peers attached to one router do not relay each other's samples through it, so
    nothing arrives twice, and service-to-service traffic never crosses the router.
    """
    if loop_link == "peer" and name in ("plant", "controller"):
        if name == "plant":
            return ["--mode", "peer", "--listen", endpoints[name]]
        return ["--mode", "peer", "--connect", endpoints["plant"]]
    if loop_link == "mesh":
        flags = ["--mode", "peer", "--listen", endpoints[name]]
        for other in started:
            flags += ["--connect", endpoints[other]]
        return flags
    return []


STACKS_SIGNAL = signal.SIGUSR1  # a process that answers stack requests dumps every thread's stack on it
STACKS_WAIT_S = 1.0  # for the dump's first line
STACKS_QUIET_S = 0.2  # and no further line for this long: the dump is whole
STACKS_LIMIT_S = 3.0  # at most


def answer_stack_requests() -> None:
    """From now on this process prints every thread's stack on stderr at STACKS_SIGNAL (dump_stacks asks for
    them), from faulthandler's own signal handler: whatever its main thread is doing."""
    faulthandler.register(STACKS_SIGNAL, file=sys.stderr, all_threads=True)


def catches(pid: int, signum: int) -> bool:
    """Whether process `pid` has a handler for `signum` (its SigCgt mask in /proc)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (signum - 1) & 1)
    except (OSError, ValueError, IndexError):
        pass
    return False


def dump_stacks(c: Child) -> list[str]:
    """Where a service that outlived its stop is stuck: its threads' stacks (faulthandler prints them
    from its signal handler, whatever its main thread is doing), as the pump thread reads them."""
    if not catches(c.process.pid, STACKS_SIGNAL):  # its default action would kill it, saying nothing
        return []
    c.stacks_grew.clear()
    c.stacks = []
    try:
        os.kill(c.process.pid, STACKS_SIGNAL)
    except ProcessLookupError:
        return []
    wait_s, give_up = STACKS_WAIT_S, time.monotonic() + STACKS_LIMIT_S  # a service that never stops talking
    while c.stacks_grew.wait(wait_s) and time.monotonic() < give_up:
        c.stacks_grew.clear()
        wait_s = STACKS_QUIET_S
    stacks, c.stacks = c.stacks, None
    return [line for line in stacks if line.strip()]


def stop_all(children: dict[str, Child], say, order: list[str] | None = None) -> dict[str, int | None]:
    """Stop the services in `order` (default STOP_ORDER), all but the last in parallel, then the last (the
    recorder) once they are gone, so that their last events (service_stopped) are in its file."""
    order = [n for n in (order or STOP_ORDER) if n in children]
    if len(order) > 1 and order[-1] == "recorder":
        codes = _stop_together(children, order[:-1], say)
        codes.update(_stop_together(children, order[-1:], say))
        return codes
    return _stop_together(children, order, say)


def _stop_together(children: dict[str, Child], order: list[str], say) -> dict[str, int | None]:
    for name in order:
        c = children[name]
        if c.process.poll() is None:
            c.stopping = True
            c.process.terminate()
            try:
                os.kill(c.process.pid, signal.SIGCONT)  # a SIGSTOPped service handles its SIGTERM too
            except ProcessLookupError:
                pass
    codes: dict[str, int | None] = {}
    for name in order:
        c = children[name]
        try:
            codes[name] = c.process.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            stacks = dump_stacks(c)
            c.process.kill()
            codes[name] = c.process.wait()
            say(f"{name} killed after {STOP_TIMEOUT_S} s" + ("; its threads then:" if stacks else ""))
            for line in stacks:
                say(f"  {line}")
        stuck = [line for line in list(c.stderr_tail) if line.startswith(f"{name}: not stopped ")]
        if stuck:  # it left by its own stop limit (services._shell.STOP_LIMIT_S): said, not hidden
            say(stuck[0])
    return codes
