"""Ship to ship's second platform: `python -m services.target_generator ...`.

The platform generator (services.platform_generator) as its own service process, `target`: it publishes
`target/state` from the scenario's [target] motion, in lockstep PLATFORM_LEAD states ahead like the platform
(state k + LEAD on plant/measurement k), in real time on the wall clock. The controller follows a point of it.
"""
from __future__ import annotations

from services import platform_generator
from services._shell import main_of

NAME = platform_generator.TARGET


def run(svc) -> None:
    if svc.setup.target is None:
        raise SystemExit(f"{NAME}: the scenario has no [target] table: there is no second platform to move")
    platform_generator.run(svc)


if __name__ == "__main__":
    main_of(NAME, "ship to ship: the second platform's motion generator", run, module="target_generator")
