"""`hil inject [--session S] [--at T] [--fade-s F] PROFILE` and `hil inject --stop`: a new heave
profile for a running session, through the platform generator's queryable ``platform/inject``.

The profile file is read and built here first (a malformed file, a NaN or a missing record is an
error naming the file and the key, before anything is sent); the generator then checks it
against the platform's envelope from the switch to the session's end and answers accepted (from
which session time) or why not. Exit codes as the other operator commands: 0 accepted, 1 refused,
2 bad input, 3 no answer.
"""
from __future__ import annotations

from pathlib import Path

from hil.cli.operator import (
    EXIT_REFUSED,
    OperatorFailed,
    _client,
    add_flags,
    first_reply,
    run,
)
from hil.config import ConfigError
from hil.messages.heave_hil_pb2 import InjectRequest
from hil.session.platform_request import REPLY_TIMEOUT_S, ask_platform, stop_request

EXIT_BAD_INPUT = 2
def request_of(args) -> InjectRequest:
    """The request for the command line: the profile read and built locally first (clear errors here)."""
    import platform_motion as pm
    from hil.scenario.profile_files import (
        load_mcap_record,
        load_profile_file,
        resolve_profile_path,
    )
    from platform_motion.profile_spec import build_profile

    if args.stop:
        if args.profile:
            raise OperatorFailed("--stop ramps to neutral: give no PROFILE with it", EXIT_BAD_INPUT)
        return stop_request(args.note, args.fade_s or 0.0, args.at)
    req = InjectRequest(action="inject", fade_s=args.fade_s or 0.0, note=args.note)
    if args.at is not None:
        req.at_s = args.at
    if not args.profile:
        raise OperatorFailed("give a PROFILE file (or a shipped profile name), or --stop", EXIT_BAD_INPUT)
    try:
        spec, base_dir = load_profile_file(args.profile)
        build_profile(spec, base_dir=base_dir, mcap_loader=load_mcap_record)
        path = resolve_profile_path(args.profile)
    except (ConfigError, pm.ProfileError, ValueError) as exc:
        raise OperatorFailed(str(exc), EXIT_BAD_INPUT) from None
    req.spec_toml = path.read_text(encoding="utf-8")
    req.source = str(path)
    req.base_dir = str(Path(base_dir).resolve())
    return req


def inject(args) -> str:
    if args.fade_s is not None and not args.fade_s > 0.0:
        raise OperatorFailed(f"--fade-s {args.fade_s}: expected seconds > 0", EXIT_BAD_INPUT)
    req = request_of(args)
    with _client(args) as client:
        reply = ask_platform(lambda key, payload: [first_reply(client, args, key, payload, "platform generator")],
                             args.session, req)  # first_reply: OperatorFailed when none answers
    if not reply.accepted:
        raise OperatorFailed(reply.detail, EXIT_REFUSED)
    return f"accepted: {reply.detail} (start_t = {reply.start_t:.4f} s)"


def add_parser(sub) -> None:
    p = sub.add_parser("inject", help="inject a heave profile into a running session (or --stop: ramp to neutral)")
    p.add_argument("profile", nargs="?", default=None, help="a profile TOML file, or the name of a shipped one")
    p.add_argument("--at", type=float, default=None, metavar="T",
                   help="session time of the switch, s (default: as soon as possible); lockstep: reproducible")
    p.add_argument("--fade-s", type=float, default=None, help="cross-fade length, s (default: the profile's ramp_s; "
                                                                "--stop: 5 s)")
    p.add_argument("--stop", action="store_true", help="ramp to neutral and stay there")
    p.add_argument("--note", default="hil inject", help="who / why (in the event)")
    add_flags(p)
    p.set_defaults(func=lambda a: run(lambda: inject(a), "inject"), timeout_s=REPLY_TIMEOUT_S)
