"""`python -m services.plant_adapter`: `--backend` parsed once, then the chosen backend's service."""
from __future__ import annotations

import argparse
import importlib
import sys

from services._shell import main_of

NAME = "plant"
BACKENDS = {"sim": "services.plant_adapter.simulated", "mavlink": "services.plant_adapter.mavlink"}


def _backend_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", choices=tuple(BACKENDS), default="sim",
                   help="sim: the simulated rig in this process; mavlink: the rig (or hil rig-emulator) over MAVLink 2")


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    pre = argparse.ArgumentParser(prog="services.plant_adapter", add_help=False, allow_abbrev=False)
    _backend_flag(pre)
    chosen, _ = pre.parse_known_args(argv)
    backend = importlib.import_module(BACKENDS[chosen.backend])
    own_flags = getattr(backend, "add_flags", None)

    def add_flags(p: argparse.ArgumentParser) -> None:
        _backend_flag(p)
        if own_flags is not None:
            own_flags(p)

    main_of(NAME, backend.DESCRIPTION, backend.run, module="plant_adapter", add_flags=add_flags,
            validate=getattr(backend, "validate", None), argv=argv)


if __name__ == "__main__":
    main()
