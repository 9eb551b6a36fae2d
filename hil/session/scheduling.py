"""Real-time scheduling of a session's services: one rule for `hil run --mode real-time` and for the
services a manifest places on other hosts (pure).

The control path (plant adapter, controller, platform generator) runs SCHED_FIFO at RT_PRIORITY, the
plant and the controller on different CPUs so that neither waits for the other's CPU; the recorder runs
below them (it cannot delay the loop) but above ordinary jobs, so its periodic flushes hold, unpinned.
"""
from __future__ import annotations

RT_PRIORITY = 50  # SCHED_FIFO priority of the control-path services (and of hil run's router)
RECORDER_PRIORITY = RT_PRIORITY - 10
AUTO_CPU = "auto"  # --cpu auto: the service picks by default_cpus() from its own host's CPUs


def default_priority(service: str) -> int:
    return RECORDER_PRIORITY if service == "recorder" else RT_PRIORITY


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
