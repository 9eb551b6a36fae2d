"""Real-time scheduling of a session's services: one rule for `hil run --mode real-time` and for the
services a manifest places on other hosts (pure).

The loop (plant adapter and controller: the measurement -> command exchange) runs SCHED_FIFO at
RT_PRIORITY, the two on different CPUs so that each works while the other's message is in flight (one
CPU for both measured slower here: 300 against 190 us p50 from measurement to command). What feeds the
loop but is not on its exchange (the platform generator, whose states go out half a period ahead, and
hil run's router, which the peer-linked loop does not cross) runs a notch below, FEED_PRIORITY, so it
never holds a CPU the exchange wants; the recorder below that, unpinned, but above ordinary jobs so that
its periodic flushes hold. Inside a loop process its housekeeping threads (health reports) run at
FEED_PRIORITY too.
"""
from __future__ import annotations

RT_PRIORITY = 50  # SCHED_FIFO priority of the loop's services, plant adapter and controller
FEED_PRIORITY = RT_PRIORITY - 5  # the platform generator, hil run's router, a service's housekeeping threads
EMULATOR_PRIORITY = RT_PRIORITY - 1  # hil rig-emulator beside the adapter: hardware's stand-in, below the loop
RECORDER_PRIORITY = RT_PRIORITY - 10
AUTO_CPU = "auto"  # --cpu auto: the service picks by default_cpus() from its own host's CPUs
HOUSEKEEPING_THREADS = frozenset({"health"})  # Python thread names that never carry the loop's work


def default_priority(service: str) -> int:
    # The target's generator (ship to ship) feeds the controller half a period ahead, as the platform's does.
    return {"recorder": RECORDER_PRIORITY, "platform": FEED_PRIORITY, "target": FEED_PRIORITY}.get(service, RT_PRIORITY)


def thread_priority(priority: int, python_name: str | None) -> int:
    """The SCHED_FIFO priority of one thread of a process running at `priority` (python_name: the thread's
    Python name, None for threads Python did not start: Zenoh's and the libraries')."""
    return min(priority, FEED_PRIORITY) if python_name in HOUSEKEEPING_THREADS else priority


def default_cpus(service: str, allowed: set[int] | list[int]) -> list[int]:
    """The CPUs `service` is pinned to on a host that lets it use `allowed`: the controller on the
    first, every other control-path service on the last (a 1-CPU host pins both to it), the recorder
    nowhere."""
    if service == "recorder" or not allowed:
        return []
    cpus = sorted(allowed)
    return [cpus[0] if service == "controller" else cpus[-1]]


def rt_flags(service: str, priority: int | None = None, cpus: tuple[int, ...] | list[int] = ()) -> list[str]:
    """A service's real-time flags: its SCHED_FIFO priority and its CPUs (none given: `--cpu auto`)."""
    flags = ["--rt-priority", str(default_priority(service) if priority is None else priority)]
    for cpu in cpus or ([] if service == "recorder" else [AUTO_CPU]):
        flags += ["--cpu", str(cpu)]
    return flags
