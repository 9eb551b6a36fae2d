"""`hil`: the testbed's command line. Parsing lives here; work lives in the modules it calls."""
from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

from hil.config import ConfigError


class UserError(Exception):
    """A problem with what the user asked for: printed as one line, exit status 2."""


DAMAGED_EXIT = 3  # hil review / hil metrics of a damaged recording without --allow-damaged


def _known_errors() -> tuple[type[BaseException], ...]:
    from hil.recording.recover import NotAnMcapFile
    from hil.recording.session_file import RecordingError
    from hil.review.metrics import NoSamplesError
    from platform_motion import EnvelopeError, ProfileError

    return (ConfigError, EnvelopeError, ProfileError, RecordingError, NotAnMcapFile, NoSamplesError, UserError,
            FileNotFoundError)


def cmd_sim(args) -> int:
    from hil.review import metrics as metrics_mod
    from hil.scenario.schema import load_scenario
    from hil.sim.session import progress_bar, simulate, write_metrics_json

    loaded = load_scenario(args.scenario, args.set + ([f"transport.delay_s={args.delay_s}"] if args.delay_s is not None else []))
    if args.compare_prediction:  # the deck predictor off and on, metrics only (hil.sim.prediction_compare)
        from hil.sim import prediction_compare

        print(f"{loaded.scenario.name}: prediction off and on, metrics only")
        print(prediction_compare.format_comparison(prediction_compare.compare(loaded)))
        return 0
    out = None if args.no_record else Path(args.out or f"out/{loaded.scenario.name}.mcap")
    bar, progress = (None, None) if args.quiet else progress_bar(loaded.scenario.duration_s)
    outcome = simulate(loaded, out, progress)
    if bar is not None:
        bar.update(bar.total, "done")
        bar.close()
    tm = outcome.result.timings
    print(f"{loaded.scenario.name}: {tm.simulated_s:.1f} s simulated in {tm.wall_s:.2f} s "
          f"({tm.real_time_factor():.0f}x real time)" + (f", recorded to {out}" if out else ""))
    print(metrics_mod.format_table(outcome.metrics))
    if out is not None:
        write_metrics_json(out.with_suffix(".metrics.json"), outcome.metrics)
    return 0


def cmd_scenarios(args) -> int:
    from hil.scenario.schema import load_scenario, shipped_scenarios

    for name in shipped_scenarios():
        print(f"{name:<20} {load_scenario(name).scenario.description}")
    return 0


def cmd_metrics(args) -> int:
    from hil.review import metrics as metrics_mod
    from hil.review.series import load_session

    for path in args.files:
        series, scenario, config, rec = load_session(path)
        if rec.damaged:
            lines = "\n".join(f"  {line}" for line in rec.damage_lines())
            print(f"hil metrics: WARNING: {path}: damaged recording, nothing damaged was read:\n{lines}",
                  file=sys.stderr)
            if not args.allow_damaged:
                print(f"hil metrics: {path}: no metrics of a damaged recording without --allow-damaged", file=sys.stderr)
                return DAMAGED_EXIT
        payload = config["rig"]["payload"]
        period = metrics_mod.pendulum_period_s(payload["com_distance_m"],
                                               payload["mass_kg"] * config["plant_truth"]["payload_mass_scale"],
                                               payload["inertia_com_kgm2"])
        if rec.truncated:
            print(f"{path}: truncated recording; metrics cover what was readable", file=sys.stderr)
        print(f"== {path}")
        print(metrics_mod.format_table(metrics_mod.compute(series, scenario, period)))
    return 0


def cmd_review(args) -> int:
    from hil.review import metrics as metrics_mod
    from hil.review.report import DamagedRecordingError, open_viewer, review

    try:
        result = review(args.files, args.out_dir, html=args.html, progress=not args.quiet and sys.stderr.isatty(),
                        allow_damaged=args.allow_damaged)
    except DamagedRecordingError as exc:
        print(f"hil review: {exc}", file=sys.stderr)
        return DAMAGED_EXIT
    for note in result.notes:
        print(note, file=sys.stderr)
    for s in result.sessions:
        print(f"== {s.path}" + (" (truncated)" if s.truncated else ""))
        print(metrics_mod.format_table(s.metrics))
        if args.compare_prediction:  # its scenario played again with the deck predictor off and on
            from hil.sim import prediction_compare

            runs = prediction_compare.compare(prediction_compare.recorded_scenario(s.path))
            print(prediction_compare.format_comparison(runs, s.metrics))
    print(f"wrote {result.metrics_json}")
    for path in [*result.figures.values(), *result.rrd_files] + ([result.html] if result.html else []):
        print(f"wrote {path}")
    if args.open:
        print(open_viewer(result.rrd_files), file=sys.stderr)
    return 0


def cmd_recover(args) -> int:
    from hil.recording.recover import recover

    result = recover(args.file, args.out)
    damaged = result.dropped_bytes - result.torn_bytes
    print(f"recovered {result.messages} messages on {result.channels} channels into {result.path_out} "
          f"({result.torn_bytes} torn bytes and {damaged} damaged bytes dropped)")
    for line in result.dropped:
        print(f"hil recover: dropped {line}", file=sys.stderr)
    return 0


def cmd_router(args) -> int:
    from hil.transport.router import main as router_main

    return router_main(args.rest)


def _stop_on_signals() -> None:
    """SIGTERM (systemd stop, kill) and SIGINT end a runner like Ctrl-C: its finally blocks stop the services
    it started, instead of the default exit that would orphan them. SIGINT explicitly too: a process started
    in the background by a script inherits SIGINT ignored, and Python then keeps it ignored."""
    def interrupt(_signum, _frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, interrupt)
    signal.signal(signal.SIGINT, interrupt)


def cmd_run(args) -> int:
    from hil.session.run import print_outcome, run_session

    if args.backend == "mavlink":
        from hil.mavlink.dialect import parse_signing_key
        from hil.safety.hardware import HardwareTimeModeError, check_time_mode

        try:
            check_time_mode(args.mode)
            parse_signing_key(args.signing_key)
        except (HardwareTimeModeError, ValueError) as exc:
            raise UserError(str(exc)) from None
        if args.platform_rig and not args.rig:
            raise UserError("--platform-rig needs --rig (without --rig, hil run starts a rig emulator with both links)")
    elif args.rig or args.platform_rig or args.signing_key:
        raise UserError("--rig, --platform-rig and --signing-key need --backend mavlink")
    if args.max_clock_offset_ms is not None and not args.max_clock_offset_ms > 0:
        raise UserError(f"--max-clock-offset-ms {args.max_clock_offset_ms}: expected a positive number of ms")
    from hil.session.rt_lease import HostBusy, default_wait_s

    try:
        rt_wait_s = default_wait_s() if args.rt_wait_s is None else args.rt_wait_s
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if not rt_wait_s >= 0:
        raise UserError(f"--rt-wait-s {args.rt_wait_s}: expected a number of seconds >= 0")
    foxglove = None
    if args.foxglove_port is not None:
        from hil.session.run import FoxgloveServe

        if not 0 <= args.foxglove_port <= 65535:
            raise UserError(f"--foxglove-port {args.foxglove_port}: expected 0-65535")
        if not args.foxglove_wait_s >= 0:
            raise UserError(f"--foxglove-wait-s {args.foxglove_wait_s}: expected a number of seconds >= 0")
        foxglove = FoxgloveServe(args.foxglove_port, args.foxglove_host, args.foxglove_wait_s)
    elif args.foxglove_wait_s or args.foxglove_host != "127.0.0.1":
        raise UserError("--foxglove-host and --foxglove-wait-s need --foxglove-port")
    try:
        outcome = run_session(args.scenario, args.set, mode=args.mode, out=Path(args.out) if args.out else None,
                              tick_timeout_s=args.tick_timeout_s, arm=not args.no_arm,
                              rt_priority=args.mode == "real-time" if args.rt_priority is None else args.rt_priority,
                              listen=args.listen, loop_link=args.loop_link, viewer=args.viewer, backend=args.backend,
                              rig=args.rig, platform_rig=args.platform_rig, signing_key=args.signing_key,
                              max_clock_offset_ns=None if args.max_clock_offset_ms is None
                              else int(round(args.max_clock_offset_ms * 1e6)), foxglove=foxglove, rt_wait_s=rt_wait_s)
    except HostBusy as exc:
        raise UserError(str(exc)) from None
    print(f"{args.scenario} ({args.mode}): {outcome.ticks_done}/{outcome.ticks_total} ticks in {outcome.wall_s:.2f} s "
          f"({outcome.ticks_per_s:.0f} ticks/s), recorded to {outcome.path}")
    print_outcome(outcome)
    if args.review and outcome.metrics is None:  # nothing to review: no recording, or no control period in it
        print(f"hil run: no review: no metrics from {outcome.path} (no control period with the plant's ground truth)", file=sys.stderr)
    elif args.review:
        from hil.review.report import review

        written = review([outcome.path], html=True, progress=False)
        print(f"review: {written.metrics_json}, {', '.join(str(p) for p in written.figures.values())}, "
              f"{', '.join(str(p) for p in written.rrd_files)}, {written.html}")
    return 0 if outcome.ok else 1


def cmd_profile(args) -> int:
    from hil.cli.profile import cmd_preview

    return cmd_preview(args)


def cmd_replay(args) -> int:
    from hil.playback import replay

    try:
        return _replay(args, replay)
    except replay.ReplayError as exc:
        raise UserError(str(exc)) from exc


def _replay(args, replay) -> int:
    if args.controller:
        result = replay.replay_controller(args.file, args.set, progress=None if args.quiet else replay.print_progress)
        if not args.quiet:
            sys.stderr.write("\n")
        print(result.format(args.tolerance))
        return 0 if result.within(args.tolerance) else 1
    if args.set:
        raise UserError("--set applies to --controller only (a republished recording is sent verbatim)")
    from hil.transport.config import endpoints_from_args

    result = replay.republish(args.file, endpoints_from_args(args), speed=args.speed, session=args.session,
                              progress=None if args.quiet else replay.print_progress)
    if not args.quiet:
        sys.stderr.write("\n")
    print(f"replayed {result.messages} messages on {len(result.topics)} key expressions: {result.recorded_s:.2f} s "
          f"recorded in {result.wall_s:.2f} s" + (" (truncated recording: replayed up to the tear)" if result.truncated else ""))
    return 0


def cmd_view(args) -> int:
    if "--foxglove" in args.rest:  # the Foxglove WebSocket server instead of the rerun viewer
        from hil.playback.foxglove_bridge import main as foxglove_main

        return foxglove_main([a for a in args.rest if a != "--foxglove"])
    from hil.playback.live_viewer import main as viewer_main

    return viewer_main(args.rest)


def _add_replay_parsers(sub) -> None:
    from hil.transport.config import add_common_flags

    p = sub.add_parser("replay", help="republish a recording on Zenoh, or re-run the controller on it (--controller)")
    p.add_argument("file", help="an MCAP recording of a session")
    p.add_argument("--speed", type=float, default=1.0,
                   help="recorded seconds per wall second (default 1: as recorded; 0: as fast as possible)")
    p.add_argument("--controller", action="store_true",
                   help="no Zenoh: re-run the controller on the recorded inputs and diff its u against the recorded "
                        "commands (exit status 1 above --tolerance)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="--controller: override a key of the recorded scenario, e.g. --set controller.kp_per_s=6")
    p.add_argument("--tolerance", type=float, default=1e-9, help="--controller: largest |du| that passes (default 1e-9)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    add_common_flags(p)
    p.set_defaults(func=cmd_replay, session=None)  # --session: default the recorded session name

    p = sub.add_parser("view", help="live rerun viewer of a session on Zenoh (python -m hil.playback.live_viewer --help); "
                                    "--foxglove: serve it to Foxglove (python -m hil.playback.foxglove_bridge --help)",
                       add_help=False)
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_view)


def cmd_rig_emulator(args) -> int:
    from hil.cli.rig_emulator import main as rig_emulator_main

    return rig_emulator_main(args)


def _add_rig_emulator_parser(sub) -> None:
    from hil.cli.rig_emulator import add_arguments

    p = sub.add_parser("rig-emulator", help="the plant model and the platform behind the rig's MAVLink 2 link "
                                            "(docs/rig-interface.md)")
    add_arguments(p)
    p.set_defaults(func=cmd_rig_emulator)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hil", description="heave-hil: HIL testbed for a heave-compensated crane")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("sim", help="run a scenario in one process, record it, print its metrics")
    p.add_argument("scenario", help="a shipped scenario name (see `hil scenarios`) or a TOML file")
    p.add_argument("--out", help="MCAP file to write (default out/<scenario>.mcap)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key with a TOML value, e.g. --set controller.kp_per_s=6")
    p.add_argument("--delay-s", type=float, default=None, help="model a controller->plant transport delay (s)")
    p.add_argument("--no-record", action="store_true", help="metrics only, no MCAP (for sweeps)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--compare-prediction", action="store_true",
                   help="play the scenario with the deck predictor off and on (controller.prediction), metrics only, "
                        "and print their motion metrics side by side")
    p.set_defaults(func=cmd_sim)

    p = sub.add_parser("scenarios", help="list the shipped scenarios")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("metrics", help="print the metrics of recordings")
    p.add_argument("files", nargs="+")
    p.add_argument("--allow-damaged", action="store_true",
                   help=f"metrics of what verified in a damaged recording (else: exit {DAMAGED_EXIT})")
    p.set_defaults(func=cmd_metrics)

    p = sub.add_parser("review", help="metrics, paper-style figures, rerun .rrd (and --html) for recordings")
    p.add_argument("files", nargs="+", help="MCAP recordings; several are overlaid in the figures")
    p.add_argument("--out-dir", default=None, help="where to write (default: the first file's directory)")
    p.add_argument("--html", action="store_true", help="also write review.html (self-contained)")
    p.add_argument("--open", action="store_true", help="open the .rrd files in the rerun viewer (needs a display)")
    p.add_argument("--quiet", action="store_true", help="no progress bars (shown only when stderr is a terminal)")
    p.add_argument("--allow-damaged", action="store_true",
                   help=f"review what verified of a damaged recording, every loss stated (else: exit {DAMAGED_EXIT}, "
                        "nothing written)")
    p.add_argument("--compare-prediction", action="store_true",
                   help="also play each recording's scenario again with the deck predictor off and on "
                        "(controller.prediction, docs/prediction.md) and print their motion metrics beside its own")
    p.set_defaults(func=cmd_review)

    p = sub.add_parser("recover", help="rewrite a torn MCAP (e.g. after kill -9) as a complete file")
    p.add_argument("file")
    p.add_argument("--out", default=None)
    p.set_defaults(func=cmd_recover)

    p = sub.add_parser("run", help="run a scenario as separate service processes over Zenoh, record it")
    p.add_argument("scenario", nargs="?", default="paper-c", help="a shipped scenario name or a TOML file")
    p.add_argument("--mode", "--time-mode", dest="mode", choices=("lockstep", "real-time"), default="lockstep")
    p.add_argument("--out", help="MCAP file to write (default out/<scenario>-<mode>.mcap)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key")
    p.add_argument("--tick-timeout-s", type=float, default=2.0,
                   help="lockstep: base wait for a participant before a timeout alarm ends the run")
    p.add_argument("--review", action="store_true",
                   help="afterwards, review the recording: metrics.json, the paper's figures, an .rrd and review.html")
    p.add_argument("--rt-priority", action=argparse.BooleanOptionalAction, default=None,
                   help="real-time: SCHED_FIFO and CPU pinning for the router and the services, where the OS allows "
                        "(the default in real time; --no-rt-priority shares the CPUs with every other job)")
    p.add_argument("--no-arm", action="store_true", help="do not arm the adapter: the valves stay neutral until `hil arm`")
    p.add_argument("--listen", default="tcp/127.0.0.1:0",
                   help="the router's endpoint (default: a free loopback port, printed as 'router ...'); "
                        "tcp/127.0.0.1:7447 lets `hil arm` and friends find it without --connect")
    p.add_argument("--loop-link", choices=("router", "peer", "mesh"), default=None,
                   help="how the services reach each other: all through the router (lockstep's default); plant <-> "
                        "controller peer to peer, one direct round trip per period (real time's default); or every "
                        "service a peer")
    p.add_argument("--viewer", nargs="?", const="", default=None, metavar="RRD_OR_URL",
                   help="stream the session to rerun while it runs (hil.playback.live_viewer, its own process): an .rrd path, "
                        "or a viewer URL (bare --viewer: rerun+http://127.0.0.1:9876/proxy; start `rerun` first)")
    p.add_argument("--foxglove-port", type=int, default=None, metavar="PORT",
                   help="serve the session to Foxglove while it runs (hil.playback.foxglove_bridge, its own process) on "
                        "ws://127.0.0.1:PORT (8765 is Foxglove's default; 0: any free port, printed)")
    p.add_argument("--foxglove-host", default="127.0.0.1",
                   help="with --foxglove-port: the address to bind (default loopback: the protocol has no login; "
                        "from another machine use ssh -L)")
    p.add_argument("--foxglove-wait-s", type=float, default=0.0, metavar="S",
                   help="with --foxglove-port: before the first tick, wait up to S s for a client to subscribe")
    p.add_argument("--backend", choices=("sim", "mavlink"), default="sim",
                   help="the plant adapter's backend: the simulated rig, or the rig over MAVLink 2 (real time only; "
                        "without --rig a `hil rig-emulator` is started on loopback; docs/rig-interface.md)")
    p.add_argument("--rig", default=None, metavar="udp:HOST:PORT", help="--backend mavlink: the crane rig's endpoint")
    p.add_argument("--platform-rig", default=None, metavar="udp:HOST:PORT",
                   help="--backend mavlink with --rig: the Stewart platform controller's endpoint (the generator "
                        "drives it); without it the generator publishes on Zenoh only")
    p.add_argument("--signing-key", default=None, metavar="HEX", help="MAVLink 2 signing key (64 hex digits)")
    p.add_argument("--max-clock-offset-ms", type=float, default=None, metavar="MS",
                   help="real-time: refuse to start when a service's measured clock offset from the runner's is "
                        "beyond this (default: a quarter of the control period, 1.25 ms at 200 Hz)")
    p.add_argument("--rt-wait-s", type=float, default=None, metavar="S",
                   help="real-time with --rt-priority: if another such session runs on this host (one at a time: "
                        "their loops would share the CPUs at the same priority), wait up to S s for it to end "
                        "(default: $HIL_RT_WAIT_S, else 0: refuse at once)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("profile", help="heave profiles: preview a profile file (series, statistics, envelope)")
    profile_sub = p.add_subparsers(dest="profile_command", required=True)
    pp = profile_sub.add_parser("preview", help="generate a profile's series, print its statistics and envelope margins")
    pp.add_argument("profile", help="a profile TOML file, or the name of a shipped one (hil/profiles)")
    pp.add_argument("--out", help="CSV file for the series (t, z, zd, zdd, pose, rates, accelerations, legs)")
    pp.add_argument("--png", help="PNG file for a plot of the series")
    pp.add_argument("--duration", type=float, default=None,
                    help="seconds to generate (default: the profile's duration, or 120 s if it has none)")
    pp.add_argument("--platform", choices=("EM1500", "EM8000"), default="EM1500", help="envelope and geometry")
    pp.add_argument("--rate-hz", type=float, default=200.0, help="sample rate (default: the 200 Hz control rate)")
    pp.set_defaults(func=cmd_profile)

    from hil.cli.operator import add_parsers as add_operator_parsers

    add_operator_parsers(sub)  # arm, disarm, estop, setpoint, status: commands to a running session
    from hil.launch.up import add_parsers as add_launch_parsers

    add_launch_parsers(sub)  # up, down, agent: sessions across machines (manifests)
    from hil.cli.inject import add_parser as add_inject_parser

    add_inject_parser(sub)  # inject: a heave profile into a running session
    from hil.cli.sweep import add_parsers as add_sweep_parsers

    add_sweep_parsers(sub)  # sweep, operability: grids of sessions in process, and what they say
    _add_replay_parsers(sub)  # replay, view
    _add_rig_emulator_parser(sub)

    p = sub.add_parser("prepare", help="compile every numba kernel ahead (./dev does it before run, test, bench)")
    p.add_argument("--quiet", action="store_true", help="say only what compiled (a step of over 2 s) or failed")
    p.set_defaults(func=lambda a: __import__("hil.cli.prepare", fromlist=["main"]).main(["--quiet"] if a.quiet else []))

    p = sub.add_parser("router", help="run a Zenoh router in this process", add_help=False)
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_router)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["router"]:  # argparse's REMAINDER refuses a leading --flag: hand the rest over as is
        return cmd_router(argparse.Namespace(rest=argv[1:]))
    if argv[:1] == ["view"]:  # the same (hil view --foxglove ..., hil view --session ...)
        args = argparse.Namespace(rest=argv[1:], func=cmd_view)
    else:
        args = build_parser().parse_args(argv)
    if argv[:1] in (["run"], ["up"], ["sweep"]):  # the commands that start services or workers
        _stop_on_signals()
    try:
        return args.func(args)
    except _known_errors() as exc:
        print(f"hil: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # a failure nobody foresaw: still one line and a non-zero status
        if os.environ.get("HIL_TRACEBACK"):
            raise
        print(f"hil {argv[0]}: FAILED: {type(exc).__name__}: {exc} (HIL_TRACEBACK=1 shows where)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
