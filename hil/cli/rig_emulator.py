"""`hil rig-emulator` (also `python -m services.rig_emulator`): the rig behind MAVLink (docs/rig-interface.md).

    hil rig-emulator --listen udp:127.0.0.1:14600 [--platform-listen udp:127.0.0.1:14601] [--scenario paper-c]
                     [--signing-key HEX] [--deadman-ms 50]

Prints ``ready rig-emulator <listen>`` on stdout once it listens and its plant is warmed up, then
runs until SIGTERM/SIGINT (or --duration-s). Exit 0 on a clean stop, 2 on bad arguments.
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--listen", required=True, metavar="udp:HOST:PORT",
                   help="where the rig listens (udp:/udpin:HOST:PORT, or a serial device[,baud])")
    p.add_argument("--platform-listen", default=None, metavar="udp:HOST:PORT",
                   help="where the Stewart platform's controller listens for the platform generator's setpoints "
                        "(its own link); without it the platform stays at neutral")
    p.add_argument("--scenario", default="paper-c", help="shipped scenario name or TOML file (rig, plant, seed)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    p.add_argument("--signing-key", default=None, metavar="HEX",
                   help="MAVLink 2 signing key (64 hex digits); unsigned or wrongly signed commands are refused")
    p.add_argument("--deadman-ms", type=float, default=50.0,
                   help="no valve command for this long while ARMED: valves neutral, load-holding valves closed")
    p.add_argument("--heartbeat-hz", type=float, default=1.0, help="HEARTBEAT rate")
    p.add_argument("--duration-s", type=float, default=None, help="stop after this long (default: run until stopped)")


def main(args: argparse.Namespace) -> int:
    from hil.mavlink.dialect import parse_signing_key
    from hil.mavlink.emulator import RigEmulator
    from hil.scenario.build import build
    from hil.scenario.schema import load_scenario
    from hil.session.heartbeat import preparing
    from hil.session.processes import answer_stack_requests

    answer_stack_requests()  # the runner's look before a SIGKILL
    try:
        key = parse_signing_key(args.signing_key)
    except ValueError as exc:
        print(f"rig-emulator: {exc}", file=sys.stderr)
        return 2
    if not args.deadman_ms > 0:
        print(f"rig-emulator: --deadman-ms {args.deadman_ms}: expected > 0", file=sys.stderr)
        return 2
    for flag, url in (("--listen", args.listen), ("--platform-listen", args.platform_listen)):
        if url is not None and not url.startswith(("udp:", "udpin:", "/dev/")):
            print(f"rig-emulator: {flag} {url}: expected udp:HOST:PORT (or udpin:HOST:PORT, or a serial device)",
                  file=sys.stderr)
            return 2
    setup = build(load_scenario(args.scenario, args.set))
    try:
        emu = RigEmulator(setup, args.listen, signing_key=key, deadman_s=args.deadman_ms / 1e3,
                          heartbeat_hz=args.heartbeat_hz, platform_url=args.platform_listen)
    except (OSError, ValueError) as exc:
        print(f"rig-emulator: cannot listen on {args.listen}"
              f"{' / ' + args.platform_listen if args.platform_listen else ''}: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    with preparing("rig-emulator", "compiling the plant's kernels"):  # said only past 2 s: a cold cache
        emu.warm_up()
    platform = f" platform {args.platform_listen}" if args.platform_listen else ""
    print(f"ready rig-emulator {args.listen}{platform} deadman {args.deadman_ms:g} ms signing {'on' if key else 'off'}",
          flush=True)
    try:
        stats = emu.run(stop, args.duration_s)
    finally:
        emu.close()
    print(f"rig-emulator: {stats.periods} periods, {stats.late_periods} woke late, {emu.valves.applied} commands "
          f"applied, {emu.valves.refused + stats.signing_refused} refused, {emu.valves.trips} deadman trips",
          file=sys.stderr, flush=True)
    return 0


def standalone(prog: str) -> int:
    """Parse this process's own arguments and run (the `python -m` entry)."""
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    add_arguments(parser)
    return main(parser.parse_args())
