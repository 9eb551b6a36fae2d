"""The platform generator's side of `hil inject`: the session's motion schedule, shared by the loop
(which reads it for every state) and the ``platform/inject`` queryable (which extends it).

A request is parsed strictly (``hil.scenario.profile_files.load_profile_spec``), built, then planned with
``platform_motion.schedule.plan_switch``: checked against the envelope from its tick to the
session's end while the loop goes on, and installed only if the loop has not yet sent that tick
(else planned again from where it is now; for an explicit ``at_s`` that may be a refusal: too late).
Every outcome is an event with the whole spec; the reply says accepted (from when) or why not.
"""
from __future__ import annotations

import json
import math
import threading
import tomllib

import platform_motion as pm
from hil.config import ConfigError
from hil.messages.heave_hil_pb2 import InjectReply, InjectRequest
from hil.scenario.events import STOP_FADE_S, spec_json, spec_name
from platform_motion.profile_spec import build_profile
from platform_motion.schedule import MotionSchedule, SwitchRefused, plan_switch

PLAN_ATTEMPTS = 4  # plan, check, install; again if the loop sent the switch's tick meanwhile
NOW_LEAD_S = 0.05  # "now": this far past the first unsent state, plus what the last check took


class InjectRefused(ValueError):
    pass


def parse_request(req: InjectRequest) -> tuple[pm.HeaveProfile | None, str, float, str]:
    """(profile or None for a stop, name, fade_s, the spec as JSON) from a request, or InjectRefused."""
    from hil.scenario.profile_files import load_mcap_record, load_profile_spec

    if not (math.isfinite(req.fade_s) and req.fade_s >= 0.0):
        raise InjectRefused(f"fade_s {req.fade_s!r}: expected a finite number of seconds >= 0")
    if req.HasField("at_s") and not math.isfinite(req.at_s):
        raise InjectRefused(f"at_s {req.at_s!r}: expected a finite session time, s")
    if req.action == "stop":
        return None, "neutral", req.fade_s or STOP_FADE_S, json.dumps({"kind": "stop"})
    if req.action != "inject":
        raise InjectRefused(f"action {req.action!r}: expected 'inject' or 'stop'")
    source = req.source or "the inject request"
    try:
        data = tomllib.loads(req.spec_toml)
    except tomllib.TOMLDecodeError as exc:
        raise InjectRefused(f"{source}: not valid TOML: {exc}") from None
    try:
        spec = load_profile_spec(data, source=source)
        profile = build_profile(spec, base_dir=req.base_dir or ".", mcap_loader=load_mcap_record)
    except (ConfigError, pm.ProfileError, ValueError, OSError) as exc:
        raise InjectRefused(str(exc)) from None
    return profile, spec_name(spec, req.source), req.fade_s or spec.ramp_s, spec_json(spec)


class Injections:
    """The motion schedule under a lock, and the time of the last state sent."""

    def __init__(self, svc, schedule: MotionSchedule):
        self.svc = svc
        s = svc.setup
        self.dt_s, self.end_s = s.control_dt_s, s.scenario.duration_s
        self.envelope, self.geometry = s.envelope, s.platform_geometry
        self.lock = threading.Lock()
        self.schedule = schedule
        self.sent_until_s = -self.dt_s  # session time of the last state sent (none yet)
        self.announced = 0  # switches whose start has been logged as an event

    def motion_for(self, t_s: float) -> tuple[pm.HeaveProfile, str, bool]:
        """The motion to evaluate for the state at t (then marked sent), its label and whether it fades."""
        with self.lock:
            self.sent_until_s = max(self.sent_until_s, t_s)
            schedule = self.schedule
        switches = schedule.switches
        while self.announced < len(switches) and switches[self.announced].at_s <= t_s + 1e-9 * self.dt_s:
            sw = switches[self.announced]
            self.announced += 1
            kind = "profile_cancelled" if sw.profile is None else "profile_started"
            self.svc.event(kind, f"{sw.name} from t = {sw.at_s:.4f} s (cross-fade over {sw.fade_s:g} s)", sw.at_s)
        name, fading = schedule.label_at(t_s)
        return schedule.motion, name, fading

    def on_query(self, query) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        try:
            req = InjectRequest.FromString(payload)
        except Exception as exc:  # a request of another schema: refused with why, never a traceback
            req, reply = InjectRequest(), InjectReply(accepted=False, detail=f"not a heave_hil.InjectRequest: {exc}")
        else:
            reply = self.handle(req)
        query.reply(query.key_expr, reply.SerializeToString())

    def handle(self, req: InjectRequest) -> InjectReply:
        spec = json.dumps({"action": req.action, "source": req.source, "toml": req.spec_toml})
        try:
            profile, name, fade_s, spec = parse_request(req)
            switch = self._plan(req, profile, name, fade_s)
        except (InjectRefused, SwitchRefused, pm.EnvelopeError) as exc:
            detail = f"{req.action or 'request'} refused: {exc}"
            self.svc.event("inject_refused", f"{detail} | spec {spec}")
            return InjectReply(accepted=False, detail=detail, spec_json=spec)
        what = "ramp to neutral" if profile is None else f"{name}"
        detail = f"{what} from t = {switch.at_s:.4f} s, cross-fade over {switch.fade_s:g} s"
        self.svc.event("inject_accepted", f"{detail} ({req.note or 'hil inject'}) | spec {spec}")
        return InjectReply(accepted=True, detail=detail, start_t=switch.at_s, fade_s=switch.fade_s, spec_json=spec)

    def _plan(self, req: InjectRequest, profile, name: str, fade_s: float):
        lead_s = NOW_LEAD_S
        for _ in range(PLAN_ATTEMPTS):
            with self.lock:
                schedule, earliest_s = self.schedule, self.sent_until_s + self.dt_s
            at_s = req.at_s if req.HasField("at_s") else earliest_s + lead_s
            planned = plan_switch(schedule, profile, name=name, at_s=at_s, fade_s=fade_s, earliest_s=earliest_s,
                                  dt_s=self.dt_s, end_s=self.end_s, envelope=self.envelope, geometry=self.geometry)
            switch = planned.switches[-1]
            with self.lock:
                # Install only if nothing changed under the check and the switch's tick is still unsent.
                if self.schedule is schedule and switch.at_s > self.sent_until_s:
                    self.schedule = planned
                    return switch
                advanced_s = self.sent_until_s + self.dt_s - earliest_s
            lead_s = 2.0 * advanced_s + NOW_LEAD_S  # the loop moved this far during one check: allow for two
        raise InjectRefused(f"the session ran past the switch {PLAN_ATTEMPTS} times while it was being checked; "
                            "ask for a later --at")
