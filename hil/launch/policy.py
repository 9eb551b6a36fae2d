"""What may be started where, in which order, and what is restarted (pure: no processes here).

* Every session runs `SESSION_SERVICES`; ship to ship (a scenario with a [target]) also runs `TARGET`,
  the second platform's generator, and no other session may (hil.launch.manifest.check_target_placement).
* Start order follows `DEPENDS_ON`: the recorder first (it must hear everything from the first
  message), then the platform, the target's generator and the plant adapter, then the controller
  (the adapter watches the controller's liveliness and arms only once it is there).
* A service that drives actuators (`ACTUATOR_SERVICES`: the plant adapter, the platform
  generator, the target's generator) is never restarted automatically, whatever a request says:
  after a crash an operator decides (docs/architecture.md, "Safety lives in the plant adapter").
* An agent builds a service's command line itself, from the service's module and flags of
  `ALLOWED_FLAGS` only: a request names a service, never a program.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from hil.session.processes import SERVICES, TARGET_SERVICE, session_services

SERVICE_MODULES = session_services(has_target=True)  # service name -> its module, as `hil run` starts it
SERVICE_NAMES: tuple[str, ...] = tuple(SERVICE_MODULES)
SESSION_SERVICES: tuple[str, ...] = tuple(SERVICES)  # what every session needs
TARGET = TARGET_SERVICE[0]  # ship to ship only: it moves the second platform
ACTUATOR_SERVICES = frozenset({"plant", "platform", TARGET})
DEPENDS_ON: dict[str, tuple[str, ...]] = {
    "recorder": (),
    "platform": ("recorder",),
    TARGET: ("recorder",),  # the platform's level: it feeds the controller as the platform does
    "plant": ("recorder",),
    "controller": ("plant",),
}
RESTART_POLICIES = ("never", "on-failure")
# Flags (taking one value each) a start request may pass to a service.
ALLOWED_FLAGS = frozenset({"--session", "--connect", "--mode", "--time-mode", "--scenario", "--set",
                           "--tick-timeout-s", "--out", "--lease-ms", "--zenoh-config", "--rt-priority", "--cpu",
                           "--listen", "--t0-ns"})


class PolicyError(ValueError):
    """A request the policy refuses (unknown service, a flag not allowed)."""


@dataclass(frozen=True)
class RestartPolicy:
    mode: Literal["never", "on-failure"] = "never"
    max_restarts: int = 0


def start_levels(services: list[str] | tuple[str, ...]) -> list[list[str]]:
    """`services` in groups: each group depends only on earlier ones (dependencies outside `services` ignored)."""
    wanted = set(services)
    levels: list[list[str]] = []
    placed: set[str] = set()
    while len(placed) < len(wanted):
        level = sorted(s for s in wanted - placed if all(d in placed or d not in wanted for d in DEPENDS_ON[s]))
        if not level:
            raise PolicyError(f"dependency cycle among {sorted(wanted - placed)}")
        levels.append(level)
        placed.update(level)
    return levels


def effective_policy(service: str, asked: RestartPolicy) -> RestartPolicy:
    """The policy an agent applies: actuator services are never restarted, whatever was asked."""
    if service in ACTUATOR_SERVICES or asked.mode == "never":
        return RestartPolicy("never", 0)
    return asked


def should_restart(policy: RestartPolicy, exit_code: int, restarts_so_far: int, stop_requested: bool) -> bool:
    """After a process ended: restart it? Only a failure (nonzero exit) not asked for, within the budget."""
    return (policy.mode == "on-failure" and not stop_requested and exit_code != 0
            and restarts_so_far < policy.max_restarts)


def service_argv(python: str, service: str, flags: list[str]) -> list[str]:
    """The command line of `service`: `python -m <module> <flags>`, flags checked against ALLOWED_FLAGS."""
    if service not in SERVICE_MODULES:
        raise PolicyError(f"unknown service {service!r}; expected one of: {', '.join(SERVICE_NAMES)}")
    if len(flags) % 2:
        raise PolicyError(f"flags {flags!r}: expected --flag value pairs")
    for flag, value in zip(flags[::2], flags[1::2]):
        if flag not in ALLOWED_FLAGS:
            raise PolicyError(f"flag {flag!r} is not allowed; allowed: {', '.join(sorted(ALLOWED_FLAGS))}")
        if not isinstance(value, str):
            raise PolicyError(f"flag {flag}: value {value!r} is not a string")
    return [python, "-m", SERVICE_MODULES[service], *flags]


def restarted_out(out: str, restart: int) -> str:
    """A restarted recorder writes a new file next to the first one, never over it."""
    stem, dot, ext = out.rpartition(".")
    return f"{stem}.restart{restart}.{ext}" if dot and stem else f"{out}.restart{restart}"
